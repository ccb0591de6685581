#include "octbench/run_results.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <set>
#include <sstream>

#include "octbench/atomic_file.h"
#include "octbench/cell_seconds.h"
#include "octbench/decide.h"
#include "octbench/findings.h"
#include "octbench/html_report.h"
#include "octbench/method.h"
#include "octbench/metric.h"
#include "octbench/read_file.h"
#include "octbench/reporter.h"

namespace octb {

void aggregate_run(RunRecord& run) {
  std::map<std::string, size_t> index;  // key text -> group
  std::vector<GroupResult> groups;
  std::vector<std::vector<const CellResult*>> members;
  for (const auto& c : run.cells) {
    const std::string k = c.key.dump();
    auto [it, fresh] = index.emplace(k, groups.size());
    if (fresh) {
      groups.emplace_back();
      groups.back().key = c.key;
      members.emplace_back();
    }
    GroupResult& g = groups[it->second];
    g.cells.push_back(c.name);
    if (!c.ok()) ++g.failed;
    if (c.ok() && c.metrics) members[it->second].push_back(&c);
  }
  for (size_t gi = 0; gi < groups.size(); ++gi) {
    GroupResult& g = groups[gi];
    const auto& ok = members[gi];
    if (ok.empty()) continue;
    for (const char* part : {"position", "orientation"}) {
      // every metric that every ok cell of the group has, registered here or
      // not (a plugin's, read back without the plugin; a run folder written
      // before a metric was registered lacks it)
      const auto first = ok.front()->metrics->groups.find(part);
      if (first == ok.front()->metrics->groups.end()) continue;
      for (const auto& [name, value] : first->second.values) {
        (void)value;
        std::vector<double> v, within;
        for (const CellResult* c : ok)
          if (const MetricValue* x = c->metrics->find(part, name)) {
            v.push_back(x->mean);
            within.push_back(x->std);
          }
        if (v.size() != ok.size()) continue;
        Statistic s = Statistic::of(v);
        s.sample_std = Statistic::of(within).mean;  // std over test samples, averaged over seeds
        g.groups[part][name] = s;
      }
    }
    std::vector<double> nm;
    for (const CellResult* c : ok)
      if (c->metrics->nmse) nm.push_back(*c->metrics->nmse);
    if (!nm.empty()) g.nmse = Statistic::of(nm);
    for (const auto& f : kUncertaintyFigures) {
      std::vector<double> v;
      for (const CellResult* c : ok)
        if (c->metrics->uncertainty)
          if (auto x = c->metrics->uncertainty->figure(f.key)) v.push_back(*x);
      if (v.size() == ok.size()) g.uncertainty[f.key] = Statistic::of(v);
    }
    // methods that register volume by volume report their failures (0 included)
    double vf = 0;
    bool reports = false;
    for (const CellResult* c : ok)
      if (c->metrics->failures) {
        vf += static_cast<double>(*c->metrics->failures);
        reports = true;
      }
    if (reports) g.volume_failures = vf / static_cast<double>(ok.size());
  }
  // best per dataset by position MAE
  std::map<std::string, std::pair<double, size_t>> best;
  for (size_t i = 0; i < groups.size(); ++i) {
    const Statistic* m = groups[i].find("position", "mae");
    if (!m) continue;
    const std::string d = key_value(groups[i].key, "dataset");
    if (!best.count(d) || m->mean < best[d].first) best[d] = {m->mean, i};
  }
  for (const auto& [d, b] : best) groups[b.second].best = true;
  run.groups = std::move(groups);
}

// A configuration value of a cell key: a column ("split", "dataset", ...), a
// method parameter, or a path into a component ("architecture.link"; the
// schema-1 spelling "architecture_params.link" and "method_params.NAME" too).
std::string key_value(const nlohmann::json& key, const std::string& name) {
  const auto text = [](const nlohmann::json& v) -> std::string {
    if (v.is_string()) return v.get<std::string>();
    if (v.is_object()) return v.value("name", std::string());
    if (v.is_number_float()) return fmt::format("{:g}", v.get<double>());
    return v.dump();
  };
  const auto dot = name.find('.');
  if (dot == std::string::npos) {
    if (key.contains(name)) return text(key[name]);
    if (key.contains("params") && key["params"].contains(name)) return text(key["params"][name]);
    return "";
  }
  if (!key.contains("params") || !key["params"].is_object()) return "";
  std::string head = name.substr(0, dot), rest = name.substr(dot + 1);
  const nlohmann::json* node = &key["params"];
  const std::string suffix = "_params";
  if (head == "method_params") {
    head = rest.substr(0, rest.find('.'));
    rest = rest.find('.') == std::string::npos ? "" : rest.substr(rest.find('.') + 1);
  } else if (head.size() > suffix.size() &&
             head.compare(head.size() - suffix.size(), suffix.size(), suffix) == 0) {
    head = head.substr(0, head.size() - suffix.size());
  }
  for (;;) {
    if (!node->is_object() || !node->contains(head)) return "";
    node = &(*node)[head];
    if (rest.empty()) return text(*node);
    if (!node->is_object() || !node->contains("params")) return "";
    node = &(*node)["params"];
    const auto d = rest.find('.');
    head = rest.substr(0, d);
    rest = d == std::string::npos ? "" : rest.substr(d + 1);
  }
}

double cell_training_seconds(const CellResult& c) {
  const bool trained =
      c.summary.is_object() && c.summary.contains("seconds") && c.summary["seconds"].is_number();
  return trained ? c.summary["seconds"].get<double>() : c.seconds;
}

std::optional<double> cell_cpu_seconds(const CellResult& c) {
  if (!c.summary.is_object()) return std::nullopt;
  const auto it = c.summary.find("cpu_seconds");
  if (it == c.summary.end() || !it->is_number()) return std::nullopt;
  return it->get<double>();
}

std::string key_display(const nlohmann::json& key, const std::string& name) {
  std::string v = key_value(key, name);
  // COMPONENT.PARAM (or COMPONENT_params.PARAM) naming a file parameter: the file's name;
  // an Int whose 0 stands for a derived value (ParamSpec::zero_means): that value
  const auto dot = name.find('.');
  if (v.empty() || dot == std::string::npos || !key.contains("method") ||
      !key["method"].is_string() || !key.contains("params") || !key["params"].is_object())
    return v;
  std::string head = name.substr(0, dot);
  const std::string param = name.substr(dot + 1);
  if (head.size() > 7 && head.compare(head.size() - 7, 7, "_params") == 0)
    head = head.substr(0, head.size() - 7);
  const auto* me = methods().find(key["method"].get<std::string>());
  if (!me || !key["params"].contains(head) || !key["params"][head].is_object()) return v;
  for (const auto& spec : me->params) {
    if (spec.name != head || spec.type != ParamType::Component) continue;
    std::string error;
    const auto* declared =
        component_params(spec.registry, key["params"][head].value("name", std::string()), error);
    if (!declared) return v;
    for (const auto& p : *declared) {
      if (p.name != param) continue;
      if (p.is_file) return std::filesystem::path(v).filename().string();
      if (p.type == ParamType::Int && v == "0" && !p.zero_means.empty()) return p.zero_means;
    }
  }
  return v;
}

nlohmann::json upgrade_cell_key(const nlohmann::json& key) {
  if (key.contains("params") || !key.contains("method") || !key["method"].is_string()) return key;
  const std::string method = key["method"];
  const MethodEntry* e = methods().find(method);
  if (!e) return key;
  try {
    std::vector<ParamIssue> issues;
    const Params resolved = resolve_params(e->params, schema1_params(method, key), issues);
    if (!issues.empty()) return key;
    nlohmann::json out{{"dataset", key.value("dataset", std::string())}, {"method", method}};
    for (const auto& [k, v] : method_columns(*e, resolved)) out[k] = v;
    out["params"] = configuration_json(e->params, resolved);
    if (key.contains("training")) out["training"] = key["training"];
    return out;
  } catch (const InputError&) {
    return key;
  } catch (
      const nlohmann::json::exception&) {  // a field of the wrong type: run_from_json says which
    return key;
  }
}

RunRecord read_run(const std::string& dir_or_file) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::path p = fs::is_directory(dir_or_file, ec) ? fs::path(dir_or_file) / "run.json"
                                                       : fs::path(dir_or_file);
  std::ifstream f(p);
  if (!f)
    throw InputError(
        fmt::format("'{}' is missing: give a run folder written by `octbench run`", p.string()));
  auto j = nlohmann::json::parse(f, nullptr, false);
  if (j.is_discarded() || !j.is_object() || !j.contains("cells") || !j["cells"].is_array())
    throw InputError(fmt::format("'{}' is not a run.json", p.string()));
  upgrade_run(j);
  return run_from_json(j, p.string());
}

