#include "octbench/findings.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <map>
#include <mutex>
#include <set>
#include <sstream>
#include <tuple>

#include "octbench/cell_seconds.h"
#include "octbench/paired_stats.h"
#include "octbench/pose.h"
#include "octbench/quantile.h"
#include "octbench/stable_hash.h"

namespace fs = std::filesystem;

namespace octb {
namespace {

bool matches(const nlohmann::json& key, const nlohmann::json& want) {
  for (const auto& [k, v] : want.items())
    if (key_value(key, k) != v.get<std::string>()) return false;
  return true;
}

// Per-volume errors of one cell: index -> error (µm for position, degrees for orientation).
std::map<int64_t, double> read_per_volume(const fs::path& csv, const std::string& part) {
  std::ifstream in(csv);
  if (!in) throw std::runtime_error(fmt::format("cannot read '{}'", csv.string()));
  std::string line;
  std::getline(in, line);  // header
  std::map<int64_t, double> out;
  const int first = part == "position" ? 0 : 3;
  const double scale = part == "position" ? 1000.0 : 1.0;
  while (std::getline(in, line)) {
    std::vector<double> v;
    std::istringstream ls(line);
    std::string f;
    while (std::getline(ls, f, ',')) v.push_back(std::stod(f));
    if (v.size() < 13) throw std::runtime_error(fmt::format("'{}': short row", csv.string()));
    double e = 0;
    for (int k = 0; k < 3; ++k) e += std::abs(v[7 + first + k] - v[1 + first + k]);
    out[static_cast<int64_t>(v[0])] = e / 3 * scale;
  }
  return out;
}

// read(file), remembered per (file, tag) while the file keeps its size and
// modification time: `run` rewrites the findings after every cell, and each
// claim reads the cells it pairs, so without it a suite of n cells read its
// cells' files O(n^2) times. A file that cannot be stat'ed is read each time
// (its reader names it in its error).
template <class T>
T remembered(const fs::path& file, const std::string& tag,
             const std::function<T(const fs::path&)>& read) {
  struct Entry {
    uintmax_t size;
    fs::file_time_type mtime;
    T value;
  };
  static std::mutex mu;
  static std::map<std::string, Entry> memo;
  std::error_code ec;
  const uintmax_t size = fs::file_size(file, ec);
  const auto mtime = ec ? fs::file_time_type() : fs::last_write_time(file, ec);
  if (ec) return read(file);
  const std::string key = file.string() + "\n" + tag;
  {
    std::lock_guard<std::mutex> lock(mu);
    auto it = memo.find(key);
    if (it != memo.end() && it->second.size == size && it->second.mtime == mtime)
      return it->second.value;
  }
  T value = read(file);
  std::lock_guard<std::mutex> lock(mu);
  if (memo.size() > 4096) memo.clear();  // bounded: a long-lived process reading many runs
  memo[key] = Entry{size, mtime, value};
  return value;
}

std::map<int64_t, double> per_volume(const fs::path& csv, const std::string& part) {
  return remembered<std::map<int64_t, double>>(
      csv, part, [&](const fs::path& f) { return read_per_volume(f, part); });
}

// Each network's validation loss by epoch, from a cell's curves.csv (network,
// epoch, train_loss, val_loss, ...); rows it cannot read are passed over, and a
// missing file gives none.
using ValCurves = std::map<int64_t, std::map<int64_t, double>>;
ValCurves read_val_curves(const fs::path& csv) {
  ValCurves val;
  std::ifstream f(csv);
  std::string line;
  std::getline(f, line);  // the header
  while (std::getline(f, line)) {
    std::istringstream ls(line);
    std::string a, b, tr, v;
    if (!std::getline(ls, a, ',') || !std::getline(ls, b, ',') || !std::getline(ls, tr, ',') ||
        !std::getline(ls, v, ','))
      continue;
    char* e1 = nullptr;
    char* e2 = nullptr;
    char* e3 = nullptr;
    const long k = std::strtol(a.c_str(), &e1, 10), ep = std::strtol(b.c_str(), &e2, 10);
    const double x = std::strtod(v.c_str(), &e3);
    if (*e1 || *e2 || *e3 || !std::isfinite(x)) continue;
    val[k][ep] = x;
  }
  return val;
}

// The axes of `part` whose per-axis aCC in `c` is below kLearntAxisAcc (none
// for a cell written before acc_per_component existed).
std::vector<UnlearntAxis> unlearnt_axes(const CellResult& c, const std::string& part) {
  std::vector<UnlearntAxis> out;
  if (!c.metrics) return out;
  auto g = c.metrics->groups.find(part);
  if (g == c.metrics->groups.end() || g->second.acc_per_component.size() != 3) return out;
  const size_t first = part == "position" ? 0 : 3;
  for (size_t k = 0; k < 3; ++k) {
    const double acc = g->second.acc_per_component[k];
    if (acc < kLearntAxisAcc) {
      UnlearntAxis u;
      u.cell = c.name;
      u.axis = kPoseComponents[first + k];
      u.acc = acc;
      out.push_back(u);
    }
  }
  return out;
}

// The networks of cell `c` (folder `dir`) that predict part of `part` and were
// still learning when training ended (StillLearning in results.h): from its
// summary (epochs, best_epoch, outputs of each network) and curves.csv. A
// cell without a summary or without networks (a classical method) has none.
std::vector<StillLearning> still_learning(const CellResult& c, const fs::path& dir,
                                          const std::string& part) {
  std::vector<StillLearning> out;
  if (!c.summary.is_object()) return out;
  const auto nets = c.summary.value("networks", nlohmann::json::array());
  if (!nets.is_array() || nets.empty()) return out;
  const int first = part == "position" ? 0 : 3;
  ValCurves val = remembered<ValCurves>(dir / "curves.csv", "val", read_val_curves);
  for (size_t k = 0; k < nets.size(); ++k) {
    const auto& n = nets[k];
    if (!n.is_object()) continue;
    std::vector<int64_t> outputs;
    if (auto o = n.find("outputs"); o != n.end() && o->is_array())
      for (const auto& x : *o)
        if (x.is_number_integer()) outputs.push_back(x.get<int64_t>());
    bool ours = outputs.empty();  // unknown: count it
    for (auto o : outputs) ours |= o >= first && o < first + 3;
    if (!ours) continue;
    const auto num = [&](const char* key) -> int64_t {
      auto it = n.find(key);
      return it != n.end() && it->is_number_integer() ? it->get<int64_t>() : 0;
    };
    StillLearning l;
    l.cell = c.name;
    l.best_epoch = num("best_epoch");
    l.epochs = num("epochs");
    if (outputs.size() == 6)
      l.network = "pose";
    else if (outputs == std::vector<int64_t>{0, 1, 2})
      l.network = "position";
    else if (outputs == std::vector<int64_t>{3, 4, 5})
      l.network = "orientation";
    else if (outputs.size() == 1 && outputs[0] >= 0 && outputs[0] < 6)
      l.network = kPoseComponents[outputs[0]];
    else
      l.network = fmt::format("network {}", k);
    if (l.epochs <= 0) continue;
    const int64_t tail = std::max<int64_t>(1, (l.epochs + 9) / 10);  // the last 10 %, at least 1
    const bool late_best = l.best_epoch > l.epochs - tail;
    // the least-squares slope of the last max(3, 20 %) epochs' validation loss
    bool falling = false;
    const auto& curve = val[static_cast<int64_t>(k)];
    const int64_t window = std::max<int64_t>(3, (l.epochs + 4) / 5);
    if (static_cast<int64_t>(curve.size()) >= window && window >= 3) {
      std::vector<double> xs, ys;
      for (auto it = std::prev(curve.end(), static_cast<long>(window)); it != curve.end(); ++it) {
        xs.push_back(static_cast<double>(it->first));
        ys.push_back(it->second);
      }
      const double m = static_cast<double>(xs.size());
      double mx = 0, my = 0;
      for (size_t i = 0; i < xs.size(); ++i) mx += xs[i] / m, my += ys[i] / m;
      double sxx = 0, sxy = 0;
      for (size_t i = 0; i < xs.size(); ++i) {
        sxx += (xs[i] - mx) * (xs[i] - mx);
        sxy += (xs[i] - mx) * (ys[i] - my);
      }
      if (sxx > 0) {
        const double slope = sxy / sxx;
        double ss = 0;
        for (size_t i = 0; i < xs.size(); ++i) {
          const double r = ys[i] - (my + slope * (xs[i] - mx));
          ss += r * r;
        }
        const double se = std::sqrt(ss / (m - 2) / sxx);
        l.window = window;
        l.t = se > 0 ? slope / se : (slope < 0 ? -1e9 : 0);
        if (slope < 0) l.decline = -slope * (xs.back() - xs.front());
        falling = slope < 0 && l.t <= -2;
      }
    }
    if (late_best || falling) out.push_back(l);
  }
  return out;
}

// "θz" for "theta_z"; any other name (a run.json from elsewhere) as it is
std::string axis_symbol(const std::string& axis) {
  for (size_t k = 0; k < 6; ++k)
    if (axis == kPoseComponents[k]) return kPoseSymbols[k];
  return axis;
}

// A cell's training budget from its summary: the networks' epochs added up,
// and their training seconds: the process CPU time where the cell kept it
// (cell_cpu_seconds), else the trainer's active seconds (0, 0 for a method
// that trains no network).
std::pair<int64_t, double> training_budget(const CellResult& c) {
  int64_t epochs = 0;
  double seconds = 0;
  if (c.summary.is_object())
    for (const auto& n : c.summary.value("networks", nlohmann::json::array()))
      if (n.is_object()) {  // a field of another type (a damaged run.json) counts as unknown
        if (auto e = n.find("epochs"); e != n.end() && e->is_number_integer())
          epochs += std::max<int64_t>(0, e->get<int64_t>());
        if (auto x = n.find("seconds"); x != n.end() && x->is_number()) seconds += x->get<double>();
      }
  if (const auto cpu = cell_cpu_seconds(c)) seconds = *cpu;
  return {epochs, seconds};
}

// A cell's training precision: its key's, fp32 when the key leaves it out (its
// default); "" for a method without training settings.
std::string training_precision(const CellResult& c) {
  if (!c.key.contains("training") || !c.key["training"].is_object()) return "";
  const auto& t = c.key["training"];
  return t.contains("precision") && t["precision"].is_string() ? t["precision"].get<std::string>()
                                                               : "fp32";
}

// Each side's training precision, when a side trained in other than fp32:
// bf16 changes the numbers, and whether it changes a verdict is measured
// (`octbench parity`; docs/findings.md), so the finding says which it used.
std::string precision_note(const Finding& f) {
  std::set<std::string> better, worse;
  for (const auto& s : f.seeds) {
    if (!s.better_precision.empty()) better.insert(s.better_precision);
    if (!s.worse_precision.empty()) worse.insert(s.worse_precision);
  }
  const auto all_fp32 = [](const std::set<std::string>& x) {
    return x.empty() || (x.size() == 1 && *x.begin() == "fp32");
  };
  if (all_fp32(better) && all_fp32(worse)) return "";
  const auto join = [](const std::set<std::string>& x) {
    std::string out;
    for (const auto& p : x) out += (out.empty() ? "" : " and ") + p;
    return out.empty() ? std::string("no training") : out;
  };
  return fmt::format("{}: training precision: the better side {}, the worse {}{}", f.text,
                     join(better), join(worse),
                     better == worse ? "" : " (the sides differ in precision as well)");
}

// When the two sides of a finding trained for budgets 1.5x apart or more
// (network-epochs, mean over the paired seeds), a note says so: where the
// networks are still learning, the budget can decide the verdict.
std::string budget_note(const Finding& f) {
  double be = 0, we = 0;
  int n = 0;
  for (const auto& s : f.seeds) {
    if (s.better_epochs <= 0 || s.worse_epochs <= 0) return "";
    be += static_cast<double>(s.better_epochs);
    we += static_cast<double>(s.worse_epochs);
    ++n;
  }
  if (n == 0 || std::max(be, we) < 1.5 * std::min(be, we)) return "";
  const bool better_more = be > we;
  std::string outcome;
  if (f.verdict == "reproduced" || f.verdict == "reversed")
    outcome = fmt::format("; the one with {} training came out ahead",
                          (f.verdict == "reproduced") == better_more ? "more" : "less");
  // Epochs, not seconds: seconds also measure whatever shared the machine.
  return fmt::format(
      "{}: unequal training: the better configuration trained {:.0f} network-epochs per seed, "
      "the worse {:.0f}, {:.1f}x as many for the {}{}",
      f.text, be / n, we / n, std::max(be, we) / std::min(be, we), better_more ? "better" : "worse",
      outcome);
}

// What a findings table's difference is, for the claims it has.
std::string difference_note(const Findings& fs) {
  bool paired = false, unpaired = false;
  for (const auto& f : fs.findings) (f.paired ? paired : unpaired) = true;
  const char* on = paired && unpaired
                       ? "on the same test volumes, or between the means of two datasets' test "
                         "volumes where a claim compares datasets"
                   : unpaired ? "between the means of the two datasets' test volumes"
                              : "on the same test volumes";
  return fmt::format(
      "Difference: error of the worse minus the better configuration {} (positive: the claim "
      "holds).",
      on);
}

}  // namespace

Findings compute_findings(const RunRecord& run, const std::string& run_dir) {
  Findings out;
  for (const char* v : {"reproduced", "reversed", "inconclusive", "not run"}) out.counts[v] = 0;
  for (const auto& claim : run.claims) {
    Finding f;
    f.text = claim.at("text").get<std::string>();
    f.metric = claim.value("metric", "position.mae");
    if (claim.contains("paper"))
      f.paper = std::array<double, 2>{claim["paper"].at(0).get<double>(),
                                      claim["paper"].at(1).get<double>()};
    f.source = claim.value("source", "");
    const std::string part = f.metric.substr(0, f.metric.find('.'));
    nlohmann::json better = claim.value("where", nlohmann::json::object()), worse = better;
    for (const auto& [k, v] : claim.at("better").items()) better[k] = v;
    for (const auto& [k, v] : claim.at("worse").items()) worse[k] = v;
    // seed -> cells on each side
    std::map<int64_t, std::vector<const CellResult*>> b, w;
    for (const auto& c : run.cells) {
      if (!c.ok()) continue;
      if (c.key.contains("ensemble")) continue;  // an ensemble cell is not a seed of its own
      if (matches(c.key, better)) b[c.seed].push_back(&c);
      if (matches(c.key, worse)) w[c.seed].push_back(&c);
    }
    // A side without randomness (a method that is not seeded, zhang_woern: one cell, whose key
    // has no training settings) gives the same predictions for every seed: it pairs with each
    // seed of the other side.
    const auto unseeded = [](const std::map<int64_t, std::vector<const CellResult*>>& side) {
      if (side.size() != 1) return false;
      for (const CellResult* c : side.begin()->second)
        if (c->key.contains("training")) return false;
      return true;
    };
    std::string fixed_side;
    for (auto [one, other, name] :
         {std::make_tuple(&w, &b, "worse"), std::make_tuple(&b, &w, "better")})
      if (unseeded(*one) && !unseeded(*other) && other->size() > 1) {
        const auto cells = one->begin()->second;
        one->clear();
        for (const auto& [seed, c] : *other) (*one)[seed] = cells;
        fixed_side = name;
      }
    std::vector<double> seed_means, ours_b, ours_w;
    MeanInterval last;  // the one seed's interval
    // Paired on the same test volumes when both sides name the same dataset.
    f.paired = !claim.at("better").contains("dataset") && !claim.at("worse").contains("dataset");
    std::string why;
    const auto mae = [&](const CellResult& c) {
      const MetricValue* v = c.metrics ? c.metrics->find(part, "mae") : nullptr;
      if (!v) throw std::runtime_error(fmt::format("cell '{}' has no {} MAE", c.name, part));
      return v->mean;
    };
    for (const auto& [seed, bc] : b) {
      if (!w.count(seed)) continue;
      const auto& wc = w.at(seed);
      if (bc.size() != 1 || wc.size() != 1) {
        why = fmt::format("seed {}: {} cells match 'better' and {} match 'worse' (narrow 'where')",
                          seed, bc.size(), wc.size());
        continue;
      }
      try {
        const auto eb = per_volume(bc[0]->dir(run_dir) / "predictions.csv", part);
        const auto ew = per_volume(wc[0]->dir(run_dir) / "predictions.csv", part);
        std::vector<double> d;
        MeanInterval ti, boot;
        WilcoxonResult wr;
        if (f.paired) {
          for (const auto& [idx, e] : eb)
            if (auto it = ew.find(idx); it != ew.end()) d.push_back(it->second - e);
          if (d.empty()) {
            why = fmt::format("seed {}: the two cells share no test volume", seed);
            continue;
          }
          ti = t_interval(d);
          wr = wilcoxon_signed_rank(d);
          // seeded by the claim and the seed: the same run gives the same interval
          boot = bootstrap_mean_interval(d, stable_hash(fmt::format("{} {}", f.text, seed)));
        } else {  // different datasets: independent samples of test volumes
          std::vector<double> xb, xw;
          for (const auto& [idx, e] : eb) xb.push_back(e);
          for (const auto& [idx, e] : ew) xw.push_back(e);
          ti = welch_interval(xw, xb);
          wr.p = ti.p;
        }
        const double mb = mae(*bc[0]), mw = mae(*wc[0]);
        seed_means.push_back(ti.mean);
        // one seed, paired: the mean difference with the bootstrap's interval and p, so that
        // interval and p come from one procedure (docs/findings.md)
        last = f.paired ? boot : ti;
        ours_b.push_back(mb);
        ours_w.push_back(mw);
        SeedDifference sd;
        sd.seed = seed;
        sd.volumes = static_cast<int64_t>(f.paired ? d.size() : eb.size() + ew.size());
        sd.difference = ti.mean;
        sd.lo = ti.lo;
        sd.hi = ti.hi;
        sd.p = wr.p;
        sd.paired = f.paired;
        sd.better_cell = bc[0]->name;
        sd.worse_cell = wc[0]->name;
        if (f.paired) {
          sd.median = median(d);
          sd.better_wins = std::count_if(d.begin(), d.end(), [](double x) { return x > 0; });
        }
        std::tie(sd.better_epochs, sd.better_seconds) = training_budget(*bc[0]);
        std::tie(sd.worse_epochs, sd.worse_seconds) = training_budget(*wc[0]);
        sd.better_precision = training_precision(*bc[0]);
        sd.worse_precision = training_precision(*wc[0]);
        f.seeds.push_back(sd);
        for (const CellResult* c : {bc[0], wc[0]})
          for (auto& u : unlearnt_axes(*c, part)) {
            u.seed = seed;
            f.unlearnt.push_back(u);
          }
        for (const CellResult* c : {bc[0], wc[0]}) {
          // a cell paired with every seed (no randomness) is listed once
          bool listed = false;
          for (const auto& l : f.still_learning) listed |= l.cell == c->name;
          if (listed) continue;
          for (auto& l : still_learning(*c, c->dir(run_dir), part)) {
            l.seed = seed;
            f.still_learning.push_back(l);
          }
        }
      } catch (const std::exception& e) {
        why = e.what();
      }
    }
    if (f.seeds.empty()) {
      f.verdict = "not run";
      f.why = why.empty() ? "no seed has a finished cell on both sides" : why;
    } else {
      MeanInterval m;
      if (f.seeds.size() == 1) {
        m = last;
        f.test = f.paired
                     ? "paired over test volumes: mean difference, bootstrap percentile interval "
                       "and p (10,000 resamples; one seed)"
                     : "unpaired over test volumes: Welch t (one seed; different datasets)";
      } else {
        m = t_interval(seed_means);
        f.test = fmt::format("t over {} seeds' mean differences", f.seeds.size());
        if (!fixed_side.empty())
          f.test +=
              fmt::format("; the {} side has no randomness: its one cell is paired with every seed",
                          fixed_side);
      }
      auto mean = [](const std::vector<double>& v) {
        double s = 0;
        for (double x : v) s += x;
        return s / static_cast<double>(v.size());
      };
      f.ours = std::array<double, 2>{mean(ours_b), mean(ours_w)};
      f.difference = Finding::Difference{m.mean, m.lo, m.hi, m.p};
      if (seed_means.size() >= 2) {  // power, from the seed-to-seed spread
        Finding::Power pw;
        double ss = 0;
        for (double x : seed_means) ss += (x - m.mean) * (x - m.mean);
        pw.sd = std::sqrt(ss / static_cast<double>(seed_means.size() - 1));
        pw.effect = std::abs(m.mean);
        pw.seeds = samples_for_power(pw.effect, pw.sd, 0.8, 0.05, pw.max_seeds);
        if (f.paper && (*f.paper)[1] > 0) {
          pw.effect_paper = ((*f.paper)[1] - (*f.paper)[0]) / (*f.paper)[1] * (*f.ours)[1];
          pw.seeds_paper = samples_for_power(pw.effect_paper, pw.sd, 0.8, 0.05, pw.max_seeds);
        }
        // training seconds per further seed: both sides, but a side without randomness
        double per_seed = 0;
        for (const auto& sd : f.seeds)
          per_seed += (fixed_side == "better" ? 0 : sd.better_seconds) +
                      (fixed_side == "worse" ? 0 : sd.worse_seconds);
        per_seed /= static_cast<double>(f.seeds.size());
        const auto hours = [&](int64_t n) {
          const int64_t more = (n > 0 ? n : pw.max_seeds) - static_cast<int64_t>(f.seeds.size());
          return std::max<int64_t>(0, more) * per_seed / 3600;
        };
        pw.cpu_hours = hours(pw.seeds);
        if (pw.seeds_paper >= 0) pw.cpu_hours_paper = hours(pw.seeds_paper);
        f.power = pw;
      }
      f.verdict = m.lo > 0 ? "reproduced" : m.hi < 0 ? "reversed" : "inconclusive";
    }
    ++out.counts[f.verdict];
    out.findings.push_back(std::move(f));
  }
  return out;
}

std::string power_statement(const Finding& f) {
  if (!f.power) return "";
  const auto& w = *f.power;
  const bool pos = f.metric == "position.mae";
  const char* unit = pos ? "µm" : "°";
  auto num = [&](double v) { return fmt::format(pos ? "{:.2f}" : "{:.3f}", v); };
  return w.seeds == 0
             ? fmt::format(
                   "no effect at this scale: {} {} against a seed spread of {} {} needs "
                   "more than {} seeds for 80 % power",
                   num(w.effect), unit, num(w.sd), unit, w.max_seeds)
             : fmt::format(
                   "{} seeds for 80 % power at {} {} (seed spread {} {}), {:.1f} CPU h more",
                   w.seeds, num(w.effect), unit, num(w.sd), unit, w.cpu_hours);
}

ResultTable findings_table(const Findings& fs) {
  ResultTable t;
  t.title = "Findings: the paper's claims checked on this run";
  t.header = {"finding",
              "metric",
              "paper (better / worse)",
              "ours (better / worse)",
              "difference [95 % CI]",
              "p",
              "seeds for 80 % power (paper's size)",
              "verdict"};
  for (const auto& f : fs.findings) {
    const bool pos = f.metric == "position.mae";
    const char* unit = pos ? "µm" : "°";
    auto num = [&](double v) { return fmt::format(pos ? "{:.2f}" : "{:.3f}", v); };
    std::vector<std::string> r{f.text, f.metric};
    r.push_back(f.paper ? num((*f.paper)[0]) + " / " + num((*f.paper)[1]) : "");
    if (f.difference && f.ours) {
      r.push_back(num((*f.ours)[0]) + " / " + num((*f.ours)[1]));
      const auto& d = *f.difference;
      r.push_back(fmt::format("{} {} [{}, {}]", num(d.mean), unit, num(d.lo), num(d.hi)));
      r.push_back(fmt::format("{:.2g}", d.p));
    } else {
      r.insert(r.end(), {"", "", ""});
    }
    if (f.power) {
      const auto& w = *f.power;
      const auto seeds = [&](int64_t n, double h) {
        return n > 0 ? fmt::format("{} ({:.1f} h)", n, h) : fmt::format("> {}", w.max_seeds);
      };
      std::string cell = seeds(w.seeds, w.cpu_hours);
      if (w.seeds_paper >= 0) cell += " (" + seeds(w.seeds_paper, w.cpu_hours_paper) + ")";
      r.push_back(cell);
    } else {
      r.push_back(f.seeds.size() == 1 ? "one seed: no spread" : "");
    }
    r.push_back(f.verdict);
    t.rows.push_back(r);
    t.bold.push_back(std::vector<bool>(r.size(), false));
    if (!f.why.empty()) t.notes.push_back(f.text + ": not run: " + f.why);
    // the mean and most volumes disagree: a few volumes carry the mean
    for (const auto& s : f.seeds)  // each seed's median against that seed's own mean
      if (s.better_wins >= 0 && s.median != 0 && s.difference != 0 &&
          (s.median > 0) != (s.difference > 0))
        t.notes.push_back(fmt::format(
            "{}: seed {}: the median per-volume difference is {} {} and the better side has "
            "the lower error on {} of {} volumes, against a mean of {} {}: a few volumes "
            "carry the mean (the signed-rank p is about the ranks, not the mean)",
            f.text, s.seed, num(s.median), unit, s.better_wins, s.volumes, num(s.difference),
            unit));
    if (const auto note = budget_note(f); !note.empty()) t.notes.push_back(note);
    if (const auto note = precision_note(f); !note.empty()) t.notes.push_back(note);
    if (f.power && f.verdict == "inconclusive")
      t.notes.push_back(f.text + ": " + power_statement(f));
    if (!f.unlearnt.empty()) {
      // grouped by cell: "CELL: θy 0.20, θz 0.05; CELL2: ..."
      std::string list, cell;
      for (const auto& u : f.unlearnt) {
        if (u.cell != cell) {
          list += fmt::format("{}{}:", list.empty() ? "" : "; ", u.cell);
          cell = u.cell;
        } else {
          list += ",";
        }
        // rounded down when positive, so an aCC just below the line never prints as the line
        const double shown = u.acc > 0 ? std::floor(u.acc * 100 + 1e-9) / 100 : u.acc;
        list += fmt::format(" {} {:.2f}", axis_symbol(u.axis), shown);
      }
      t.notes.push_back(
          fmt::format("{}: axes not learnt (per-axis aCC below {}): {}. Such a cell has not "
                      "learnt that axis, so the verdict says more about training than about the "
                      "claim",
                      f.text, kLearntAxisAcc, list));
    }
    if (!f.still_learning.empty()) {
      std::string list;
      for (const auto& l : f.still_learning) {
        std::string why = fmt::format("best epoch {} of {}", l.best_epoch, l.epochs);
        if (l.t <= -2 && l.decline > 0)
          why += fmt::format(
              ", validation loss still falling ({:.3g} over the last {} epochs, "
              "t {:.1f})",
              l.decline, l.window, std::max(l.t, -999.0));
        list += fmt::format("{}{} {} ({})", list.empty() ? "" : "; ", l.cell, l.network, why);
      }
      t.notes.push_back(
          fmt::format("{}: rests on cells still learning: {}. More training may change the verdict",
                      f.text, list));
    }
  }
  t.notes.insert(t.notes.begin(), fmt::format("{}. {}", fs.summary_line(), difference_note(fs)));
  return t;
}

ResultTable findings_table(const std::vector<RunFindings>& runs,
                           const std::vector<std::string>& unfinished) {
  ResultTable t;
  t.title = fmt::format("Findings: the paper's claims checked on {} run{}", runs.size(),
                        runs.size() == 1 ? "" : "s");
  t.header = findings_table(Findings{}).header;
  t.header.insert(t.header.begin(), "suite");
  Findings all;
  std::vector<std::string> not_finished;
  for (const auto& r : runs)
    if (r.planned > r.cells)
      not_finished.push_back(fmt::format("{} ({} of {} cells)", r.suite, r.cells, r.planned));
  for (const auto& u : unfinished) not_finished.push_back(u + " (no run.json)");
  for (const auto& r : runs) {
    if (r.findings.findings.empty()) t.notes.push_back(r.suite + ": no [[claims]]");
    const ResultTable one = findings_table(r.findings);
    for (const auto& row : one.rows) {
      t.rows.push_back(row);
      t.rows.back().insert(t.rows.back().begin(), r.suite);
      t.bold.push_back(std::vector<bool>(t.rows.back().size(), false));
    }
    if (!r.failed_cells.empty())
      t.notes.push_back(fmt::format("{}: {} cell{} not ok, so not in its findings: {}", r.suite,
                                    r.failed_cells.size(), r.failed_cells.size() == 1 ? "" : "s",
                                    fmt::join(r.failed_cells, ", ")));
    for (size_t i = 1; i < one.notes.size(); ++i)  // the first is the run's own summary
      t.notes.push_back(r.suite + ": " + one.notes[i]);
    for (const auto& f : r.findings.findings) {
      all.findings.push_back(f);
      ++all.counts[f.verdict];
    }
  }
  std::string line = all.summary_line();
  if (!not_finished.empty())
    line += fmt::format("; not finished: {}", fmt::join(not_finished, ", "));
  t.notes.insert(t.notes.begin(), fmt::format("{}. {}", line, difference_note(all)));
  return t;
}

}  // namespace octb
