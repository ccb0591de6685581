#include "octbench/run_progress.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "octbench/method.h"
#include "octbench/quantile.h"
#include "octbench/safe_path.h"
#include "octbench/suite.h"

namespace fs = std::filesystem;

namespace octb {
namespace {
// The pace now: the median of the last kRecent epochs timed (suite order,
// which a run follows), so that a machine busier or quieter earlier in the run
// weighs less. The median, not the mean: an epoch that shared the cores with
// another job, or spanned a pause, takes several times the others. 0 when none.
constexpr size_t kRecent = 20;
double recent_median(const std::vector<double>& v) {
  if (v.empty()) return 0;
  return median(std::vector<double>(
      v.end() - static_cast<std::ptrdiff_t>(std::min(v.size(), kRecent)), v.end()));
}
}  // namespace

CellProgress read_cell_progress(const std::string& cell_dir) {
  CellProgress p;
  std::ifstream f(fs::path(cell_dir) / "curves.csv");
  std::string line;
  if (!f || !std::getline(f, line)) return p;  // no file, or no header
  // network,epoch,train_loss,val_loss,lr,seconds[,rss_mib] (run_cell.cpp)
  while (std::getline(f, line)) {
    std::vector<std::string> v;
    std::stringstream ss(line);
    for (std::string x; std::getline(ss, x, ',');) v.push_back(x);
    if (v.size() < 6) continue;  // a damaged row counts for nothing
    try {
      const int64_t net = std::stoll(v[0]), epoch = std::stoll(v[1]);
      const double s = std::stod(v[5]);
      if (!std::isfinite(s) || s < 0) continue;
      p.epoch_seconds.push_back(s);
      p.network = net;
      p.epoch = epoch;
    } catch (const std::exception&) {
    }
  }
  return p;
}

double CellProgress::seconds() const {
  double s = 0;
  for (double x : epoch_seconds) s += x;
  return s;
}

std::map<std::string, CellProgress> read_run_progress(const std::string& run_dir,
                                                      const std::vector<std::string>& cells) {
  std::map<std::string, CellProgress> out;
  for (const auto& c : cells)
    out[c] = read_cell_progress(join_inside(fs::path(run_dir) / "cells", c, "cell name").string());
  return out;
}

TimeLeft estimate_time_left(const Suite& suite, const std::vector<CellState>& states,
                            const std::map<std::string, CellProgress>& progress) {
  std::map<std::string, const CellState*> state_of;
  for (const auto& s : states) state_of[s.name] = &s;
  // Epoch seconds by configuration, and of the whole run.
  std::map<std::string, std::vector<double>> by_config;
  std::vector<double> all;
  const CellProgress none;
  auto progress_of = [&](const std::string& cell) -> const CellProgress& {
    const auto it = progress.find(cell);
    return it == progress.end() ? none : it->second;
  };
  // The same configuration on another dataset of the same size: the key without
  // its dataset, with the dataset's training count and volume size where its
  // settings state them (empty when they do not: no such match).
  std::map<std::string, std::vector<double>> by_size;
  auto size_key = [&](const SuiteCell& c) -> std::string {
    const auto d = suite.datasets.find(c.dataset);
    if (d == suite.datasets.end() || !d->second.settings.is_object()) return {};
    const auto& st = d->second.settings;
    if (!st.contains("split") || !st.contains("size")) return {};
    nlohmann::json k = c.key;
    k.erase("dataset");
    return nlohmann::json{{"config", k}, {"split", st["split"]}, {"size", st["size"]}}.dump();
  };
  std::map<std::string, std::string> size_key_of;  // by cell name, computed once
  for (const auto& c : suite.cells) {
    const auto& p = progress_of(c.name).epoch_seconds;
    auto& b = by_config[c.key.dump()];
    b.insert(b.end(), p.begin(), p.end());
    all.insert(all.end(), p.begin(), p.end());
    if (const auto& k = size_key_of[c.name] = size_key(c); !k.empty()) {
      auto& s = by_size[k];
      s.insert(s.end(), p.begin(), p.end());
    }
  }
  TimeLeft t;
  t.measured = !all.empty();
  for (const auto& c : suite.cells) {
    const auto it = state_of.find(c.name);
    if (it == state_of.end()) continue;
    const CellStatus st = it->second->status;
    if (st != CellStatus::pending && st != CellStatus::running) continue;
    const auto networks =
        static_cast<int64_t>(make_method(c.method, c.method_params)->network_names().size());
    if (networks == 0) continue;  // a method without training epochs (a registration)
    const int64_t left =
        std::max<int64_t>(0, networks * c.train.max_epochs - progress_of(c.name).epochs());
    ++t.cells;
    t.epochs += left;
    if (c.train.schedule != "cosine" || c.train.time_budget_s > 0) t.at_most = true;
    const auto& b = by_config[c.key.dump()];
    double per_epoch = 0;
    const auto& k = size_key_of[c.name];
    const auto similar = k.empty() ? by_size.end() : by_size.find(k);
    if (!b.empty()) {
      per_epoch = recent_median(b);
    } else if (similar != by_size.end() && !similar->second.empty()) {
      ++t.similar_cells;
      per_epoch = recent_median(similar->second);
    } else {
      ++t.guessed_cells;
      if (!all.empty()) per_epoch = recent_median(all);
    }
    t.seconds += per_epoch * static_cast<double>(left);
  }
  return t;
}

std::string format_duration(double seconds) {
  const auto s = static_cast<int64_t>(std::llround(std::max(0.0, seconds)));
  if (s < 60) return fmt::format("{} s", s);
  if (s < 3600) return fmt::format("{} min", (s + 30) / 60);
  const int64_t m = (s + 30) / 60;
  return fmt::format("{} h {:02} min", m / 60, m % 60);
}

}  // namespace octb