void upgrade_run(nlohmann::json& run) {
  // a version that is not a whole number is left for run_from_json to refuse, with its path
  if (const auto v = run.find("schema_version");
      v != run.end() && !v->is_null() && (!v->is_number_integer() || v->get<int64_t>() >= 2))
    return;
  for (const char* list : {"cells", "groups"})
    if (run.contains(list) && run[list].is_array())
      for (auto& c : run[list])
        if (c.contains("key")) c["key"] = upgrade_cell_key(c["key"]);
  run["schema_version"] = 2;
}

namespace {

// "mean ± std": one seed: std over test samples (the paper's form); several:
// std across seeds with the 95 % CI in brackets.
// The spread a statistic is shown with: the std across seeds, or over test samples for one seed.
double spread_of(const Statistic& s) { return s.n > 1 ? s.std : s.sample_std.value_or(0.0); }

std::string fmt_stat(const Statistic& s, const char* f) {
  if (s.n > 1)
    return fmt::format(fmt::runtime(std::string(f) + " ± " + f + " [±" + f + "]"), s.mean,
                       spread_of(s), s.ci95);
  return fmt::format(fmt::runtime(std::string(f) + " ± " + f), s.mean, spread_of(s));
}

// A metric's entry of a table: mean ± spread with its decimals, or the mean alone.
std::string metric_cell(const Statistic& s, const MetricColumn& c, bool position) {
  const std::string f =
      fmt::format("{{:.{}f}}", position ? c.position_decimals : c.orientation_decimals);
  return c.spread ? fmt_stat(s, f.c_str()) : fmt::format(fmt::runtime(f), s.mean);
}

// A statistic the group may lack (a metric registered after the run): zero.
const Statistic& stat_of(const GroupResult& g, const std::string& part, const char* metric) {
  static const Statistic none;
  const Statistic* s = g.find(part, metric);
  return s ? *s : none;
}

}  // namespace

