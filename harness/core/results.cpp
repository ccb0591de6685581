#include "octbench/results.h"

#include <fmt/format.h>

#include <cmath>

#include "octbench/error.h"
#include "octbench/paired_stats.h"

namespace octb {
namespace {

// A JSON object read field by field; a field of the wrong type is an
// InputError naming its path. Fields read are removed from `rest`, which is
// what the record keeps as `extra`.
class Reader {
 public:
  Reader(const nlohmann::json& j, std::string path) : j_(j), path_(std::move(path)) {
    if (!j.is_object()) fail("", "must be an object");
    rest_ = j;
  }
  bool has(const char* k) const { return j_.contains(k) && !j_.at(k).is_null(); }
  // the path of field k: "FILE: cells[3].metrics" (the root's path is "FILE:" or "")
  std::string at(const std::string& k) const {
    if (path_.empty()) return k;
    return path_ + (path_.back() == ':' ? " " : ".") + k;
  }
  [[noreturn]] void fail(const std::string& k, const std::string& what) const {
    throw InputError(fmt::format("{} {}", k.empty() ? path_ : at(k), what));
  }
  const nlohmann::json& raw(const char* k) {
    rest_.erase(k);
    return j_.at(k);
  }
  double num(const char* k, double def = 0) {
    if (!has(k)) return take(k, def);
    const auto& v = raw(k);
    if (!v.is_number()) fail(k, "must be a number");
    return v.get<double>();
  }
  int64_t integer(const char* k, int64_t def = 0) {
    if (!has(k)) return take(k, def);
    const auto& v = raw(k);
    if (!v.is_number()) fail(k, "must be an integer");
    if (v.is_number_float()) {  // a whole number in range: a cast of anything else is undefined
      const double d = v.get<double>();
      if (!(std::abs(d) < 9e15) || d != std::floor(d)) fail(k, "must be an integer");
      return static_cast<int64_t>(d);
    }
    if (v.is_number_unsigned() && v.get<uint64_t>() > static_cast<uint64_t>(INT64_MAX))
      fail(k, "is out of range");
    return v.get<int64_t>();
  }
  std::string str(const char* k, const std::string& def = {}) {
    if (!has(k)) return take(k, def);
    const auto& v = raw(k);
    if (!v.is_string()) fail(k, "must be a string");
    return v.get<std::string>();
  }
  bool boolean(const char* k, bool def = false) {
    if (!has(k)) return take(k, def);
    const auto& v = raw(k);
    if (!v.is_boolean()) fail(k, "must be true or false");
    return v.get<bool>();
  }
  std::vector<double> numbers(const char* k) {
    std::vector<double> out;
    if (!has(k)) return take(k, out);
    const auto& v = raw(k);
    if (!v.is_array()) fail(k, "must be an array of numbers");
    for (size_t i = 0; i < v.size(); ++i) {
      if (!v[i].is_number()) fail(fmt::format("{}[{}]", k, i), "must be a number");
      out.push_back(v[i].get<double>());
    }
    return out;
  }
  std::optional<std::array<double, 2>> pair(const char* k) {
    if (!has(k)) return take(k, std::optional<std::array<double, 2>>());
    const auto v = numbers(k);
    if (v.size() != 2) fail(k, "must be two numbers");
    return std::array<double, 2>{v[0], v[1]};
  }
  /// A [lo, hi] pair at `k` into lo and hi; both left as they are when absent.
  void interval(const char* k, double& lo, double& hi) {
    if (auto v = pair(k)) {
      lo = (*v)[0];
      hi = (*v)[1];
    }
  }
  /// An object or array kept as it is, or `def`.
  nlohmann::json json(const char* k, const nlohmann::json& def) {
    if (!has(k)) return take(k, def);
    return raw(k);
  }
  const nlohmann::json& array(const char* k) {
    static const nlohmann::json empty = nlohmann::json::array();
    if (!has(k)) {
      rest_.erase(k);
      return empty;
    }
    const auto& v = raw(k);
    if (!v.is_array()) fail(k, "must be an array");
    return v;
  }
  /// f(element, its path "FIELD[i]") for each element of array k (none when absent).
  template <class F>
  void each(const char* k, F&& f) {
    const auto& list = array(k);
    for (size_t i = 0; i < list.size(); ++i) f(list[i], fmt::format("{}[{}]", at(k), i));
  }
  const nlohmann::json& object(const char* k) {
    if (!has(k)) fail(k, "is missing (it must be an object)");
    const auto& v = raw(k);
    if (!v.is_object()) fail(k, "must be an object");
    return v;
  }
  nlohmann::json rest() const { return rest_; }

