#include "octbench/run_results.h"

#include <cmath>
#include <filesystem>
#include <map>
#include <sstream>

#include <fmt/format.h>

#include "octbench/atomic_file.h"
#include "octbench/reporter.h"

namespace octb {
namespace {

double t95(int64_t dof) {  // two-sided 95 % Student t quantile
  static const double t[] = {0, 12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
                             2.201, 2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086};
  return dof <= 0 ? 0 : dof <= 20 ? t[dof] : 1.96;
}

nlohmann::json stats(const std::vector<double>& v) {
  const double n = static_cast<double>(v.size());
  double mean = 0;
  for (double x : v) mean += x / n;
  double var = 0;
  for (double x : v) var += (x - mean) * (x - mean);
  const double sd = v.size() > 1 ? std::sqrt(var / (n - 1)) : 0;
  return {{"mean", mean}, {"std", sd}, {"ci95", v.size() > 1 ? t95(static_cast<int64_t>(v.size()) - 1) * sd / std::sqrt(n) : 0.0},
          {"n", v.size()}};
}

}  // namespace

void aggregate_run(nlohmann::json& run) {
  std::map<std::string, nlohmann::json> groups;
  std::vector<std::string> order;
  for (const auto& c : run.at("cells")) {
    const std::string k = c.at("key").dump();
    if (!groups.count(k)) {
      groups[k] = {{"key", c.at("key")}, {"cells", nlohmann::json::array()}, {"failed", 0}};
      order.push_back(k);
    }
    groups[k]["cells"].push_back(c.at("name"));
    if (c.at("status") != "ok") groups[k]["failed"] = groups[k]["failed"].get<int>() + 1;
  }
  nlohmann::json out = nlohmann::json::array();
  for (const auto& k : order) {
    auto g = groups[k];
    for (const char* part : {"position", "orientation"}) {
      for (const char* m : {"mae", "rmae", "acc"}) {
        std::vector<double> v, within;
        for (const auto& c : run.at("cells"))
          if (c.at("key").dump() == k && c.at("status") == "ok") {
            v.push_back(c["metrics"][part][m]["mean"].get<double>());
            within.push_back(c["metrics"][part][m]["std"].get<double>());
          }
        if (v.empty()) continue;
        auto s = stats(v);
        s["sample_std"] = stats(within)["mean"];  // std over test samples, averaged over seeds
        g[part][m] = s;
      }
    }
    std::vector<double> nm;
    for (const auto& c : run.at("cells"))
      if (c.at("key").dump() == k && c.at("status") == "ok") nm.push_back(c["metrics"]["nmse"].get<double>());
    if (!nm.empty()) g["nmse"] = stats(nm);
    out.push_back(g);
  }
  // best per dataset by position MAE
  std::map<std::string, std::pair<double, size_t>> best;
  for (size_t i = 0; i < out.size(); ++i) {
    out[i]["best"] = false;
    if (!out[i].contains("position")) continue;
    const std::string d = out[i]["key"]["dataset"];
    const double m = out[i]["position"]["mae"]["mean"];
    if (!best.count(d) || m < best[d].first) best[d] = {m, i};
  }
  for (const auto& [d, b] : best) out[b.second]["best"] = true;
  run["groups"] = out;
}

ResultTable result_table(const nlohmann::json& run) {
  ResultTable t;
  t.header = {"dataset", "architecture", "representation", "split", "seeds", "pos. MAE (µm)", "pos. rMAE", "pos. aCC",
              "orient. MAE (°)", "orient. rMAE", "orient. aCC"};
  for (const auto& g : run.at("groups")) {
    const auto& k = g.at("key");
    std::vector<std::string> r{k.at("dataset"), k.at("architecture"), k.at("representation"), k.at("split")};
    const int64_t n = g.contains("position") ? g["position"]["mae"]["n"].get<int64_t>() : 0;
    r.push_back(g.at("failed").get<int>() ? fmt::format("{} ({} failed)", n, g.at("failed").get<int>()) : std::to_string(n));
    for (const char* part : {"position", "orientation"}) {
      if (!g.contains(part)) { r.insert(r.end(), {"failed", "", ""}); continue; }
      const auto& p = g[part];
      auto fmt_err = [&](const nlohmann::json& s, const char* f) {
        // one seed: mean ± std over test samples (the paper's form); several: mean ± std across seeds [95 % CI]
        if (s["n"].get<int64_t>() > 1)
          return fmt::format(fmt::runtime(std::string(f) + " ± " + f + " [±" + f + "]"), s["mean"].get<double>(),
                             s["std"].get<double>(), s["ci95"].get<double>());
        return fmt::format(fmt::runtime(std::string(f) + " ± " + f), s["mean"].get<double>(), s["sample_std"].get<double>());
      };
      const bool pos = std::string(part) == "position";
      r.push_back(fmt_err(p["mae"], pos ? "{:.2f}" : "{:.3f}"));
      r.push_back(fmt_err(p["rmae"], "{:.3f}"));
      r.push_back(fmt::format("{:.4f}", p["acc"]["mean"].get<double>()));
    }
    t.rows.push_back(r);
    t.best.push_back(g.at("best").get<bool>());
  }
  return t;
}

nlohmann::json write_run_reports(const std::string& dir, nlohmann::json run) {
  aggregate_run(run);
  const std::filesystem::path d(dir);
  write_text_atomic((d / "run.json").string(), run.dump(2) + "\n");
  for (const auto* e : reporters().entries()) {
    if (e->name == "json") continue;
    std::ostringstream s;
    e->create()->report(run, s);
    write_text_atomic((d / ("table." + e->extension)).string(), s.str());
  }
  return run;
}

}  // namespace octb