namespace {

// The architecture's and representation's parameters of a group, as
// "name=value" by "architecture.name" (a method's are under its own name).
std::map<std::string, std::string> component_params(const nlohmann::json& key) {
  std::map<std::string, std::string> out;
  if (!key.contains("params") || !key["params"].is_object()) return out;
  for (const auto& [component, v] : key["params"].items())
    if (v.is_object() && v.contains("params") && v["params"].is_object())
      for (const auto& [name, value] : v["params"].items())
        out[component + "." + name] = key_display(key, component + "_params." + name);
    else if (!v.is_object() && component != "split")  // a method's own (cnn's uncertainty)
      out["#" + key.value("method", std::string()) + "." + component] =
          v.is_string() ? v.get<std::string>() : v.dump();
  return out;
}

// "link=residual, width=0.25": the parameters that differ between the groups,
// so that two rows of one architecture can be told apart ("" for every row
// when none differ).
std::vector<std::string> differing_params(const std::vector<GroupResult>& groups) {
  std::vector<std::map<std::string, std::string>> each;
  std::map<std::string, std::set<std::string>> values;
  for (const auto& g : groups) {
    each.push_back(component_params(g.key));
    for (const auto& [k, v] : each.back()) values[k].insert(v);
  }
  // a parameter some groups leave out (at its default: ParamSpec::keyed_at_default) differs,
  // among the groups of its method (an architecture's parameters differ with the architecture)
  for (auto& [k, set] : values)
    for (size_t i = 0; i < each.size(); ++i)
      if (k[0] == '#' && !each[i].count(k) &&
          k.substr(1, k.find('.') - 1) == groups[i].key.value("method", std::string()))
        set.insert(std::string(1, '\0') + "absent");  // no value a key has
  std::vector<std::string> out;
  for (const auto& m : each) {
    std::string cell;
    for (const auto& [k, v] : m)
      if (values[k].size() > 1)
        cell += fmt::format("{}{}={}", cell.empty() ? "" : ", ", k.substr(k.find('.') + 1), v);
    out.push_back(cell);
  }
  return out;
}

}  // namespace

