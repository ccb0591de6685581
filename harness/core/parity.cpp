#include "octbench/parity.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>

#include "octbench/error.h"
#include "octbench/findings.h"
#include "octbench/training_settings.h"

namespace octb {
namespace {

// seed -> cell, by configuration (the key without its training settings)
struct Side {
  std::map<std::string, std::map<int64_t, const CellResult*>> configs;
  std::map<std::string, std::string> names;  // configuration -> its cells' name without the seed
  std::map<std::string, nlohmann::json> training;
};

std::string without_seed(const std::string& name, int64_t seed) {
  const std::string tail = fmt::format("-s{}", seed);
  if (name.size() > tail.size() && name.compare(name.size() - tail.size(), tail.size(), tail) == 0)
    return name.substr(0, name.size() - tail.size());
  return name;
}

Side side_of(const RunRecord& r) {
  Side s;
  for (const auto& c : r.cells) {
    if (!c.ok() || !c.metrics || c.key.contains("ensemble")) continue;
    nlohmann::json k = c.key;
    const nlohmann::json training = k.value("training", nlohmann::json::object());
    k.erase("training");
    const std::string id = k.dump();
    s.configs[id][c.seed] = &c;
    s.names.emplace(id, without_seed(c.name, c.seed));
    s.training.emplace(id, training);
  }
  return s;
}

std::string fmt_value(const nlohmann::json& v) {
  return v.is_string() ? v.get<std::string>() : v.dump();
}

// A training field of a cell key: its value, or the default a key leaves out
// (settings added later join the key only when not at their default).
std::string training_value(const nlohmann::json& training, const std::string& field) {
  if (training.contains(field)) return fmt_value(training[field]);
  for (const auto& s : training_settings())
    if (s.json == field || s.spec.name == field)
      return fmt_value(s.get(TrainOptions{})) + " (default)";
  return "absent";
}

std::string signed_num(double x, int prec) { return fmt::format("{:+.{}f}", x, prec); }

}  // namespace

int ParityReport::verdicts_changed() const {
  int n = 0;
  for (const auto& c : claims) n += c.changed ? 1 : 0;
  return n;
}

const ParityRow* ParityReport::largest() const {
  const ParityRow* best = nullptr;
  for (const auto& r : rows)
    if (r.seed_sd > 0 && (!best || r.ratio > best->ratio)) best = &r;
  return best;
}

ParityReport compare_parity(const RunRecord& a, const std::string& a_dir, const RunRecord& b,
                            const std::string& b_dir) {
  ParityReport out;
  out.a_dir = a_dir;
  out.b_dir = b_dir;
  const Side sa = side_of(a), sb = side_of(b);
  for (const auto& [id, seeds] : sa.configs) {
    if (!sb.configs.count(id)) {
      out.only_a.push_back(sa.names.at(id));
      continue;
    }
    // the training fields that differ
    const nlohmann::json &ta = sa.training.at(id), &tb = sb.training.at(id);
    std::set<std::string> fields;
    for (const auto& [k, v] : ta.items()) fields.insert(k);
    for (const auto& [k, v] : tb.items()) fields.insert(k);
    for (const auto& f : fields) {
      const std::string va = training_value(ta, f), vb = training_value(tb, f);
      if (va != vb) out.training_differs[f] = {{"a", va}, {"b", vb}};
    }
    const auto& other = sb.configs.at(id);
    for (const char* part : {"position", "orientation"}) {
      ParityRow row;
      row.config = sa.names.at(id);
      row.metric = std::string(part) + ".mae";
      std::vector<double> va, vb, d;
      for (const auto& [seed, ca] : seeds) {
        const auto it = other.find(seed);
        if (it == other.end()) continue;
        const MetricValue* ma = ca->metrics->find(part, "mae");
        const MetricValue* mb = it->second->metrics->find(part, "mae");
        if (!ma || !mb) continue;
        if (row.unit.empty()) {
          const auto g = ca->metrics->groups.find(part);
          const std::string u = g != ca->metrics->groups.end() ? g->second.unit : "";
          row.unit = u == "um" ? "µm" : u == "deg" ? "°" : u;
        }
        row.seeds.push_back(seed);
        va.push_back(ma->mean);
        vb.push_back(mb->mean);
        d.push_back(mb->mean - ma->mean);
      }
      if (row.seeds.empty()) continue;
      row.a = Statistic::of(va);
      row.b = Statistic::of(vb);
      row.difference = t_interval(d);
      row.seed_sd = row.a.std;
      row.ratio = row.seed_sd > 0 ? std::abs(row.difference.mean) / row.seed_sd : 0;
      out.rows.push_back(std::move(row));
    }
  }
  for (const auto& [id, seeds] : sb.configs)
    if (!sa.configs.count(id)) out.only_b.push_back(sb.names.at(id));
  if (out.rows.empty())
    throw InputError(fmt::format(
        "'{}' and '{}' have no configuration in common (matched by the cell key without its "
        "training settings): give two runs of one suite",
        a_dir, b_dir));
  std::sort(out.rows.begin(), out.rows.end(), [](const ParityRow& x, const ParityRow& y) {
    return std::tie(x.config, x.metric) < std::tie(y.config, y.metric);
  });
  // each claim in both, recomputed from the cells with this build's statistics
  const Findings fa = compute_findings(a, a_dir), fb = compute_findings(b, b_dir);
  std::map<std::string, const Finding*> in_b;
  for (const auto& f : fb.findings) in_b[f.text] = &f;
  std::set<std::string> seen;
  for (const auto& f : fa.findings) {
    ParityClaim c;
    c.text = f.text;
    c.a = f.verdict;
    c.a_mean = f.difference ? f.difference->mean : 0;
    if (auto it = in_b.find(f.text); it != in_b.end()) {
      c.b = it->second->verdict;
      c.b_mean = it->second->difference ? it->second->difference->mean : 0;
    } else {
      c.b = "not run";
    }
    c.changed = c.a != c.b;
    seen.insert(f.text);
    out.claims.push_back(c);
  }
  for (const auto& f : fb.findings)
    if (!seen.count(f.text))
      out.claims.push_back(
          {f.text, "not run", f.verdict, 0, f.difference ? f.difference->mean : 0, true});
  return out;
}

nlohmann::json ParityReport::to_json() const {
  nlohmann::json rows_j = nlohmann::json::array(), claims_j = nlohmann::json::array();
  for (const auto& r : rows)
    rows_j.push_back({{"config", r.config},
                      {"metric", r.metric},
                      {"unit", r.unit},
                      {"seeds", r.seeds},
                      {"a", {{"mean", r.a.mean}, {"sd", r.a.std}}},
                      {"b", {{"mean", r.b.mean}, {"sd", r.b.std}}},
                      {"difference",
                       {{"mean", r.difference.mean},
                        {"ci95", {r.difference.lo, r.difference.hi}},
                        {"p", r.difference.p}}},
                      {"seed_sd", r.seed_sd},
                      {"ratio", r.ratio}});
  for (const auto& c : claims)
    claims_j.push_back({{"text", c.text},
                        {"a", c.a},
                        {"b", c.b},
                        {"a_mean_difference", c.a_mean},
                        {"b_mean_difference", c.b_mean},
                        {"changed", c.changed}});
  nlohmann::json j{{"schema_version", 1},
                   {"kind", "octbench.parity"},
                   {"a", a_dir},
                   {"b", b_dir},
                   {"training_differs", training_differs},
                   {"rows", rows_j},
                   {"claims", claims_j},
                   {"only_a", only_a},
                   {"only_b", only_b},
                   {"verdicts_changed", verdicts_changed()}};
  if (const ParityRow* l = largest())
    j["largest"] = {{"config", l->config}, {"metric", l->metric}, {"ratio", l->ratio}};
  return j;
}

std::vector<ResultTable> ParityReport::tables() const {
  std::string differs;
  for (const auto& [k, v] : training_differs.items())
    differs += fmt::format("{}{} {} → {}", differs.empty() ? "" : ", ", k,
                           v["a"].get<std::string>(), v["b"].get<std::string>());
  if (differs.empty()) differs = "none (the same training settings)";
  ResultTable t;
  t.title = "Each configuration in A and B (MAE over the seeds both ran)";
  t.header = {"configuration", "metric",           "seeds", "A", "B", "B − A [95 % CI over seeds]",
              "seed sd (A)",   "|B − A| / seed sd"};
  for (const auto& r : rows) {
    const int prec = r.metric == "orientation.mae" ? 3 : 2;
    const auto ms = [&](const Statistic& s) {
      return s.n > 1 ? fmt::format("{:.{}f} ± {:.{}f}", s.mean, prec, s.std, prec)
                     : fmt::format("{:.{}f}", s.mean, prec);
    };
    t.rows.push_back(
        {r.config, fmt::format("{} ({})", r.metric, r.unit), std::to_string(r.seeds.size()),
         ms(r.a), ms(r.b),
         r.seeds.size() > 1
             ? fmt::format("{} [{}, {}]", signed_num(r.difference.mean, prec),
                           signed_num(r.difference.lo, prec), signed_num(r.difference.hi, prec))
             : signed_num(r.difference.mean, prec),
         r.seed_sd > 0 ? fmt::format("{:.{}f}", r.seed_sd, prec) : "one seed",
         r.seed_sd > 0 ? fmt::format("{:.2f}", r.ratio) : "-"});
    t.bold.push_back(std::vector<bool>(t.header.size(), false));
  }
  std::set<std::string> configs;
  for (const auto& r : rows) configs.insert(r.config);
  const ParityRow* l = largest();
  t.notes.push_back(fmt::format(
      "A: {}; B: {}. Training settings that differ: {}. {} configurations compared; {}; "
      "verdicts changed: {} of {}.",
      a_dir, b_dir, differs, configs.size(),
      l ? fmt::format("the largest difference is {:.2f} seed sd ({}, {})", l->ratio, l->config,
                      l->metric)
        : std::string("no seed spread (one seed each)"),
      verdicts_changed(), claims.size()));
  if (!only_a.empty() || !only_b.empty())
    t.notes.push_back(
        fmt::format("in one run only: {} in A, {} in B", only_a.size(), only_b.size()));
  std::vector<ResultTable> out{t};
  if (!claims.empty()) {
    ResultTable c;
    c.title = "Each claim's verdict in A and B";
    c.header = {"claim", "A", "B", "A: mean difference", "B: mean difference", "changed"};
    for (const auto& x : claims) {
      c.rows.push_back({x.text, x.a, x.b, fmt::format("{:.4g}", x.a_mean),
                        fmt::format("{:.4g}", x.b_mean), x.changed ? "yes" : "no"});
      c.bold.push_back({false, false, false, false, false, x.changed});
    }
    out.push_back(c);
  }
  return out;
}

}  // namespace octb
