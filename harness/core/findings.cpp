#include "octbench/findings.h"

#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "octbench/paired_stats.h"

namespace fs = std::filesystem;

namespace octb {
namespace {

bool matches(const nlohmann::json& key, const nlohmann::json& want) {
  for (const auto& [k, v] : want.items())
    if (key_value(key, k) != v.get<std::string>()) return false;
  return true;
}

// Per-volume errors of one cell: index -> error (µm for position, degrees for orientation).
std::map<int64_t, double> per_volume(const fs::path& csv, const std::string& part) {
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

fs::path cell_dir(const nlohmann::json& cell, const std::string& run_dir) {
  const std::string base = cell.value("run_dir", run_dir);
  return fs::path(base) / "cells" / cell.at("name").get<std::string>();
}

}  // namespace

nlohmann::json compute_findings(const nlohmann::json& run, const std::string& run_dir) {
  nlohmann::json out = nlohmann::json::array();
  std::map<std::string, int> count{
      {"reproduced", 0}, {"reversed", 0}, {"inconclusive", 0}, {"not run", 0}};
  // held here: the cell pointers below point into it
  const nlohmann::json cells = run.value("cells", nlohmann::json::array());
  const nlohmann::json claims = run.value("claims", nlohmann::json::array());
  for (const auto& claim : claims) {
    nlohmann::json f{{"text", claim.at("text")}, {"metric", claim.value("metric", "position.mae")}};
    if (claim.contains("paper")) f["paper"] = claim["paper"];
    if (claim.contains("source")) f["source"] = claim["source"];
    const std::string metric = f["metric"];
    const std::string part = metric.substr(0, metric.find('.'));
    nlohmann::json better = claim.value("where", nlohmann::json::object()), worse = better;
    for (const auto& [k, v] : claim.at("better").items()) better[k] = v;
    for (const auto& [k, v] : claim.at("worse").items()) worse[k] = v;
    // seed -> cells on each side
    std::map<int64_t, std::vector<const nlohmann::json*>> b, w;
    for (const auto& c : cells) {
      if (c.value("status", "") != "ok" || !c.contains("key")) continue;
      const int64_t seed = c.value("seed", int64_t{0});
      if (matches(c["key"], better)) b[seed].push_back(&c);
      if (matches(c["key"], worse)) w[seed].push_back(&c);
    }
    std::vector<double> seed_means, ours_b, ours_w;
    MeanInterval last;  // the one seed's interval
    // Paired on the same test volumes when both sides name the same dataset.
    const bool paired =
        !claim.at("better").contains("dataset") && !claim.at("worse").contains("dataset");
    f["paired"] = paired;
    nlohmann::json seeds = nlohmann::json::array();
    std::string why;
    for (const auto& [seed, bc] : b) {
      if (!w.count(seed)) continue;
      const auto& wc = w.at(seed);
      if (bc.size() != 1 || wc.size() != 1) {
        why = fmt::format("seed {}: {} cells match 'better' and {} match 'worse' (narrow 'where')",
                          seed, bc.size(), wc.size());
        continue;
      }
      try {
        const auto eb = per_volume(cell_dir(*bc[0], run_dir) / "predictions.csv", part);
        const auto ew = per_volume(cell_dir(*wc[0], run_dir) / "predictions.csv", part);
        std::vector<double> d;
        MeanInterval ti;
        WilcoxonResult wr;
        if (paired) {
          for (const auto& [idx, e] : eb)
            if (auto it = ew.find(idx); it != ew.end()) d.push_back(it->second - e);
          if (d.empty()) {
            why = fmt::format("seed {}: the two cells share no test volume", seed);
            continue;
          }
          ti = t_interval(d);
          wr = wilcoxon_signed_rank(d);
        } else {  // different datasets: independent samples of test volumes
          std::vector<double> xb, xw;
          for (const auto& [idx, e] : eb) xb.push_back(e);
          for (const auto& [idx, e] : ew) xw.push_back(e);
          ti = welch_interval(xw, xb);
          wr.p = ti.p;
        }
        seed_means.push_back(ti.mean);
        last = ti;
        if (paired) last.p = wr.p;  // one seed: the signed-rank p-value
        ours_b.push_back(bc[0]->at("metrics").at(part).at("mae").at("mean").get<double>());
        ours_w.push_back(wc[0]->at("metrics").at(part).at("mae").at("mean").get<double>());
        seeds.push_back({{"seed", seed},
                         {"volumes", paired ? d.size() : eb.size() + ew.size()},
                         {"difference", ti.mean},
                         {"ci95", {ti.lo, ti.hi}},
                         {paired ? "wilcoxon_p" : "welch_p", wr.p},
                         {"better_cell", bc[0]->at("name")},
                         {"worse_cell", wc[0]->at("name")}});
      } catch (const std::exception& e) {
        why = e.what();
      }
    }
    f["seeds"] = seeds;
    if (seeds.empty()) {
      f["verdict"] = "not run";
      f["why"] = why.empty() ? "no seed has a finished cell on both sides" : why;
    } else {
      MeanInterval m;
      if (seeds.size() == 1) {
        m = last;
        f["test"] = paired
                        ? "paired over test volumes: t-interval, Wilcoxon signed-rank p (one seed)"
                        : "unpaired over test volumes: Welch t (one seed; different datasets)";
      } else {
        m = t_interval(seed_means);
        f["test"] = fmt::format("t over {} seeds' mean differences", seeds.size());
      }
      auto mean = [](const std::vector<double>& v) {
        double s = 0;
        for (double x : v) s += x;
        return s / static_cast<double>(v.size());
      };
      f["ours"] = {mean(ours_b), mean(ours_w)};
      f["difference"] = {{"mean", m.mean}, {"ci95", {m.lo, m.hi}}, {"p", m.p}};
      f["verdict"] = m.lo > 0 ? "reproduced" : m.hi < 0 ? "reversed" : "inconclusive";
    }
    ++count[f["verdict"].get<std::string>()];
    out.push_back(f);
  }
  nlohmann::json summary{{"claims", out.size()}};
  for (const auto& [k, n] : count) summary[k] = n;
  return {{"findings", out}, {"summary", summary}};
}

std::string findings_summary_line(const nlohmann::json& s) {
  std::string line =
      fmt::format("{} of {} reproduced, {} reversed, {} inconclusive", s.value("reproduced", 0),
                  s.value("claims", 0), s.value("reversed", 0), s.value("inconclusive", 0));
  if (s.value("not run", 0) > 0) line += fmt::format(", {} not run", s.value("not run", 0));
  return line;
}

ResultTable findings_table(const nlohmann::json& fj) {
  ResultTable t;
  t.title = "Findings: the paper's claims checked on this run";
  t.header = {"finding",
              "metric",
              "paper (better / worse)",
              "ours (better / worse)",
              "difference [95 % CI]",
              "p",
              "verdict"};
  for (const auto& f : fj.value("findings", nlohmann::json::array())) {
    const bool pos = f.value("metric", "") == "position.mae";
    const char* unit = pos ? "µm" : "°";
    auto num = [&](double v) { return fmt::format(pos ? "{:.2f}" : "{:.3f}", v); };
    std::vector<std::string> r{f.value("text", ""), f.value("metric", "")};
    r.push_back(f.contains("paper") ? num(f["paper"][0]) + " / " + num(f["paper"][1]) : "");
    if (f.contains("difference")) {
      r.push_back(num(f["ours"][0]) + " / " + num(f["ours"][1]));
      const auto& d = f["difference"];
      r.push_back(fmt::format("{} {} [{}, {}]", num(d["mean"]), unit, num(d["ci95"][0]),
                              num(d["ci95"][1])));
      r.push_back(fmt::format("{:.2g}", d["p"].get<double>()));
    } else {
      r.insert(r.end(), {"", "", ""});
    }
    r.push_back(f.value("verdict", ""));
    t.rows.push_back(r);
    t.bold.push_back(std::vector<bool>(r.size(), false));
    if (f.contains("why"))
      t.notes.push_back(f.value("text", "") + ": not run: " + f.value("why", ""));
  }
  t.notes.insert(t.notes.begin(),
                 findings_summary_line(fj.value("summary", nlohmann::json::object())) +
                     ". Difference: error of the worse minus the better configuration on the "
                     "same test volumes (positive: the claim holds).");
  return t;
}

}  // namespace octb