namespace {

// A configuration's seeds column: its seed count, "ensemble of N" for an
// ensemble cell (a suite's `ensemble = true`), and its failed cells.
std::string seeds_text(const GroupResult& g) {
  const auto& k = g.key;
  const Statistic* mae = g.find("position", "mae");
  const int64_t n = mae ? mae->n : 0;
  const std::string seeds = k.contains("ensemble") && k["ensemble"].is_array()
                                ? fmt::format("ensemble of {}", k["ensemble"].size())
                                : std::to_string(n);
  return g.failed ? fmt::format("{} ({} failed)", seeds, g.failed) : seeds;
}

// NLL and UCE (Laves et al.'s, octbench/uncertainty.h): the figures some
// configuration of the run has (one that predicts variances).
std::vector<const UncertaintyFigureName*> uncertainty_columns_of(const RunRecord& run) {
  std::vector<const UncertaintyFigureName*> cols;
  for (const auto& f : kUncertaintyFigures)
    if (std::any_of(run.groups.begin(), run.groups.end(),
                    [&](const GroupResult& g) { return g.uncertainty.count(f.key) > 0; }))
      cols.push_back(&f);
  return cols;
}

std::string uncertainty_cell(const GroupResult& g, const UncertaintyFigureName& f) {
  auto it = g.uncertainty.find(f.key);
  if (it == g.uncertainty.end()) return "";
  const Statistic& st = it->second;
  const double times = f.shown_times;
  return st.n > 1 ? fmt::format("{:.3f} ± {:.3f}", times * st.mean, times * st.std)
                  : fmt::format("{:.3f}", times * st.mean);
}

constexpr const char* kUncertaintyNote =
    "NLL, UCE: Laves et al.'s Gaussian NLL and uncertainty calibration error (× 100, as their "
    "logs print it) on labels / label_max; σ-scaled: one factor fitted on the validation "
    "split; aux: their auxiliary recalibration (a 1-16-1 network on log σ²) fitted on the "
    "validation split (docs/metrics.md, \"Uncertainty\")";

}  // namespace