 private:
  template <class T>
  T take(const char* k, T def) {
    rest_.erase(k);  // a null field is dropped
    return def;
  }
  const nlohmann::json& j_;
  std::string path_;
  nlohmann::json rest_;
};

void merge_extra(nlohmann::json& j, const nlohmann::json& extra) {
  for (const auto& [k, v] : extra.items())
    if (!j.contains(k)) j[k] = v;
}

MetricValue metric_value(const nlohmann::json& j, const std::string& path) {
  Reader r(j, path);
  return {r.num("mean"), r.num("std")};
}

Statistic statistic(const nlohmann::json& j, const std::string& path) {
  Reader r(j, path);
  Statistic s;
  s.mean = r.num("mean");
  s.std = r.num("std");
  s.ci95 = r.num("ci95");
  s.n = r.integer("n");
  if (r.has("sample_std")) s.sample_std = r.num("sample_std");
  return s;
}

// The label groups evaluate_poses writes.
constexpr const char* kGroups[] = {"position", "orientation"};

MetricGroup metric_group(const nlohmann::json& j, const std::string& path) {
  Reader r(j, path);
  MetricGroup g;
  g.unit = r.str("unit");
  g.mae_per_component = r.numbers("mae_per_component");
  g.acc_per_component = r.numbers("acc_per_component");
  const nlohmann::json rest =
      r.rest();  // the metrics: every field but unit and the per-component MAE and aCC
  for (const auto& [k, v] : rest.items()) {
    if (!v.is_object()) continue;
    g.values[k] = metric_value(v, r.at(k));
  }
  return g;
}

}  // namespace

const MetricValue* MetricGroup::find(const std::string& metric) const {
  auto it = values.find(metric);
  return it == values.end() ? nullptr : &it->second;
}

std::optional<double> UncertaintyFigures::figure(const std::string& name) const {
  // the members in the order of kUncertaintyFigures
  const std::array<std::optional<double>, kUncertaintyFigures.size()> each{
      nll, uce, nll_scaled, uce_scaled, nll_aux, uce_aux};
  for (size_t i = 0; i < each.size(); ++i)
    if (name == kUncertaintyFigures[i].key) return each[i];
  return std::nullopt;
}

const MetricValue* CellMetrics::find(const std::string& group, const std::string& metric) const {
  auto it = groups.find(group);
  return it == groups.end() ? nullptr : it->second.find(metric);
}

const Statistic* GroupResult::find(const std::string& group, const std::string& metric) const {
  auto it = groups.find(group);
  if (it == groups.end()) return nullptr;
  auto m = it->second.find(metric);
  return m == it->second.end() ? nullptr : &m->second;
}

Statistic Statistic::of(const std::vector<double>& v) {
  Statistic s;
  s.n = static_cast<int64_t>(v.size());
  if (v.empty()) return s;
  const double n = static_cast<double>(v.size());
  for (double x : v) s.mean += x / n;
  double var = 0;
  for (double x : v) var += (x - s.mean) * (x - s.mean);
  s.std = v.size() > 1 ? std::sqrt(var / (n - 1)) : 0;
  if (v.size() > 1) {  // the same Student-t interval the findings use (paired_stats.h)
    const MeanInterval t = t_interval(v);
    s.ci95 = t.hi - t.mean;
  }
  return s;
}

std::filesystem::path CellResult::dir(const std::string& run_folder) const {
  return std::filesystem::path(run_dir.empty() ? run_folder : run_dir) / "cells" / name;
}

std::string Findings::summary_line() const {
  const auto n = [&](const char* k) {
    auto it = counts.find(k);
    return it == counts.end() ? int64_t{0} : it->second;
  };
  std::string line =
      fmt::format("{} of {} reproduced, {} reversed, {} inconclusive", n("reproduced"),
                  findings.size(), n("reversed"), n("inconclusive"));
  if (n("not run") > 0) line += fmt::format(", {} not run", n("not run"));
  int64_t unlearnt = 0;
  for (const auto& f : findings) unlearnt += f.unlearnt.empty() ? 0 : 1;
  if (unlearnt > 0) line += fmt::format(" ({} of them on cells with an axis not learnt)", unlearnt);
  return line;
}

// --- to JSON ----------------------------------------------------------------

nlohmann::json to_json(const MetricGroup& g) {
  nlohmann::json j = nlohmann::json::object();
  if (!g.unit.empty()) j["unit"] = g.unit;
  for (const auto& [k, v] : g.values) j[k] = {{"mean", v.mean}, {"std", v.std}};
  if (!g.mae_per_component.empty()) j["mae_per_component"] = g.mae_per_component;
  if (!g.acc_per_component.empty()) j["acc_per_component"] = g.acc_per_component;
  return j;
}

nlohmann::json to_json(const CellMetrics& m) {
  nlohmann::json j{{"n", m.n}};
  for (const auto& [k, g] : m.groups) j[k] = to_json(g);
  if (m.nmse) j["nmse"] = *m.nmse;
  if (!m.label_max.empty()) j["label_max"] = m.label_max;
  if (m.failures) j["failures"] = *m.failures;
  if (m.uncertainty) {
    nlohmann::json u =
        m.uncertainty->detail.is_object() ? m.uncertainty->detail : nlohmann::json::object();
    u["kind"] = m.uncertainty->kind;
    for (const auto& f : kUncertaintyFigures)
      if (auto x = m.uncertainty->figure(f.key)) u[f.key] = *x;
    if (m.uncertainty->sigma_scale) u["sigma_scale"] = *m.uncertainty->sigma_scale;
    j["uncertainty"] = u;
  }
  merge_extra(j, m.extra);
  return j;
}

nlohmann::json to_json(const Statistic& s) {
  nlohmann::json j{{"mean", s.mean}, {"std", s.std}, {"ci95", s.ci95}, {"n", s.n}};
  if (s.sample_std) j["sample_std"] = *s.sample_std;
  return j;
}

nlohmann::json to_json(const CellResult& c) {
  nlohmann::json j{{"name", c.name},
                   {"key", c.key},
                   {"seed", c.seed},
                   {"status", c.status},
                   {"seconds", c.seconds}};
  if (!c.error.empty()) j["error"] = c.error;
  if (c.metrics) j["metrics"] = to_json(*c.metrics);
  if (!c.summary.is_null()) j["summary"] = c.summary;
  if (c.skipped) j["skipped"] = true;
  if (!c.cached_from.empty()) j["cached_from"] = c.cached_from;
  if (!c.run_dir.empty()) j["run_dir"] = c.run_dir;
  merge_extra(j, c.extra);
  return j;
}

nlohmann::json to_json(const GroupResult& g) {
  nlohmann::json j{{"key", g.key}, {"cells", g.cells}, {"failed", g.failed}, {"best", g.best}};
  for (const auto& [part, ms] : g.groups)
    for (const auto& [m, s] : ms) j[part][m] = to_json(s);
  if (g.nmse) j["nmse"] = to_json(*g.nmse);
  for (const auto& [k, st] : g.uncertainty) j["uncertainty"][k] = to_json(st);
  if (g.volume_failures) j["volume_failures"] = *g.volume_failures;
  return j;
}

nlohmann::json to_json(const Finding& f) {
  nlohmann::json j{{"text", f.text},
                   {"metric", f.metric},
                   {"paired", f.paired},
                   {"verdict", f.verdict},
                   {"seeds", nlohmann::json::array()}};
  if (!f.source.empty()) j["source"] = f.source;
  if (f.paper) j["paper"] = *f.paper;
  for (const auto& s : f.seeds) {
    nlohmann::json e{{"seed", s.seed},
                     {"volumes", s.volumes},
                     {"difference", s.difference},
                     {"ci95", {s.lo, s.hi}},
                     {s.paired ? "wilcoxon_p" : "welch_p", s.p},
                     {"better_cell", s.better_cell},
                     {"worse_cell", s.worse_cell}};
    if (s.better_wins >= 0) {
      e["median_difference"] = s.median;
      e["better_wins"] = s.better_wins;
    }
    if (s.better_epochs > 0 && s.worse_epochs > 0) {
      e["training"] = {
          {"better", {{"network_epochs", s.better_epochs}, {"seconds", s.better_seconds}}},
          {"worse", {{"network_epochs", s.worse_epochs}, {"seconds", s.worse_seconds}}}};
      if (!s.better_precision.empty()) e["training"]["better"]["precision"] = s.better_precision;
      if (!s.worse_precision.empty()) e["training"]["worse"]["precision"] = s.worse_precision;
    }
    j["seeds"].push_back(std::move(e));
  }
  if (!f.why.empty()) j["why"] = f.why;
  if (!f.test.empty()) j["test"] = f.test;
  if (f.ours) j["ours"] = *f.ours;
  if (f.difference)
    j["difference"] = {{"mean", f.difference->mean},
                       {"ci95", {f.difference->lo, f.difference->hi}},
                       {"p", f.difference->p}};
  if (!f.unlearnt.empty()) {
    j["unlearnt"] = nlohmann::json::array();
    for (const auto& u : f.unlearnt)
      j["unlearnt"].push_back(
          {{"seed", u.seed}, {"cell", u.cell}, {"axis", u.axis}, {"acc", u.acc}});
  }
  if (f.power)
    j["power"] = {{"seed_sd", f.power->sd},
                  {"seeds_for_80", f.power->seeds},
                  {"seeds_for_80_paper", f.power->seeds_paper},
                  {"max_seeds", f.power->max_seeds},
                  {"effect", f.power->effect},
                  {"effect_paper", f.power->effect_paper},
                  {"cpu_hours", f.power->cpu_hours},
                  {"cpu_hours_paper", f.power->cpu_hours_paper}};
  if (!f.still_learning.empty()) {
    j["still_learning"] = nlohmann::json::array();
    for (const auto& l : f.still_learning)
      j["still_learning"].push_back({{"seed", l.seed},
                                     {"cell", l.cell},
                                     {"network", l.network},
                                     {"best_epoch", l.best_epoch},
                                     {"epochs", l.epochs},
                                     {"val_decline", l.decline},
                                     {"slope_t", l.t},
                                     {"window", l.window}});
  }
  return j;
}

nlohmann::json to_json(const Findings& f) {
  nlohmann::json list = nlohmann::json::array();
  for (const auto& x : f.findings) list.push_back(to_json(x));
  nlohmann::json summary{{"claims", f.findings.size()}};
  for (const auto& [k, n] : f.counts) summary[k] = n;
  return {{"findings", list}, {"summary", summary}};
}

nlohmann::json to_json(const RunRecord& r) {
  nlohmann::json j{{"schema_version", r.schema_version},
                   {"kind", r.kind},
                   {"suite", r.suite},
                   {"tables", r.tables},
                   {"references", r.references},
                   {"claims", r.claims},
                   {"provenance", r.provenance},
                   {"cells", nlohmann::json::array()}};
  for (const auto& [k, v] :
       {std::pair<const char*, const std::string*>{"suite_file", &r.suite_file},
        {"description", &r.description},
        {"scale", &r.scale},
        {"shard", &r.shard}})
    if (!v->empty()) j[k] = *v;
  if (!r.table_metrics.empty()) j["table_metrics"] = r.table_metrics;
  for (const auto& c : r.cells) j["cells"].push_back(to_json(c));
  if (!r.datasets.empty()) j["datasets"] = r.datasets;
  if (!r.groups.empty()) {
    j["groups"] = nlohmann::json::array();
    for (const auto& g : r.groups) j["groups"].push_back(to_json(g));
  }
  if (r.findings) j["findings"] = to_json(*r.findings);
  merge_extra(j, r.extra);
  return j;
}

// --- from JSON --------------------------------------------------------------

CellMetrics cell_metrics_from_json(const nlohmann::json& j, const std::string& where) {
  Reader r(j, where);
  CellMetrics m;
  m.n = r.integer("n");
  for (const char* g : kGroups)
    if (r.has(g)) m.groups[g] = metric_group(r.object(g), r.at(g));
  if (r.has("nmse")) m.nmse = r.num("nmse");
  m.label_max = r.numbers("label_max");
  if (r.has("failures")) m.failures = r.integer("failures");
  if (r.has("uncertainty")) {
    Reader u(r.object("uncertainty"), r.at("uncertainty"));
    UncertaintyFigures f;
    f.detail = r.object("uncertainty");
    f.kind = u.str("kind");
    // the members in the order of kUncertaintyFigures: the first two required
    f.nll = u.num(kUncertaintyFigures[0].key);
    f.uce = u.num(kUncertaintyFigures[1].key);
    const std::array<std::optional<double>*, kUncertaintyFigures.size() - 2> rest{
        &f.nll_scaled, &f.uce_scaled, &f.nll_aux, &f.uce_aux};
    for (size_t i = 0; i < rest.size(); ++i)
      if (u.has(kUncertaintyFigures[i + 2].key)) *rest[i] = u.num(kUncertaintyFigures[i + 2].key);
    if (u.has("sigma_scale")) f.sigma_scale = u.num("sigma_scale");
    m.uncertainty = std::move(f);
  }
  m.extra = r.rest();
  return m;
}

CellResult cell_from_json(const nlohmann::json& j, const std::string& where) {
  Reader r(j, where);
  CellResult c;
  c.name = r.str("name");
  if (c.name.empty()) r.fail("name", "is missing: every cell has a name");
  // a cell's files are read from RUN/cells/NAME: a name is one path component
  if (c.name == "." || c.name == ".." ||
      c.name.find_first_of(std::string("/\\\0", 3)) != std::string::npos)
    r.fail("name", fmt::format("'{}' is not a cell name (one folder name, no '/')", c.name));
  c.key = r.json("key", nlohmann::json::object());
  if (!c.key.is_object()) r.fail("key", "must be an object");
  c.seed = r.integer("seed");
  c.status = r.str("status", "missing");
  c.error = r.str("error");
  c.seconds = r.num("seconds");
  if (r.has("metrics")) c.metrics = cell_metrics_from_json(r.object("metrics"), r.at("metrics"));
  c.summary = r.json("summary", nullptr);
  c.skipped = r.boolean("skipped");
  c.cached_from = r.str("cached_from");
  c.run_dir = r.str("run_dir");
  c.extra = r.rest();
  return c;
}

namespace {

GroupResult group_from_json(const nlohmann::json& j, const std::string& where) {
  Reader r(j, where);
  GroupResult g;
  g.key = r.json("key", nlohmann::json::object());
  for (const auto& c : r.array("cells")) {
    if (!c.is_string()) r.fail("cells", "must be cell names");
    g.cells.push_back(c.get<std::string>());
  }
  g.failed = r.integer("failed");
  g.best = r.boolean("best");
  for (const char* part : kGroups) {
    if (!r.has(part)) continue;
    for (const auto& [m, s] : r.object(part).items())
      g.groups[part][m] = statistic(s, r.at(part) + "." + m);
  }
  if (r.has("nmse")) g.nmse = statistic(r.object("nmse"), r.at("nmse"));
  if (r.has("uncertainty"))
    for (const auto& [k, st] : r.object("uncertainty").items())
      g.uncertainty[k] = statistic(st, r.at("uncertainty") + "." + k);
  if (r.has("volume_failures")) g.volume_failures = r.num("volume_failures");
  return g;
}

Finding finding_from_json(const nlohmann::json& j, const std::string& where) {
  Reader r(j, where);
  Finding f;
  f.text = r.str("text");
  f.metric = r.str("metric", "position.mae");
  f.source = r.str("source");
  f.paper = r.pair("paper");
  f.paired = r.boolean("paired", true);
  r.each("seeds", [&](const nlohmann::json& e, const std::string& path) {
    Reader s(e, path);
    SeedDifference d;
    d.seed = s.integer("seed");
    d.volumes = s.integer("volumes");
    d.difference = s.num("difference");
    s.interval("ci95", d.lo, d.hi);
    d.paired = !s.has("welch_p");
    d.p = d.paired ? s.num("wilcoxon_p", 1) : s.num("welch_p", 1);
    d.better_cell = s.str("better_cell");
    d.worse_cell = s.str("worse_cell");
    if (s.has("better_wins")) {
      d.better_wins = s.integer("better_wins");
      d.median = s.num("median_difference");
    }
    if (s.has("training")) {
      Reader t(s.object("training"), s.at("training"));
      Reader b(t.object("better"), t.at("better")), w(t.object("worse"), t.at("worse"));
      d.better_epochs = b.integer("network_epochs");
      d.better_seconds = b.num("seconds");
      d.worse_epochs = w.integer("network_epochs");
      d.worse_seconds = w.num("seconds");
      d.better_precision = b.str("precision");
      d.worse_precision = w.str("precision");
    }
    f.seeds.push_back(d);
  });
  f.verdict = r.str("verdict");
  f.why = r.str("why");
  f.test = r.str("test");
  f.ours = r.pair("ours");
  if (r.has("difference")) {
    Reader d(r.object("difference"), r.at("difference"));
    Finding::Difference x;
    x.mean = d.num("mean");
    d.interval("ci95", x.lo, x.hi);
    x.p = d.num("p", 1);
    f.difference = x;
  }
  r.each("unlearnt", [&](const nlohmann::json& e, const std::string& path) {
    Reader u(e, path);
    UnlearntAxis a;
    a.seed = u.integer("seed");
    a.cell = u.str("cell");
    a.axis = u.str("axis");
    a.acc = u.num("acc");
    f.unlearnt.push_back(a);
  });
  if (r.has("power")) {
    Reader w(r.object("power"), r.at("power"));
    Finding::Power x;
    x.sd = w.num("seed_sd");
    x.seeds = w.integer("seeds_for_80");
    x.seeds_paper = w.integer("seeds_for_80_paper", -1);
    x.max_seeds = w.integer("max_seeds", 1000);
    x.effect = w.num("effect");
    x.effect_paper = w.num("effect_paper");
    x.cpu_hours = w.num("cpu_hours");
    x.cpu_hours_paper = w.num("cpu_hours_paper");
    f.power = x;
  }
  r.each("still_learning", [&](const nlohmann::json& e, const std::string& path) {
    Reader u(e, path);
    StillLearning l;
    l.seed = u.integer("seed");
    l.cell = u.str("cell");
    l.network = u.str("network");
    l.best_epoch = u.integer("best_epoch");
    l.epochs = u.integer("epochs");
    l.decline = u.num("val_decline");
    l.t = u.num("slope_t");
    l.window = u.integer("window");
    f.still_learning.push_back(l);
  });
  return f;
}

// The suite's declarations in a run.json: load_suite() validated them when
// the run was made, but the file may come from anyone; the tables and the
// findings index into them, so their shape is checked here.
void check_strings(const nlohmann::json& v, const std::string& path) {
  if (!v.is_array()) throw InputError(path + " must be an array of strings");
  for (size_t i = 0; i < v.size(); ++i)
    if (!v[i].is_string()) throw InputError(fmt::format("{}[{}] must be a string", path, i));
}

void check_declarations(const RunRecord& run, const std::string& root) {
  const auto at = [&](const char* list, size_t i) {
    return fmt::format("{}{}{}[{}]", root, root.empty() ? "" : " ", list, i);
  };
  for (size_t i = 0; i < run.tables.size(); ++i) {
    const auto& t = run.tables[i];
    const std::string p = at("tables", i);
    if (!t.is_object()) throw InputError(p + " must be an object");
    if (!t.contains("columns") || !t["columns"].is_string())
      throw InputError(p + ".columns must be a string (a key of the cells)");
    for (const char* k : {"title", "caption", "rows"})
      if (t.contains(k) && !t[k].is_string())
        throw InputError(fmt::format("{}.{} must be a string", p, k));
    for (const char* k : {"order", "labels", "row_order", "row_labels", "parts", "metrics"})
      if (t.contains(k)) check_strings(t[k], p + "." + k);
    if (t.contains("parts"))
      for (const auto& x : t["parts"])
        if (x != "position" && x != "orientation")
          throw InputError(p + ".parts: unknown part " + x.dump() + " (position, orientation)");
    for (const auto& [a, b] :
         {std::pair<const char*, const char*>{"order", "labels"}, {"row_order", "row_labels"}}) {
      if (t.contains(b) && (!t.contains(a) || t[a].size() != t[b].size()))
        throw InputError(fmt::format("{}.{} must have as many entries as {}", p, b, a));
    }
    if (t.contains("where")) {
      if (!t["where"].is_object()) throw InputError(p + ".where must be an object");
      for (const auto& [k, v] : t["where"].items()) check_strings(v, p + ".where." + k);
    }
  }
  for (size_t i = 0; i < run.claims.size(); ++i) {
    const auto& c = run.claims[i];
    const std::string p = at("claims", i);
    if (!c.is_object()) throw InputError(p + " must be an object");
    if (!c.contains("text") || !c["text"].is_string())
      throw InputError(p + ".text must be a string");
    for (const char* k : {"metric", "source"})
      if (c.contains(k) && !c[k].is_string())
        throw InputError(fmt::format("{}.{} must be a string", p, k));
    if (c.contains("metric") && c["metric"] != "position.mae" && c["metric"] != "orientation.mae")
      throw InputError(p + ".metric must be \"position.mae\" or \"orientation.mae\"");
    for (const char* k : {"better", "worse", "where"}) {
      if (!c.contains(k)) {
        if (std::string(k) == "where") continue;
        throw InputError(fmt::format("{}.{} is missing", p, k));
      }
      if (!c[k].is_object()) throw InputError(fmt::format("{}.{} must be an object", p, k));
      for (const auto& [key, v] : c[k].items())
        if (!v.is_string()) throw InputError(fmt::format("{}.{}.{} must be a string", p, k, key));
    }
    if (c.contains("paper") && (!c["paper"].is_array() || c["paper"].size() != 2 ||
                                !c["paper"][0].is_number() || !c["paper"][1].is_number()))
      throw InputError(p + ".paper must be two numbers");
  }
  for (size_t i = 0; i < run.references.size(); ++i) {
    const auto& r = run.references[i];
    const std::string p = at("references", i);
    if (!r.is_object()) throw InputError(p + " must be an object");
    for (const char* k : {"label", "source", "dataset", "representation", "split"})
      if (r.contains(k) && !r[k].is_string())
        throw InputError(fmt::format("{}.{} must be a string", p, k));
    std::vector<std::string> numbers{"nmse", "position_mae_um", "orientation_mae_deg"};
    for (const auto& f : kUncertaintyFigures) numbers.push_back(f.key);
    for (const auto& k : numbers)
      if (r.contains(k) && !r[k].is_number())
        throw InputError(fmt::format("{}.{} must be a number", p, k));
  }
}

}  // namespace

Findings findings_from_json(const nlohmann::json& j, const std::string& where) {
  Reader r(j, where);
  Findings f;
  r.each("findings", [&](const nlohmann::json& e, const std::string& path) {
    f.findings.push_back(finding_from_json(e, path));
  });
  if (r.has("summary")) {
    for (const auto& [k, v] : r.object("summary").items()) {
      if (k == "claims") continue;
      if (!v.is_number_integer() ||
          (v.is_number_unsigned() && v.get<uint64_t>() > static_cast<uint64_t>(INT64_MAX)))
        r.fail("summary." + k, "must be a count");
      f.counts[k] = v.get<int64_t>();
    }
  }
  return f;
}

RunRecord run_from_json(const nlohmann::json& j, const std::string& where) {
  Reader r(j, where.empty() ? where : where + ":");
  RunRecord run;
  run.schema_version = static_cast<int>(r.integer("schema_version", 1));
  run.kind = r.str("kind", "octbench.run");
  run.suite = r.str("suite");
  run.suite_file = r.str("suite_file");
  run.description = r.str("description");
  run.scale = r.str("scale");
  run.shard = r.str("shard");
  run.provenance = r.json("provenance", nlohmann::json::object());
  for (const char* k : {"tables", "references", "claims"}) {
    nlohmann::json v = r.array(k);
    (std::string(k) == "tables"       ? run.tables
     : std::string(k) == "references" ? run.references
                                      : run.claims) = v;
  }
  if (r.has("table_metrics")) {
    const nlohmann::json v = r.array("table_metrics");
    check_strings(v, r.at("table_metrics"));
    for (const auto& x : v) run.table_metrics.push_back(x.get<std::string>());
  }
  if (!r.has("cells")) r.fail("cells", "is missing: not a run.json");
  r.each("cells", [&](const nlohmann::json& e, const std::string& path) {
    run.cells.push_back(cell_from_json(e, path));
  });
  if (r.has("datasets")) run.datasets = r.object("datasets");
  r.each("groups", [&](const nlohmann::json& e, const std::string& path) {
    run.groups.push_back(group_from_json(e, path));
  });
  if (r.has("findings")) run.findings = findings_from_json(r.object("findings"), r.at("findings"));
  run.extra = r.rest();
  check_declarations(run, where.empty() ? where : where + ":");
  return run;
}

}  // namespace octb
