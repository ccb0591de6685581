#include "octbench/history.h"

#include <fmt/format.h>

#include <boost/math/distributions/students_t.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <set>

#include "octbench/atomic_file.h"
#include "octbench/error.h"

namespace fs = std::filesystem;

namespace octb {

namespace {

// Field access that names the field: "history.json: runs[2].git_sha: must be a string".
struct Reader {
  std::string file;
  [[noreturn]] void fail(const std::string& path, const std::string& what) const {
    throw InputError(fmt::format(
        "{}: {}: {} (the history was changed by hand or damaged; restore it from a copy, or "
        "move it away to start a new history)",
        file, path, what));
  }
  const nlohmann::json& at(const nlohmann::json& j, const char* key,
                           const std::string& path) const {
    if (!j.is_object()) fail(path, "must be an object");
    if (!j.contains(key)) fail(path + "." + key, "is missing");
    return j.at(key);
  }
  std::string str(const nlohmann::json& j, const char* key, const std::string& path) const {
    const auto& v = at(j, key, path);
    if (!v.is_string()) fail(path + "." + key, "must be a string");
    return v.get<std::string>();
  }
};

double mean_of(const std::vector<double>& v) {
  return v.empty() ? 0.0 : std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
}

// Pooled within-run variance of the groups: Σ (n−1) s² / Σ (n−1), and its degrees of freedom.
std::pair<double, int64_t> pooled_variance(const std::vector<const std::vector<double>*>& groups) {
  double ss = 0;
  int64_t dof = 0;
  for (const auto* g : groups) {
    if (g->size() < 2) continue;
    const double m = mean_of(*g);
    for (double x : *g) ss += (x - m) * (x - m);
    dof += static_cast<int64_t>(g->size()) - 1;
  }
  return {dof > 0 ? ss / static_cast<double>(dof) : 0.0, dof};
}

std::string class_change(const HistoryRun& a, const HistoryRun& b) {
  for (const char* k : {"cpu", "isa", "threads", "libtorch", "device"}) {
    const auto va = a.machine.value(k, nlohmann::json()), vb = b.machine.value(k, nlohmann::json());
    if (va != vb) return fmt::format("{} {} -> {}", k, va.dump(), vb.dump());
  }
  if (a.suite_hash != b.suite_hash)
    return fmt::format("suite hash {} -> {} (the suite file changed)", a.suite_hash, b.suite_hash);
  if (a.scale != b.scale) return fmt::format("scale {} -> {}", a.scale, b.scale);
  return {};
}

}  // namespace

std::string HistoryRun::series_key() const {
  nlohmann::json k{{"machine", machine}, {"suite_hash", suite_hash}, {"scale", scale}};
  for (const char* f : {"cpu", "isa", "threads", "libtorch", "device"})
    if (!k["machine"].contains(f)) k["machine"][f] = nullptr;
  return k.dump();
}

const HistoryRun* History::find(const std::string& id) const {
  for (const auto& r : runs)
    if (r.id == id) return &r;
  return nullptr;
}

nlohmann::json to_json(const History& h) {
  nlohmann::json runs = nlohmann::json::array();
  for (const auto& r : h.runs) {
    nlohmann::json values = nlohmann::json::object(), cells = nlohmann::json::object();
    for (const auto& [label, m] : r.values)
      for (const auto& [metric, v] : m) values[label][metric] = v;
    for (const auto& [label, c] : r.cells) cells[label] = c;
    runs.push_back({{"id", r.id},
                    {"date", r.date},
                    {"git_sha", r.git_sha},
                    {"dirty", r.dirty},
                    {"machine", r.machine},
                    {"suite_file", r.suite_file},
                    {"suite_hash", r.suite_hash},
                    {"scale", r.scale},
                    {"seeds", r.seeds},
                    {"datasets", r.datasets},
                    {"dir", r.dir},
                    {"command", r.command},
                    {"values", values},
                    {"cells", cells}});
  }
  nlohmann::json acc = nlohmann::json::array();
  for (const auto& a : h.accepted)
    acc.push_back({{"run", a.run}, {"reason", a.reason}, {"date", a.date}});
  return {{"schema_version", h.schema_version},
          {"kind", "octbench.history"},
          {"runs", runs},
          {"accepted", acc}};
}

History read_history(const std::string& file) {
  History h;
  std::error_code ec;
  if (!fs::exists(file, ec)) return h;
  std::ifstream f(file);
  if (!f) throw InputError(fmt::format("{}: cannot be read", file));
  auto j = nlohmann::json::parse(f, nullptr, false);
  const Reader rd{file};
  if (j.is_discarded()) rd.fail("(top)", "is not valid JSON");
  if (!j.is_object()) rd.fail("(top)", "must be an object");
  if (j.value("kind", std::string()) != "octbench.history")
    rd.fail("kind", "must be \"octbench.history\"");
  const auto& sv = rd.at(j, "schema_version", "");
  if (!sv.is_number_integer() || sv.get<int>() != 1)
    rd.fail("schema_version", "must be 1 (this octbench reads history schema 1)");
  const auto& runs = rd.at(j, "runs", "");
  if (!runs.is_array()) rd.fail("runs", "must be an array");
  std::set<std::string> ids;
  for (size_t i = 0; i < runs.size(); ++i) {
    const std::string p = fmt::format("runs[{}]", i);
    const auto& rj = runs[i];
    HistoryRun r;
    r.id = rd.str(rj, "id", p);
    if (!ids.insert(r.id).second) rd.fail(p + ".id", fmt::format("'{}' appears twice", r.id));
    r.date = rd.str(rj, "date", p);
    r.git_sha = rd.str(rj, "git_sha", p);
    const auto& d = rd.at(rj, "dirty", p);
    if (!d.is_boolean()) rd.fail(p + ".dirty", "must be true or false");
    r.dirty = d.get<bool>();
    r.machine = rd.at(rj, "machine", p);
    if (!r.machine.is_object()) rd.fail(p + ".machine", "must be an object");
    r.suite_file = rd.str(rj, "suite_file", p);
    r.suite_hash = rd.str(rj, "suite_hash", p);
    r.scale = rd.str(rj, "scale", p);
    const auto& seeds = rd.at(rj, "seeds", p);
    if (!seeds.is_array()) rd.fail(p + ".seeds", "must be an array of integers");
    for (size_t k = 0; k < seeds.size(); ++k) {
      if (!seeds[k].is_number_integer())
        rd.fail(fmt::format("{}.seeds[{}]", p, k), "must be an integer");
      r.seeds.push_back(seeds[k].get<int64_t>());
    }
    r.datasets = rd.at(rj, "datasets", p);
    if (!r.datasets.is_object()) rd.fail(p + ".datasets", "must be an object");
    r.dir = rd.str(rj, "dir", p);
    if (fs::path(r.dir).is_absolute() || r.dir.find("..") != std::string::npos)
      rd.fail(p + ".dir", "must be a folder inside the history folder (runs/ID)");
    r.command = rd.str(rj, "command", p);
    const auto& values = rd.at(rj, "values", p);
    if (!values.is_object()) rd.fail(p + ".values", "must be an object");
    for (const auto& [label, m] : values.items()) {
      const std::string lp = p + ".values." + label;
      if (!m.is_object()) rd.fail(lp, "must be an object of metrics");
      for (const auto& [metric, v] : m.items()) {
        const std::string mp = lp + "." + metric;
        if (!v.is_array() || v.empty()) rd.fail(mp, "must be a non-empty array of numbers");
        for (size_t k = 0; k < v.size(); ++k)
          if (!v[k].is_number() || !std::isfinite(v[k].get<double>()))
            rd.fail(fmt::format("{}[{}]", mp, k), "must be a finite number");
        r.values[label][metric] = v.get<std::vector<double>>();
      }
    }
    const auto& cells = rd.at(rj, "cells", p);
    if (!cells.is_object()) rd.fail(p + ".cells", "must be an object");
    for (const auto& [label, c] : cells.items()) {
      if (!c.is_array()) rd.fail(p + ".cells." + label, "must be an array of cell names");
      for (const auto& n : c) {
        if (!n.is_string()) rd.fail(p + ".cells." + label, "must be an array of cell names");
        r.cells[label].push_back(n.get<std::string>());
      }
    }
    h.runs.push_back(std::move(r));
  }
  const auto& acc = rd.at(j, "accepted", "");
  if (!acc.is_array()) rd.fail("accepted", "must be an array");
  for (size_t i = 0; i < acc.size(); ++i) {
    const std::string p = fmt::format("accepted[{}]", i);
    Acceptance a{rd.str(acc[i], "run", p), rd.str(acc[i], "reason", p), rd.str(acc[i], "date", p)};
    if (!ids.count(a.run))
      rd.fail(p + ".run", fmt::format("'{}' is not a run of this history", a.run));
    h.accepted.push_back(a);
  }
  return h;
}

void write_history(const std::string& file, const History& h) {
  write_text_atomic(file, to_json(h).dump(1) + "\n");
}

int RunDecision::regressions() const {
  int n = 0;
  for (const auto& s : series) n += s.verdict == "regression";
  return n;
}

double practical_threshold(const std::string& metric, double reference, const DecisionOptions& o) {
  const double abs =
      metric.rfind("orientation", 0) == 0 ? o.orientation_abs_deg : o.position_abs_um;
  return std::max(abs, o.rel * std::abs(reference));
}

namespace {

// One configuration × metric of run `i`, judged against `ref` (indices of
// reference runs, oldest first) within the series `series` (indices, oldest first).
SeriesDecision judge(const History& h, size_t i, const std::vector<size_t>& ref,
                     const std::vector<size_t>& series, const std::string& label,
                     const std::string& metric, const DecisionOptions& o) {
  SeriesDecision d;
  d.label = label;
  d.metric = metric;
  const auto& x = h.runs[i].values.at(label).at(metric);
  d.mean = mean_of(x);
  d.seeds = static_cast<int64_t>(x.size());
  std::vector<double> pooled;
  std::vector<const std::vector<double>*> groups{&x};
  for (size_t r : ref) {
    auto it = h.runs[r].values.find(label);
    if (it == h.runs[r].values.end() || !it->second.count(metric)) continue;
    const auto& v = it->second.at(metric);
    pooled.insert(pooled.end(), v.begin(), v.end());
    groups.push_back(&v);
    ++d.reference_runs;
  }
  if (pooled.empty()) {
    d.verdict = "first";
    return d;
  }
  d.reference_seeds = static_cast<int64_t>(pooled.size());
  d.reference_mean = mean_of(pooled);
  d.change = d.mean - d.reference_mean;
  d.threshold = practical_threshold(metric, d.reference_mean, o);
  auto [var, dof] = pooled_variance(groups);
  double se = 0;
  if (dof > 0) {
    d.noise_sd = std::sqrt(var);
    se = d.noise_sd * std::sqrt(1.0 / static_cast<double>(x.size()) + 1.0 / pooled.size());
  } else if (d.reference_runs >= 3) {  // one seed per run: the spread of the runs' values
    std::vector<double> means;
    for (const auto* g : groups) means.push_back(mean_of(*g));
    means.erase(means.begin());  // the run judged is not its own noise
    const double m = mean_of(means);
    double ss = 0;
    for (double v : means) ss += (v - m) * (v - m);
    dof = static_cast<int64_t>(means.size()) - 1;
    d.noise_sd = std::sqrt(ss / static_cast<double>(dof));
    se = d.noise_sd * std::sqrt(1.0 + 1.0 / static_cast<double>(means.size()));
  }
  const bool beyond = std::abs(d.change) > d.threshold;
  if (se > 0) {
    d.tested = true;
    d.t = d.change / se;
    const boost::math::students_t dist(static_cast<double>(dof));
    d.p = boost::math::cdf(boost::math::complement(dist, std::abs(d.t)));  // one-sided
  } else if (d.noise_sd == 0 && dof > 0) {
    d.tested = true;  // no noise at all (identical seeds): any change beyond the threshold
    d.p = d.change != 0 ? 0.0 : 1.0;
  }
  const bool significant = d.tested ? d.p < o.alpha : true;
  d.verdict = beyond && significant ? (d.change > 0 ? "regression" : "improvement") : "same";
  if (d.verdict != "regression") return d;
  // the step: the split of the series from the baseline that separates best
  size_t best = i;
  double best_t = -1;
  const size_t start = ref.empty() ? i : ref.front();
  std::vector<size_t> span;
  for (size_t s : series)
    if (s >= start && s <= i) span.push_back(s);
  for (size_t k = 1; k < span.size(); ++k) {
    std::vector<double> before, after;
    for (size_t q = 0; q < span.size(); ++q) {
      auto it = h.runs[span[q]].values.find(label);
      if (it == h.runs[span[q]].values.end() || !it->second.count(metric)) continue;
      auto& dst = q < k ? before : after;
      const auto& v = it->second.at(metric);
      dst.insert(dst.end(), v.begin(), v.end());
    }
    if (before.empty() || after.empty()) continue;
    const double diff = mean_of(after) - mean_of(before);
    const double sd = d.noise_sd > 0 ? d.noise_sd : 1.0;
    const double t = diff / (sd * std::sqrt(1.0 / before.size() + 1.0 / after.size()));
    if (t > best_t) best_t = t, best = span[k];
  }
  d.first_bad = h.runs[best].id;
  for (size_t q = 1; q < span.size(); ++q)
    if (span[q] == best) d.last_good = h.runs[span[q - 1]].id;
  return d;
}

}  // namespace

namespace {

// The decisions of runs 0..last in one pass: within each series the runs are
// judged in order, each configuration × metric keeping its reference (the
// baseline and the later runs that were not regressions), which an accepted
// run resets. Judging run s needs only runs up to s, so this is what deciding
// each run on its own gives, without judging the earlier runs again for each.
std::vector<RunDecision> decide_upto(const History& h, size_t last, const DecisionOptions& o) {
  std::vector<RunDecision> out;
  std::set<std::string> accepted;
  for (const auto& a : h.accepted) accepted.insert(a.run);
  size_t first = 0, baseline = 0;
  std::map<std::pair<std::string, std::string>, std::vector<size_t>> refs;
  std::vector<size_t> series;
  for (size_t s = 0; s <= last; ++s) {
    RunDecision d;
    d.run = h.runs[s].id;
    if (s > 0 && h.runs[s].series_key() != h.runs[s - 1].series_key()) {
      d.new_series = true;
      d.why_new = class_change(h.runs[s - 1], h.runs[s]);
    }
    if (s == 0 || d.new_series) {
      first = baseline = s;
      refs.clear();
      series.clear();
    }
    if (accepted.count(d.run) && s != baseline) {
      baseline = s;
      refs.clear();
    }
    series.push_back(s);
    d.series_start = h.runs[first].id;
    d.baseline = h.runs[baseline].id;
    for (const auto& [label, metrics] : h.runs[s].values)
      for (const auto& [metric, v] : metrics) {
        (void)v;
        auto& ref = refs[{label, metric}];
        if (s == baseline) {
          d.series.push_back(judge(h, s, {}, series, label, metric, o));
          ref.push_back(s);
          continue;
        }
        std::vector<size_t> window = ref;
        if (static_cast<int>(window.size()) > o.lookback)
          window.erase(window.begin() + 1,  // the baseline stays
                       window.end() - (o.lookback - 1));
        d.series.push_back(judge(h, s, window, series, label, metric, o));
        if (d.series.back().verdict != "regression") ref.push_back(s);
      }
    // regressions first
    std::stable_sort(d.series.begin(), d.series.end(), [](const auto& a, const auto& b) {
      return (a.verdict == "regression") > (b.verdict == "regression");
    });
    out.push_back(std::move(d));
  }
  return out;
}

}  // namespace

RunDecision decide(const History& h, size_t index, const DecisionOptions& o) {
  if (index >= h.runs.size()) throw Error("decide: no such run");
  return decide_upto(h, index, o).back();
}

std::vector<RunDecision> decide_all(const History& h, const DecisionOptions& o) {
  return h.runs.empty() ? std::vector<RunDecision>{} : decide_upto(h, h.runs.size() - 1, o);
}

}  // namespace octb