ResultTable result_table(const RunRecord& run, bool uncertainty_columns) {
  ResultTable t;
  t.title = fmt::format("{}: one row per configuration", run.suite.empty() ? "run" : run.suite);
  // a "vol. failed" column when a method of the run reports per-volume failures
  bool vol_col = false;
  for (const auto& g : run.groups) vol_col = vol_col || g.volume_failures.has_value();
  t.header = {"dataset", "architecture", "representation", "split", "seeds"};
  const auto params = differing_params(run.groups);
  const bool params_col =
      std::any_of(params.begin(), params.end(), [](const auto& p) { return !p.empty(); });
  if (params_col) t.header.insert(t.header.begin() + 4, "params");
  if (vol_col) t.header.push_back("vol. failed");
  const size_t first_metric = t.header.size();
  const auto columns = table_columns(run.table_metrics);
  size_t pos_mae = first_metric;  // the bold column: position MAE, else the first metric
  for (size_t k = 0; k < columns.size(); ++k)
    if (columns[k].first == "mae") pos_mae = first_metric + k;
  for (const char* part : {"position", "orientation"}) {
    const bool pos = std::string(part) == "position";
    for (const auto& [name, col] : columns) {
      const MetricEntry* e = metrics().find(name);
      const bool in_label_units = e && e->unit == "label";
      t.header.push_back(fmt::format("{} {}{}", pos ? "pos." : "orient.", col.label,
                                     in_label_units ? (pos ? " (µm)" : " (°)") : ""));
    }
  }
  t.header.push_back("nMSE");
  // NLL and UCE (Laves et al.'s, octbench/uncertainty.h): a column for each figure a
  // configuration has (one that predicts variances)
  std::vector<const UncertaintyFigureName*> unc_cols;
  if (uncertainty_columns) unc_cols = uncertainty_columns_of(run);
  for (const UncertaintyFigureName* f : unc_cols) t.header.push_back(f->column);
  // what each configuration cost: its ok cells' training time (the trainer's own clock,
  // resumed parts included; a cell that trains nothing, an ensemble, its evaluation)
  std::map<std::string, const CellResult*> cell_of;
  for (const auto& c : run.cells) cell_of[c.name] = &c;
  const auto hours = [&](const GroupResult& g) -> std::string {
    double s = 0;
    bool any = false;
    for (const auto& name : g.cells) {
      auto it = cell_of.find(name);
      if (it == cell_of.end() || !it->second->ok()) continue;
      s += cell_training_seconds(*it->second);
      any = true;
    }
    return any ? fmt::format("{:.2f}", s / 3600) : "";
  };
  t.header.push_back("hours");
  for (size_t gi = 0; gi < run.groups.size(); ++gi) {
    const auto& g = run.groups[gi];
    const auto& k = g.key;
    std::vector<std::string> r{key_value(k, "dataset"), key_value(k, "architecture"),
                               key_value(k, "representation"), key_value(k, "split")};
    if (params_col) r.push_back(params[gi]);
    r.push_back(seeds_text(g));
    if (vol_col) r.push_back(g.volume_failures ? fmt::format("{:g}", *g.volume_failures) : "");
    for (const char* part : {"position", "orientation"}) {
      if (!g.groups.count(part)) {
        for (size_t k = 0; k < columns.size(); ++k) r.push_back(k == 0 ? "failed" : "");
        continue;
      }
      const bool pos = std::string(part) == "position";
      for (const auto& [name, col] : columns)
        r.push_back(metric_cell(stat_of(g, part, name.c_str()), col, pos));
    }
    r.push_back(g.nmse ? fmt::format("{:.6f}", g.nmse->mean) : "");
    for (const UncertaintyFigureName* f : unc_cols) r.push_back(uncertainty_cell(g, *f));
    r.push_back(hours(g));
    t.rows.push_back(r);
    std::vector<bool> b(r.size(), false);
    b[pos_mae] = g.best;
    t.bold.push_back(b);
  }
  t.notes.push_back(
      "bold: best position MAE per dataset; ± is the std over test samples (one seed) or across "
      "seeds with [95 % CI]");
  {
    const std::string cpu = run.provenance.is_object() ? run.provenance.value("cpu", "") : "";
    t.notes.push_back(fmt::format(
        "hours: the configuration's training time summed over its seeds (the trainer's clock, "
        "resumed parts included; an ensemble cell's: its evaluation){}",
        cpu.empty() ? "" : fmt::format(", on {} (provenance has the threads)", cpu)));
  }
  if (vol_col)
    t.notes.push_back(
        "vol. failed: test volumes a method could not register (mean over seeds), predicted as the "
        "training mean and counted in every metric");
  if (!unc_cols.empty()) t.notes.push_back(kUncertaintyNote);
  return t;
}

std::optional<ResultTable> uncertainty_table(const RunRecord& run) {
  const auto cols = uncertainty_columns_of(run);
  if (cols.empty()) return std::nullopt;
  ResultTable t;
  t.title = fmt::format("{}: predictive uncertainty per configuration",
                        run.suite.empty() ? "run" : run.suite);
  t.header = {"dataset", "architecture", "representation", "split", "seeds", "nMSE"};
  const auto params = differing_params(run.groups);
  const bool params_col =
      std::any_of(params.begin(), params.end(), [](const auto& p) { return !p.empty(); });
  if (params_col) t.header.insert(t.header.begin() + 4, "params");
  const size_t first_number = t.header.size() - 1;  // nMSE, then the figures
  for (const UncertaintyFigureName* f : cols) t.header.push_back(f->column);
  // each row's numbers (nMSE, then the figures in column order), for the bold
  std::vector<std::vector<std::optional<double>>> numbers;
  std::vector<std::string> datasets;
  for (size_t gi = 0; gi < run.groups.size(); ++gi) {
    const auto& g = run.groups[gi];
    if (g.uncertainty.empty()) continue;
    const auto& k = g.key;
    std::vector<std::string> r{key_value(k, "dataset"), key_value(k, "architecture"),
                               key_value(k, "representation"), key_value(k, "split")};
    if (params_col) r.push_back(params[gi]);
    r.push_back(seeds_text(g));
    r.push_back(g.nmse ? fmt::format("{:.6f}", g.nmse->mean) : "");
    std::vector<std::optional<double>> x{g.nmse ? std::optional<double>(g.nmse->mean)
                                                : std::nullopt};
    for (const UncertaintyFigureName* f : cols) {
      r.push_back(uncertainty_cell(g, *f));
      auto it = g.uncertainty.find(f->key);
      x.push_back(it == g.uncertainty.end() ? std::nullopt
                                            : std::optional<double>(it->second.mean));
    }
    t.rows.push_back(r);
    numbers.push_back(x);
    datasets.push_back(key_value(k, "dataset"));
  }
  // the lowest of each column per dataset (lower is better for all of them)
  t.bold.assign(t.rows.size(), std::vector<bool>(t.header.size(), false));
  const size_t n_numbers = 1 + cols.size();
  for (size_t j = 0; j < n_numbers; ++j)
    for (size_t i = 0; i < t.rows.size(); ++i) {
      if (!numbers[i][j]) continue;
      bool lowest = true;
      for (size_t o = 0; o < t.rows.size() && lowest; ++o)
        lowest = !(datasets[o] == datasets[i] && numbers[o][j] && *numbers[o][j] < *numbers[i][j]);
      t.bold[i][first_number + j] = lowest && t.rows.size() > 1;
    }
  t.notes.push_back(
      "bold: the lowest of each column per dataset; ± is the std across seeds; the accuracy "
      "and the hours of these configurations are in the table one row per configuration");
  t.notes.push_back(kUncertaintyNote);
  return t;
}

namespace {

// The suite's [[references]]: published results, in a table of their own
// (their labels are long, and they have no architecture or seeds).
std::optional<ResultTable> references_table(const RunRecord& run) {
  const auto& refs = run.references;
  if (refs.empty()) return std::nullopt;
  ResultTable t;
  t.title = fmt::format("{}: published results to compare with (not measured by this run)",
                        run.suite.empty() ? "run" : run.suite);
  t.header = {"reference",       "dataset", "representation", "split", "pos. MAE (µm)",
              "orient. MAE (°)", "nMSE"};
  // the published NLL and UCE: a column for each figure a reference gives
  std::vector<const UncertaintyFigureName*> unc_cols;
  for (const auto& f : kUncertaintyFigures)
    if (std::any_of(refs.begin(), refs.end(),
                    [&](const nlohmann::json& ref) { return ref.contains(f.key); })) {
      unc_cols.push_back(&f);
      t.header.push_back(f.column);
    }
  for (const auto& ref : refs) {
    std::vector<std::string> r{ref.value("label", std::string("reference")),
                               ref.value("dataset", std::string()),
                               ref.value("representation", std::string()),
                               ref.value("split", std::string()),
                               "",
                               "",
                               ""};
    if (ref.contains("position_mae_um"))
      r[4] = fmt::format("{:.2f}", ref["position_mae_um"].get<double>());
    if (ref.contains("orientation_mae_deg"))
      r[5] = fmt::format("{:.3f}", ref["orientation_mae_deg"].get<double>());
    if (ref.contains("nmse")) r[6] = fmt::format("{:.6f}", ref["nmse"].get<double>());
    for (const UncertaintyFigureName* f : unc_cols)
      r.push_back(ref.contains(f->key)
                      ? fmt::format("{:.3f}", f->shown_times * ref[f->key].get<double>())
                      : "");
    t.rows.push_back(r);
    t.bold.emplace_back(r.size(), false);
    t.notes.push_back(fmt::format("{}: {}", ref.value("label", std::string("reference")),
                                  ref.value("source", std::string("source not given"))));
  }
  return t;
}

}  // namespace

std::vector<ResultTable> layout_tables(const RunRecord& run) {
  std::vector<ResultTable> out;
  for (const auto& spec : run.tables) {
    ResultTable t;
    t.title = spec.value("title", std::string("table"));
    const std::string col_key = spec.at("columns"), row_key = spec.value("rows", std::string());
    const nlohmann::json where = spec.value("where", nlohmann::json::object());
    // the table's metric rows: its own `metrics`, else the suite's, else the default columns
    std::vector<std::string> names = run.table_metrics;
    if (spec.contains("metrics") && spec["metrics"].is_array()) {
      names.clear();
      for (const auto& m : spec["metrics"])
        if (m.is_string()) names.push_back(m.get<std::string>());
    }
    const auto columns = table_columns(names);
    std::vector<const GroupResult*> groups;
    for (const auto& g : run.groups) {
      bool ok = true;
      for (const auto& [k, v] : where.items()) {
        const std::string x = key_value(g.key, k);
        bool any = false;
        for (const auto& w : v) any |= w.get<std::string>() == x;  // any of the listed values
        ok &= any;
      }
      if (ok) groups.push_back(&g);
    }
    auto values = [&](const std::string& key, const char* order_name) {
      std::vector<std::string> v;
      if (spec.contains(order_name)) {
        for (const auto& x : spec[order_name]) v.push_back(x);
        return v;
      }
      for (const auto* g : groups) {
        const auto x = key_value(g->key, key);
        if (std::find(v.begin(), v.end(), x) == v.end()) v.push_back(x);
      }
      return v;
    };
    const auto cols = values(col_key, "order");
    const auto rows = row_key.empty() ? std::vector<std::string>{""} : values(row_key, "row_order");
    std::vector<std::string> col_labels = cols, row_labels = rows;
    // a file parameter's values are paths: labelled by the file's name
    for (size_t i = 0; i < cols.size(); ++i)
      for (const auto* g : groups)
        if (key_value(g->key, col_key) == cols[i]) {
          col_labels[i] = key_display(g->key, col_key);
          break;
        }
    if (spec.contains("labels")) col_labels = spec["labels"].get<std::vector<std::string>>();
    if (spec.contains("row_labels"))
      row_labels = spec["row_labels"].get<std::vector<std::string>>();
    std::vector<std::string> parts =
        spec.value("parts", std::vector<std::string>{"position", "orientation"});
    const size_t label_cols = row_key.empty() ? 1 : 2;
    t.spans.emplace_back("", label_cols);
    for (size_t c = 0; c < label_cols; ++c) t.header.push_back("");
    for (const auto& part : parts) {
      t.spans.emplace_back(part == "position" ? "Position" : "Orientation", cols.size());
      for (const auto& l : col_labels) t.header.push_back(l);
    }
    auto find = [&](const std::string& row, const std::string& col) -> const GroupResult* {
      for (const auto* g : groups)
        if (key_value(g->key, col_key) == col &&
            (row_key.empty() || key_value(g->key, row_key) == row))
          return g;
      return nullptr;
    };
    for (const auto& part : parts)
      t.figure.push_back({part == "position" ? "Position MAE" : "Orientation MAE",
                          part == "position" ? "µm" : "°",
                          {},
                          {},
                          {}});
    for (size_t ri = 0; ri < rows.size(); ++ri) {
      for (size_t pi = 0; pi < parts.size(); ++pi)
        for (size_t ci = 0; ci < cols.size(); ++ci) {
          auto& panel = t.figure[pi];
          panel.labels.push_back(row_key.empty() ? col_labels[ci]
                                                 : row_labels[ri] + ", " + col_labels[ci]);
          const auto* g = find(rows[ri], cols[ci]);
          if (!g || !g->groups.count(parts[pi])) {
            panel.value.push_back(std::nan(""));
            panel.error.push_back(std::nan(""));
            continue;
          }
          const auto& s = stat_of(*g, parts[pi], "mae");
          panel.value.push_back(s.mean);
          panel.error.push_back(spread_of(s));  // the spread the table prints
        }
      for (size_t mi = 0; mi < columns.size(); ++mi) {
        const char* m = columns[mi].first.c_str();
        const MetricColumn& mc = columns[mi].second;
        const MetricEntry* me = metrics().find(columns[mi].first);
        const bool in_label_units = me && me->unit == "label";
        std::vector<std::string> r;
        if (!row_key.empty()) r.push_back(mi == 0 ? row_labels[ri] : "");
        r.push_back(mc.label);
        std::vector<bool> b(r.size(), false);
        for (const auto& part : parts) {
          const bool pos = part == "position";
          std::vector<double> v;
          for (const auto& col : cols) {
            const auto* g = find(rows[ri], col);
            if (!g || !g->groups.count(part)) {
              r.push_back("–");
              v.push_back(std::nan(""));
              continue;
            }
            const auto& s = stat_of(*g, part, m);
            v.push_back(s.mean);
            r.push_back(metric_cell(s, mc, pos) +
                        (in_label_units ? (pos ? " µm" : "°") : std::string()));
          }
          // the best of the row: lowest error, highest correlation
          size_t best = v.size();
          for (size_t c = 0; c < v.size(); ++c) {
            if (std::isnan(v[c])) continue;
            if (best == v.size() || (mc.higher_is_better ? v[c] > v[best] : v[c] < v[best]))
              best = c;
          }
          for (size_t c = 0; c < v.size(); ++c) b.push_back(c == best && v.size() > 1);
        }
        t.rows.push_back(r);
        t.bold.push_back(b);
      }
    }
    // no figure of empty axes while none of the table's cells has ended (a run still going)
    const bool any = std::any_of(t.figure.begin(), t.figure.end(), [](const BarPanel& p) {
      return std::any_of(p.value.begin(), p.value.end(), [](double v) { return !std::isnan(v); });
    });
    if (!any) t.figure.clear();
    t.notes.push_back(spec.value("caption", std::string()));
    if (t.notes.back().empty()) t.notes.pop_back();
    t.notes.push_back(
        "bold: best of each row; MAE ± std over test samples (one seed) or across seeds [95 % CI]");
    out.push_back(t);
  }
  return out;
}

std::vector<ResultTable> all_tables(const RunRecord& run) {
  std::vector<ResultTable> t{result_table(run, false)};
  if (auto u = uncertainty_table(run)) t.push_back(std::move(*u));
  if (auto r = references_table(run)) t.push_back(std::move(*r));
  for (auto& x : layout_tables(run)) t.push_back(std::move(x));
  if (run.findings && !run.findings->findings.empty()) t.push_back(findings_table(*run.findings));
  // a --decide run: its claims before -> after (decide.json, as write_run_reports found it)
  if (run.findings && run.extra.contains("decide") && run.extra["decide"].is_object() &&
      run.extra["decide"].contains("claims"))
    t.push_back(decided_table({DecidedRun{run.suite, run.extra["decide"], *run.findings, {}}}));
  return t;
}

void Reporter::tables(const std::vector<ResultTable>&, std::ostream&) {
  throw InputError(
      "this reporter renders whole runs only (it does not override Reporter::tables); give "
      "--reporter console, markdown, csv, latex or json");
}

RunRecord write_run_reports(const std::string& dir, RunRecord run) {
  aggregate_run(run);
  run.findings = compute_findings(run, dir);
  const std::filesystem::path d(dir);
  run.extra.erase("decide");
  if (std::filesystem::exists(d / "decide.json"))
    if (auto j = read_json_or_null((d / "decide.json").string());
        j.is_object() && j.contains("claims"))
      run.extra["decide"] = std::move(j);
  write_text_atomic((d / "run.json").string(), to_json(run).dump(2) + "\n");
  for (const auto* e : reporters().entries()) {
    if (!e->table_file) continue;  // run.json is that reporter's file
    std::ostringstream s;
    e->create()->report(run, s);
    write_text_atomic((d / ("table." + e->extension)).string(), s.str());
  }
  size_t k = 0;
  for (const auto& t : layout_tables(run)) {
    ++k;
    if (!t.figure.empty())
      write_text_atomic((d / fmt::format("figure-{}.svg", k)).string(),
                        svg_bar_chart(t.title, t.figure));
  }
  write_text_atomic((d / "report.html").string(), html_report(dir, run));
  return run;
}

}  // namespace octb
