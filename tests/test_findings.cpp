// Paired statistics and the findings of a suite's [[claims]] (docs/findings.md).
#include <fmt/format.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>

#include "octbench/error.h"
#include "octbench/findings.h"
#include "octbench/paired_stats.h"
#include "octbench/run_plan.h"
#include "octbench/suite.h"
#include "test_util.h"

namespace fs = std::filesystem;
using namespace octb;

TEST_CASE("Wilcoxon signed-rank: exact small-sample p-values", "[findings]") {
  std::vector<double> all_positive;
  for (int i = 1; i <= 10; ++i) all_positive.push_back(i);
  auto r = wilcoxon_signed_rank(all_positive);
  CHECK(r.n == 10);
  CHECK(r.w_plus == 55);
  CHECK(r.p == Approx(2.0 / 1024));  // only the all-positive and all-negative sign patterns
  // alternating signs: W+ = 30 of 55; 2·P(W <= 25) = 866 / 1024 by enumeration
  r = wilcoxon_signed_rank({-1, 2, -3, 4, -5, 6, -7, 8, -9, 10});
  CHECK(r.w_plus == 30);
  CHECK(r.p == Approx(0.845703125));
  // zeros are dropped; nothing left means no evidence
  CHECK(wilcoxon_signed_rank({0, 0, 0}).n == 0);
  CHECK(wilcoxon_signed_rank({0, 0, 0}).p == 1);
}

TEST_CASE("Wilcoxon signed-rank: normal approximation with ties", "[findings]") {
  // 40 differences: fifteen +1, fifteen −1, ten +2. Ranks: |1| ties take 15.5,
  // |2| ties 35.5; W+ = 15·15.5 + 10·35.5 = 587.5, mean 410, variance
  // 40·41·81/24 − ((30³−30) + (10³−10))/48 = 5535 − 582.5 = 4952.5 (the ±1 form one tie group of
  // 30).
  std::vector<double> d(15, 1.0);
  d.insert(d.end(), 15, -1.0);
  d.insert(d.end(), 10, 2.0);
  const auto r = wilcoxon_signed_rank(d);
  CHECK(r.w_plus == Approx(587.5));
  CHECK(r.z == Approx((587.5 - 410 - 0.5) / std::sqrt(4952.5)));
  CHECK(r.p == Approx(std::erfc(r.z / std::sqrt(2.0))));
}

TEST_CASE("t-interval and Welch interval", "[findings]") {
  const auto m = t_interval({1, 2, 3, 4, 5});
  CHECK(m.mean == Approx(3));
  // t(4, 0.975) = 2.776445, se = sqrt(2.5 / 5)
  CHECK(m.lo == Approx(3 - 2.776445 * std::sqrt(0.5)).epsilon(1e-6));
  CHECK(m.hi == Approx(3 + 2.776445 * std::sqrt(0.5)).epsilon(1e-6));
  CHECK(t_interval({7}).lo == 7);
  CHECK(t_interval({7}).p == 1);
  // equal sizes and variances: Welch's dof is 2n − 2 = 8, se = sqrt(2.5/5 + 2.5/5) = 1
  const auto w = welch_interval({11, 12, 13, 14, 15}, {1, 2, 3, 4, 5});
  CHECK(w.mean == Approx(10));
  CHECK(w.hi - w.mean == Approx(2.306004).epsilon(1e-6));  // t(8, 0.975)
  CHECK(w.p < 1e-4);
}

namespace {

// A run folder with two cells per seed on the same test volumes: "better" with
// position errors e and "worse" with e + shift (+ noise), as predictions.csv.
// The first `outliers` volumes of "bad" get 1,000 µm more.
nlohmann::json planted_run(const fs::path& dir, double shift, double noise, int seeds,
                           int outliers = 0) {
  nlohmann::json run{{"cells", nlohmann::json::array()}};
  std::mt19937 rng(7);
  std::normal_distribution<double> g(0.0, 1.0);
  for (int s = 1; s <= seeds; ++s) {
    for (const char* arch : {"good", "bad"}) {
      const std::string name = fmt::format("b-{}-s{}", arch, s);
      fs::create_directories(dir / "cells" / name);
      std::ofstream csv(dir / "cells" / name / "predictions.csv");
      csv << "index,t_x_mm,t_y_mm,t_z_mm,theta_x_deg,theta_y_deg,theta_z_deg,pred_t_x_mm,pred_t_y_"
             "mm,pred_t_z_mm,pred_theta_x_deg,pred_theta_y_deg,pred_theta_z_deg,position_error_"
             "um,largest_angle_error_deg,failed\n";
      double sum = 0;
      const int n = 60;
      for (int i = 0; i < n; ++i) {
        // error in µm per component; the same base error per volume on both sides
        double e = 10 + 5 * std::sin(i);
        if (std::string(arch) == "bad") e += shift + noise * g(rng) + (i < outliers ? 1000 : 0);
        e = std::max(e, 0.0);
        sum += e;
        csv << fmt::format("{},0,0,0,0,0,0,{:.6f},{:.6f},{:.6f},0,0,0,0,0,0\n", 100 + i, e / 1000,
                           -e / 1000, e / 1000);
      }
      nlohmann::json m{{"position", {{"mae", {{"mean", sum / n}, {"std", 1.0}}}}},
                       {"orientation", {{"mae", {{"mean", 0.1}, {"std", 0.01}}}}}};
      run["cells"].push_back({{"name", name},
                              {"seed", s},
                              {"status", "ok"},
                              {"key", {{"dataset", "b"}, {"architecture", arch}}},
                              {"metrics", m}});
    }
  }
  run["claims"] = nlohmann::json::array({{{"text", "good beats bad"},
                                          {"better", {{"architecture", "good"}}},
                                          {"worse", {{"architecture", "bad"}}},
                                          {"where", {{"dataset", "b"}}},
                                          {"metric", "position.mae"},
                                          {"paper", {10.0, 15.0}}}});
  return run;
}

}  // namespace

TEST_CASE("findings: a planted difference is reproduced, its opposite reversed", "[findings]") {
  const fs::path base = octb_test::scratch_dir("findings-planted");
  for (int seeds : {1, 3}) {
    const fs::path d = base / fmt::format("run{}", seeds);
    auto f = compute_findings(run_from_json(planted_run(d, 3.0, 1.0, seeds), ""), d.string());
    REQUIRE(f.findings.size() == 1);
    const auto& x = f.findings[0];
    INFO(to_json(x).dump());
    CHECK(x.verdict == "reproduced");
    REQUIRE(x.difference);
    CHECK(x.difference->mean == Approx(3.0).margin(0.5));
    CHECK(x.seeds.size() == static_cast<size_t>(seeds));
    CHECK(x.paired);
    CHECK(f.counts.at("reproduced") == 1);
    CHECK(f.summary_line() == "1 of 1 reproduced, 0 reversed, 0 inconclusive");
    // the JSON mapping: what run.json holds reads back to the same findings
    const auto j = to_json(f);
    CHECK(j["summary"]["claims"] == 1);
    CHECK(j["findings"][0]["seeds"][0].contains("wilcoxon_p"));
    CHECK(to_json(findings_from_json(j, "")) == j);
    const fs::path r = base / fmt::format("rev{}", seeds);
    auto g = compute_findings(run_from_json(planted_run(r, -3.0, 1.0, seeds), ""), r.string());
    CHECK(g.findings[0].verdict == "reversed");
  }
}

TEST_CASE("findings: no difference is inconclusive, missing cells are 'not run'", "[findings]") {
  const fs::path base = octb_test::scratch_dir("findings-null");
  // shift 0 with noise: the interval must span 0 (seed 7's draw: checked stable)
  auto f = compute_findings(run_from_json(planted_run(base / "null", 0.0, 2.0, 1), ""),
                            (base / "null").string());
  CHECK(f.findings[0].verdict == "inconclusive");
  REQUIRE(f.findings[0].difference);
  CHECK(f.findings[0].difference->lo < 0);
  CHECK(f.findings[0].difference->hi > 0);
  auto run = planted_run(base / "gone", 3.0, 1.0, 1);
  run["cells"][1]["status"] = "failed";
  auto g = compute_findings(run_from_json(run, ""), (base / "gone").string());
  CHECK(g.findings[0].verdict == "not run");
  CHECK(g.counts.at("not run") == 1);
  // the findings table every reporter renders
  const auto table = findings_table(f);
  REQUIRE(table.rows.size() == 1);
  CHECK(table.rows[0].back() == "inconclusive");
  CHECK(table.notes.front().rfind("0 of 1 reproduced, 0 reversed, 1 inconclusive", 0) == 0);
}

TEST_CASE("findings: a paired cell's axis not learnt is named, with its aCC", "[findings]") {
  const fs::path d = octb_test::scratch_dir("findings-unlearnt");
  auto j = planted_run(d, 3.0, 1.0, 1);
  // the "bad" cell predicts a constant t_z (aCC 0) and a weak t_y; "good" learnt all three
  for (auto& c : j["cells"])
    c["metrics"]["position"]["acc_per_component"] = c["key"]["architecture"] == "bad"
                                                        ? nlohmann::json{0.99, 0.3, 0.0}
                                                        : nlohmann::json{0.99, 0.98, 0.97};
  auto f = compute_findings(run_from_json(j, ""), d.string());
  REQUIRE(f.findings.size() == 1);
  const auto& x = f.findings[0];
  CHECK(x.verdict == "reproduced");  // the verdict itself is the statistics'
  REQUIRE(x.unlearnt.size() == 2);
  CHECK(x.unlearnt[0].cell == "b-bad-s1");
  CHECK(x.unlearnt[0].axis == "t_y");
  CHECK(x.unlearnt[0].acc == Approx(0.3));
  CHECK(x.unlearnt[1].axis == "t_z");
  CHECK(x.unlearnt[1].seed == 1);
  // round trip through run.json, and the note every reporter prints
  CHECK(to_json(findings_from_json(to_json(f), "")) == to_json(f));
  const auto t = findings_table(f);
  bool noted = false;
  for (const auto& n : t.notes)
    noted |= n.find(
                 "good beats bad: axes not learnt (per-axis aCC below 0.5): b-bad-s1: y 0.30, "
                 "z 0.00.") != std::string::npos;
  CHECK(noted);
  CHECK(f.summary_line() ==
        "1 of 1 reproduced, 0 reversed, 0 inconclusive (1 of them on cells with an axis not "
        "learnt)");
  // an axis name from someone else's run.json is printed as it is
  auto odd = to_json(f);
  odd["findings"][0]["unlearnt"][0]["axis"] = "t";
  const auto t2 = findings_table(findings_from_json(odd, ""));
  CHECK_THAT(t2.notes.back(), Catch::Contains("b-bad-s1: t 0.30, z 0.00."));
  // an aCC just below the line is rounded down, never printed as the line itself
  odd["findings"][0]["unlearnt"][0]["acc"] = 0.4996;
  odd["findings"][0]["unlearnt"][1]["acc"] = 0.29;
  CHECK_THAT(findings_table(findings_from_json(odd, "")).notes.back(),
             Catch::Contains("b-bad-s1: t 0.49, z 0.29."));
  // a cell without per-axis aCC (written before it existed) flags nothing
  auto plain = compute_findings(run_from_json(planted_run(d / "plain", 3.0, 1.0, 1), ""),
                                (d / "plain").string());
  CHECK(plain.findings[0].unlearnt.empty());
}

TEST_CASE("findings: a mean carried by a few volumes is said, with the median and the wins",
          "[findings]") {
  const fs::path d = octb_test::scratch_dir("findings-outliers");
  // "bad" is 2 µm better on 57 of 60 volumes and 1,000 µm worse on 3: mean +48 µm
  auto f = compute_findings(run_from_json(planted_run(d, -2.0, 0.0, 1, 3), ""), d.string());
  REQUIRE(f.findings.at(0).seeds.size() == 1);
  const auto& s = f.findings[0].seeds[0];
  CHECK(s.better_wins == 3);
  CHECK(s.median == Approx(-2.0).margin(0.01));
  CHECK(f.findings[0].difference->mean == Approx(48.1).margin(0.5));
  const auto t = findings_table(f);
  bool noted = false;
  for (const auto& n : t.notes)
    noted |= n.find(
                 "good beats bad: seed 1: the median per-volume difference is -2.00 µm and "
                 "the better side has the lower error on 3 of 60 volumes, against a mean of "
                 "48.") != std::string::npos;
  CHECK(noted);
  // kept in run.json and read back; a planted difference without outliers says nothing
  const auto back = findings_from_json(to_json(f), "");
  CHECK(back.findings[0].seeds[0].better_wins == 3);
  CHECK(to_json(back) == to_json(f));
  const auto plain = compute_findings(run_from_json(planted_run(d / "plain", 3.0, 1.0, 1), ""),
                                      (d / "plain").string());
  CHECK(plain.findings[0].seeds[0].better_wins == 60);
  for (const auto& n : findings_table(plain).notes)
    CHECK_THAT(n, !Catch::Contains("carry the mean"));
  // with several seeds each seed's median is held against that seed's own mean
  const auto three = compute_findings(run_from_json(planted_run(d / "three", -2.0, 0.0, 3, 3), ""),
                                      (d / "three").string());
  int carried = 0;
  for (const auto& n : findings_table(three).notes)
    carried += n.find("carry the mean") != std::string::npos;
  CHECK(carried == 3);
}

TEST_CASE("findings: unequal training budgets are noted, in network-epochs", "[findings]") {
  const fs::path d = octb_test::scratch_dir("findings-budget");
  // "good": 2 networks x 18 epochs per seed; "bad": 6 x 18 (as 3D against 1D)
  auto planted = [](nlohmann::json run, int bad_networks) {
    for (auto& c : run["cells"]) {
      const bool bad = c["key"]["architecture"] == "bad";
      nlohmann::json nets = nlohmann::json::array();
      for (int k = 0; k < (bad ? bad_networks : 2); ++k)
        nets.push_back({{"epochs", 18}, {"seconds", 100.0}});
      c["summary"] = {{"networks", nets}};
    }
    return run;
  };
  auto f = compute_findings(run_from_json(planted(planted_run(d, 3.0, 1.0, 3), 6), ""), d.string());
  REQUIRE(f.findings.at(0).verdict == "reproduced");
  CHECK(f.findings[0].seeds[0].better_epochs == 36);
  CHECK(f.findings[0].seeds[0].worse_epochs == 108);
  CHECK(f.findings[0].seeds[0].worse_seconds == Approx(600));
  const auto notes = findings_table(f).notes;
  CHECK(std::count(notes.begin(), notes.end(),
                   "good beats bad: unequal training: the better configuration trained 36 "
                   "network-epochs per seed, the worse 108, 3.0x as many for the worse; the one "
                   "with less training came out ahead") == 1);
  // kept in run.json and read back
  const auto back = findings_from_json(to_json(f), "");
  CHECK(back.findings[0].seeds[0].worse_epochs == 108);
  CHECK(to_json(back) == to_json(f));
  // reversed, the side with more training wins
  const fs::path r = d / "rev";
  auto g =
      compute_findings(run_from_json(planted(planted_run(r, -3.0, 1.0, 3), 6), ""), r.string());
  REQUIRE(g.findings.at(0).verdict == "reversed");
  bool more = false;
  for (const auto& n : findings_table(g).notes)
    more |= n.find("3.0x as many for the worse; the one with more training came out ahead") !=
            std::string::npos;
  CHECK(more);
  // equal budgets (or within 1.5x), or none known: no note
  const fs::path e = d / "equal";
  auto h = compute_findings(run_from_json(planted(planted_run(e, 3.0, 1.0, 3), 2), ""), e.string());
  for (const auto& n : findings_table(h).notes) CHECK_THAT(n, !Catch::Contains("unequal training"));
  const fs::path u = d / "unknown";
  auto k = compute_findings(run_from_json(planted_run(u, 3.0, 1.0, 3), ""), u.string());
  CHECK(k.findings[0].seeds[0].better_epochs == 0);
  for (const auto& n : findings_table(k).notes) CHECK_THAT(n, !Catch::Contains("unequal training"));
}

TEST_CASE("findings: each side's training precision is kept, and named when not fp32",
          "[findings]") {
  const fs::path d = octb_test::scratch_dir("findings-precision");
  // "bad" trained in `bad_precision` ("": its key leaves precision out, i.e. fp32)
  auto planted = [](nlohmann::json run, const std::string& bad_precision) {
    for (auto& c : run["cells"]) {
      const bool bad = c["key"]["architecture"] == "bad";
      c["key"]["training"] = {{"lr", 1e-3}};
      if (bad && !bad_precision.empty()) c["key"]["training"]["precision"] = bad_precision;
      c["summary"] = {{"networks", {{{"epochs", 18}, {"seconds", 100.0}}}}};
    }
    return run;
  };
  auto f =
      compute_findings(run_from_json(planted(planted_run(d, 3.0, 1.0, 3), "bf16"), ""), d.string());
  REQUIRE(f.findings.at(0).seeds.size() == 3);
  CHECK(f.findings[0].seeds[0].better_precision == "fp32");
  CHECK(f.findings[0].seeds[0].worse_precision == "bf16");
  const auto notes = findings_table(f).notes;
  CHECK(std::count(notes.begin(), notes.end(),
                   "good beats bad: training precision: the better side fp32, the worse bf16 (the "
                   "sides differ in precision as well)") == 1);
  // in run.json, and read back
  const auto j = to_json(f);
  CHECK(j["findings"][0]["seeds"][0]["training"]["worse"]["precision"] == "bf16");
  CHECK(to_json(findings_from_json(j, "")) == j);
  // both fp32 (left out of the keys): kept, and no note
  const fs::path e = d / "fp32";
  auto g =
      compute_findings(run_from_json(planted(planted_run(e, 3.0, 1.0, 3), ""), ""), e.string());
  CHECK(g.findings[0].seeds[0].worse_precision == "fp32");
  for (const auto& n : findings_table(g).notes) CHECK_THAT(n, !Catch::Contains("precision"));
  // no training settings in the keys (a method without training): nothing said
  const fs::path u = d / "none";
  auto k = compute_findings(run_from_json(planted_run(u, 3.0, 1.0, 3), ""), u.string());
  CHECK(k.findings[0].seeds[0].better_precision.empty());
}

TEST_CASE("bootstrap interval of a mean: its p and its interval agree, also on heavy tails",
          "[findings]") {
  // a shift of 3 with noise 5, and 8 volumes of ±5,000 (a method that fails badly on a few)
  std::mt19937 rng(11);
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<double> d;
  for (int i = 0; i < 300; ++i) d.push_back(3 + 5 * g(rng) + (i < 8 ? (i % 2 ? 5000 : -5000) : 0));
  const auto t = t_interval(d);
  const auto w = wilcoxon_signed_rank(d);
  const auto b = bootstrap_mean_interval(d, 1);
  // the old pairing: the t-interval spans 0 while the rank test is certain
  CHECK(t.lo < 0);
  CHECK(w.p < 1e-6);
  // the bootstrap's interval and p are of the same statistic (the mean) and agree
  CHECK(b.mean == Approx(t.mean));
  CHECK((b.lo > 0 || b.hi < 0) == (b.p < 0.05));
  CHECK(b.lo < 0);
  CHECK(b.p > 0.05);
  // same input and seed: the same interval; without the outliers the shift is found
  const auto again = bootstrap_mean_interval(d, 1);
  CHECK(again.lo == b.lo);
  CHECK(again.hi == b.hi);
  CHECK(again.p == b.p);
  std::vector<double> clean(d.begin() + 8, d.end());
  const auto c = bootstrap_mean_interval(clean, 1);
  CHECK(c.lo > 0);
  CHECK(c.p < 0.05);
  CHECK(c.lo == Approx(t_interval(clean).lo).margin(0.2));  // near the t-interval without tails
  // the false-verdict rate under no difference, heavy-tailed (Student t, 3 dof): near 5 %
  std::student_t_distribution<double> heavy(3.0);
  int reject = 0, agree = 0;
  const int reps = 400;
  for (int r = 0; r < reps; ++r) {
    std::vector<double> x;
    for (int i = 0; i < 200; ++i) x.push_back(heavy(rng));
    const auto m = bootstrap_mean_interval(x, static_cast<uint64_t>(r), 0.95, 2000);
    const bool excl = m.lo > 0 || m.hi < 0;
    reject += excl;
    agree += excl == (m.p < 0.05);
  }
  INFO("false verdicts " << reject << " of " << reps);
  CHECK(reject <= 0.05 * reps + 3 * std::sqrt(0.05 * 0.95 * reps));  // 5 % + 3 MC sd
  CHECK(agree >= reps - 4);  // the interval and p disagree only at the rounding edge
  // n < 2
  CHECK(bootstrap_mean_interval({2.5}, 1).p == 1);
  CHECK(bootstrap_mean_interval({}, 1).n == 0);
}

TEST_CASE("findings: a method without randomness pairs with every seed of the other side",
          "[findings]") {
  const fs::path d = octb_test::scratch_dir("findings-unseeded");
  // three seeds of "good"; "bad" stands for zhang_woern: one cell, no training in its key
  auto run = planted_run(d, 3.0, 1.0, 3);
  nlohmann::json cells = nlohmann::json::array();
  for (auto& c : run["cells"]) {
    if (c["key"]["architecture"] == "good") c["key"]["training"] = {{"epochs", 18}};
    if (c["key"]["architecture"] == "bad" && c["seed"] != 1) continue;
    cells.push_back(c);
  }
  run["cells"] = cells;
  auto f = compute_findings(run_from_json(run, ""), d.string());
  const auto& x = f.findings.at(0);
  INFO(to_json(x).dump());
  REQUIRE(x.seeds.size() == 3);  // it paired only seed 1 before
  for (const auto& s : x.seeds) CHECK(s.worse_cell == "b-bad-s1");
  CHECK(x.verdict == "reproduced");
  CHECK_THAT(x.test, Catch::Contains("t over 3 seeds' mean differences; the worse side has no "
                                     "randomness: its one cell is paired with every seed"));
  // two seeded sides still pair seed by seed only
  auto both = planted_run(d / "both", 3.0, 1.0, 3);
  for (auto& c : both["cells"]) c["key"]["training"] = {{"epochs", 18}};
  both["cells"].erase(both["cells"].begin() + 5);  // seed 3's "bad"
  auto g = compute_findings(run_from_json(both, ""), (d / "both").string());
  CHECK(g.findings.at(0).seeds.size() == 2);
}

TEST_CASE("findings: one seed's verdict takes its interval and p from one procedure",
          "[findings]") {
  const fs::path d = octb_test::scratch_dir("findings-one-procedure");
  // "bad" 2 µm better on 57 of 60 volumes, 1,000 µm worse on 3: the rank test is sure of the
  // opposite of the mean; the verdict's p is the bootstrap's, which agrees with its interval
  auto f = compute_findings(run_from_json(planted_run(d, -2.0, 0.0, 1, 3), ""), d.string());
  const auto& x = f.findings.at(0);
  REQUIRE(x.difference);
  CHECK(x.difference->mean == Approx(48.1).margin(0.5));
  CHECK((x.difference->lo > 0 || x.difference->hi < 0) == (x.difference->p < 0.05));
  CHECK(x.verdict == "inconclusive");
  CHECK(x.seeds.at(0).p < 0.01);  // the seed's own signed-rank p, kept in run.json
  CHECK_THAT(x.test, Catch::Contains("bootstrap percentile interval and p"));
}

TEST_CASE("findings: a verdict resting on cells still learning is marked", "[findings]") {
  const fs::path d = octb_test::scratch_dir("findings-still-learning");
  auto run = planted_run(d, 3.0, 1.0, 1);
  // "good": 3d split, 20 epochs, best epoch 8, its position curve flat after it (noise only);
  // "bad": best epoch 20 of 20 (the last 10 %) and its loss falling to the end
  auto write = [&](const std::string& cell, bool falling) {
    std::ofstream f(d / "cells" / cell / "curves.csv");
    f << "network,epoch,train_loss,val_loss,lr,seconds,rss_mib\n";
    for (int k = 0; k < 2; ++k)
      for (int e = 1; e <= 20; ++e) {
        const double v = falling ? 0.1 / e : 0.02 + 0.001 * ((e * 7) % 5);  // 1/e, or noise
        f << k << "," << e << ",0.1," << v << ",1e-4,1.0,100\n";
      }
  };
  write("b-good-s1", false);
  write("b-bad-s1", true);
  for (auto& c : run["cells"]) {
    const bool bad = c["key"]["architecture"] == "bad";
    c["summary"] = {{"networks",
                     {{{"outputs", {0, 1, 2}}, {"epochs", 20}, {"best_epoch", bad ? 20 : 8}},
                      {{"outputs", {3, 4, 5}}, {"epochs", 20}, {"best_epoch", 20}}}}};
  }
  auto f = compute_findings(run_from_json(run, ""), d.string());
  const auto& x = f.findings.at(0);
  INFO(to_json(x).dump());
  // only the position network of the position claim, only the cell still learning
  REQUIRE(x.still_learning.size() == 1);
  const auto& l = x.still_learning[0];
  CHECK(l.cell == "b-bad-s1");
  CHECK(l.network == "position");
  CHECK(l.best_epoch == 20);
  CHECK(l.epochs == 20);
  CHECK(l.window == 4);  // 20 % of 20 epochs
  CHECK(l.t < -2);
  CHECK(l.decline == Approx(0.1 / 17 - 0.1 / 20).epsilon(0.2));
  bool noted = false;
  for (const auto& n : findings_table(f).notes)
    noted |= n.rfind(
                 "good beats bad: rests on cells still learning: b-bad-s1 position (best "
                 "epoch 20 of 20, validation loss still falling (",
                 0) == 0;
  CHECK(noted);
  // in run.json and back
  const auto back = findings_from_json(to_json(f), "");
  REQUIRE(back.findings[0].still_learning.size() == 1);
  CHECK(to_json(back) == to_json(f));
  // a falling loss alone marks a cell whose best epoch is early; a flat one does not
  run["cells"][1]["summary"]["networks"][0]["best_epoch"] = 10;
  auto g = compute_findings(run_from_json(run, ""), d.string());
  REQUIRE(g.findings[0].still_learning.size() == 1);
  CHECK(g.findings[0].still_learning[0].cell == "b-bad-s1");
  write("b-bad-s1", false);
  auto h = compute_findings(run_from_json(run, ""), d.string());
  CHECK(h.findings[0].still_learning.empty());
  for (const auto& n : findings_table(h).notes) CHECK_THAT(n, !Catch::Contains("still learning"));
}

TEST_CASE("power: the seeds a t-test across seeds needs, against published values", "[findings]") {
  // the one-sample two-sided t-test at alpha 0.05 and 80 % power (Cohen 1988; G*Power):
  // effect sizes 1.0, 0.8 and 0.5 need 10, 15 and 34 samples
  CHECK(samples_for_power(1.0, 1.0) == 10);
  CHECK(samples_for_power(0.8, 1.0) == 15);
  CHECK(samples_for_power(0.5, 1.0) == 34);
  CHECK(samples_for_power(5.0, 10.0) == 34);  // only the ratio counts
  CHECK(t_test_power(1.0, 1.0, 10) == Approx(0.803).margin(0.002));
  CHECK(t_test_power(1.0, 1.0, 9) < 0.8);
  CHECK(samples_for_power(0.01, 1.0) == 0);  // more than 1,000: no effect at this scale
  CHECK(samples_for_power(0.0, 1.0) == 0);
  CHECK(samples_for_power(2.0, 0.0) == 2);  // no spread at all
}

TEST_CASE("findings: every finding over several seeds states its power and its cost",
          "[findings]") {
  const fs::path d = octb_test::scratch_dir("findings-power");
  auto with_seconds = [](nlohmann::json run) {
    for (auto& c : run["cells"])
      c["summary"] = {{"networks", {{{"epochs", 18}, {"seconds", 1800.0}}}}};
    return run;
  };
  auto f =
      compute_findings(run_from_json(with_seconds(planted_run(d, 3.0, 1.0, 3)), ""), d.string());
  const auto& x = f.findings.at(0);
  INFO(to_json(x).dump());
  REQUIRE(x.power);
  std::vector<double> means;
  for (const auto& s : x.seeds) means.push_back(s.difference);
  const auto spread = t_interval(means);
  CHECK(x.power->effect == Approx(std::abs(spread.mean)));
  CHECK(x.power->seeds == samples_for_power(x.power->effect, x.power->sd));
  CHECK(x.power->seeds >= 2);
  // the paper's 10 / 15: a third of the worse error, applied to ours
  CHECK(x.power->effect_paper == Approx((15.0 - 10.0) / 15.0 * (*x.ours)[1]));
  CHECK(x.power->seeds_paper == samples_for_power(x.power->effect_paper, x.power->sd));
  // the cost: the seeds still to run, at 1 h per side per seed
  CHECK(x.power->cpu_hours == Approx(std::max<int64_t>(0, x.power->seeds - 3) * 1.0));
  const auto t = findings_table(f);
  REQUIRE(t.header.size() == 8);
  CHECK(t.header[6] == "seeds for 80 % power (paper's size)");
  CHECK(t.rows[0][6].find(std::to_string(x.power->seeds) + " (") == 0);
  CHECK(t.rows[0].back() == "reproduced");
  // in run.json and back
  CHECK(to_json(findings_from_json(to_json(f), "")) == to_json(f));
  // no difference, 3 seeds: inconclusive with what deciding it would take
  const fs::path n = d / "null";
  auto g =
      compute_findings(run_from_json(with_seconds(planted_run(n, 0.0, 2.0, 3)), ""), n.string());
  const auto& y = g.findings.at(0);
  REQUIRE(y.power);
  CHECK(y.verdict == "inconclusive");
  bool noted = false;
  for (const auto& note : findings_table(g).notes)
    noted |= note.find(y.power->seeds == 0 ? "good beats bad: no effect at this scale: "
                                           : " seeds for 80 % power at ") != std::string::npos;
  CHECK(noted);
  // one seed: no spread to reckon with
  const fs::path o = d / "one";
  auto h = compute_findings(run_from_json(planted_run(o, 3.0, 1.0, 1), ""), o.string());
  CHECK_FALSE(h.findings[0].power);
  CHECK(findings_table(h).rows[0][6] == "one seed: no spread");
}

TEST_CASE("octbench findings gathers several runs' findings into one table", "[findings][cli]") {
  const fs::path out = octb_test::scratch_dir("findings-gather");
  // a run folder as `octbench run` leaves it: cells with predictions.csv, run.json, plan.json
  auto write = [&](const std::string& suite, double shift, int seeds, size_t planned,
                   bool failed_cell = false) {
    auto run = planted_run(out / suite, shift, 1.0, seeds);
    run["suite"] = "paper-" + suite;
    RunPlan plan;
    plan.suite = run["suite"];
    for (const auto& c : run["cells"]) plan.cells.push_back(c["name"]);
    if (failed_cell)
      run["cells"].push_back({{"name", "b-odd-s1"},
                              {"seed", 1},
                              {"status", "failed"},
                              {"key", {{"dataset", "b"}, {"architecture", "odd"}}}});
    while (plan.cells.size() < planned) plan.cells.push_back(fmt::format("later-{}", planned));
    std::ofstream(out / suite / "run.json") << run.dump();
    write_run_plan((out / suite).string(), plan);
  };
  write("markers", 3.0, 3, 6, /*failed_cell=*/true);
  write("links", -3.0, 1, 3);                           // one cell still to run
  fs::create_directories(out / "occlusion" / "cells");  // started, nothing finished
  const std::string dirs = (out / "markers").string() + " " + (out / "links").string() + " " +
                           (out / "occlusion").string();
  auto r = octb_test::octbench("findings " + dirs + " --reporter markdown");
  INFO(r.output);
  REQUIRE(r.rc == 0);
  CHECK_THAT(r.output, Catch::Contains("| suite | finding | metric |"));
  // ours: the per-seed mean errors read again from predictions.csv, not from run.json
  CHECK_THAT(r.output,
             Catch::Contains("| paper-links | good beats bad | position.mae | 10.00 / 15.00 |"));
  CHECK_THAT(r.output, Catch::Contains("| reproduced |"));
  CHECK_THAT(r.output, Catch::Contains("| reversed |"));
  CHECK_THAT(r.output, Catch::Contains("1 of 2 reproduced, 1 reversed, 0 inconclusive; not "
                                       "finished: paper-links (2 of 3 cells), " +
                                       (out / "occlusion").string() + " (no run.json)"));
  CHECK_THAT(r.output, Catch::Contains("paper-markers: 1 cell not ok, so not in its findings: "
                                       "b-odd-s1"));
  // every reporter renders it; JSON as tables
  auto j = octb_test::octbench("findings " + dirs + " --reporter json");
  REQUIRE(j.rc == 0);
  const auto doc = nlohmann::json::parse(j.output);
  CHECK(doc["kind"] == "octbench.tables");
  CHECK(doc["schema_version"] == 1);
  REQUIRE(doc["tables"].size() == 1);
  CHECK(doc["tables"][0]["rows"].size() == 2);
  CHECK(doc["tables"][0]["header"][0] == "suite");
  auto csv = octb_test::octbench("findings " + dirs + " --reporter csv");
  CHECK(csv.rc == 0);
  CHECK_THAT(csv.output, Catch::StartsWith("suite,finding,metric,"));
  CHECK(octb_test::octbench("findings " + dirs + " --reporter console").rc == 0);
  auto tex = octb_test::octbench("findings " + dirs + " --reporter latex");
  CHECK(tex.rc == 0);
  // the summary line and the notes as comments after the tabular
  CHECK_THAT(tex.output, Catch::Contains("\\end{tabular}\n% 1 of 2 reproduced"));
  CHECK_THAT(tex.output, Catch::Contains("\n% paper-markers: 1 cell not ok"));
  // it reads only
  CHECK_FALSE(fs::exists(out / "occlusion" / "run.json"));
  CHECK_FALSE(fs::exists(out / "links" / "table.md"));
  // octbench report on a run still going says so
  auto rep = octb_test::octbench("report " + (out / "links").string());
  CHECK(rep.rc == 0);
  CHECK_THAT(rep.output, Catch::Contains("not finished: 2 of 3 cells"));
  // and so does its report.html, naming the cells to come
  const auto page = octb_test::read_file(out / "links" / "report.html");
  CHECK_THAT(page, Catch::Contains("<b>Not finished: 2 of 3 cells.</b>"));
  CHECK_THAT(page, Catch::Contains("still to come: later-3."));
  CHECK_THAT(octb_test::octbench("report " + (out / "markers").string()).output,
             !Catch::Contains("not finished"));
  CHECK_THAT(octb_test::read_file(out / "markers" / "report.html"),
             !Catch::Contains("Not finished"));
  // a folder that is not there is an error that names it, exit 2
  auto bad = octb_test::octbench("findings " + (out / "nowhere").string());
  CHECK(bad.rc == 2);
  CHECK_THAT(bad.output, Catch::Contains("nowhere': no such run folder"));
  // scripts/paper-findings.sh: the suite folders of OUT, then the suites not started
  const std::string script = std::string(OCTB_TEST_SOURCE_DIR) + "/scripts/paper-findings.sh";
  auto g = octb_test::run("OCTBENCH=" + std::string(OCTB_BINARY) + " bash " + script + " " +
                          out.string() + " markdown");
  INFO(g.output);
  REQUIRE(g.rc == 0);
  CHECK_THAT(g.output, Catch::Contains("1 of 2 reproduced, 1 reversed"));
  // every suite of suites/paper/ without a folder in OUT, in the order of their file names
  CHECK_THAT(g.output, Catch::Contains("suites not started: architectures baseline label_split "
                                       "representations\n"));
  // the training left of the suites not finished (these planted plans name no suite file)
  CHECK_THAT(g.output, Catch::Contains("\nlinks: training left: not estimated (plan.json names "
                                       "no suite file)"));
  CHECK_THAT(g.output, !Catch::Contains("\nocclusion: training left"));  // no plan.json
  CHECK(octb_test::run("bash " + script + " " + (out / "nowhere").string()).rc == 2);
}

TEST_CASE("[[claims]] are validated with file, line and column", "[findings]") {
  const fs::path d = octb_test::scratch_dir("findings-suite");
  const fs::path f = d / "c.toml";
  std::ofstream(f) << "name = \"c\"\n"
                      "[datasets.b]\n"
                      "simulate = { marker = \"B\", count = 6, split = [4, 1, 1], size = 8 }\n"
                      "[[cells]]\n"
                      "dataset = \"b\"\n"
                      "architecture = \"inception\"\n"
                      "representation = [\"vol\", \"md\"]\n"
                      "[[claims]]\n"
                      "text = \"vol beats md\"\n"
                      "better = { representaton = \"vol\" }\n"
                      "worse = { representation = \"md\" }\n"
                      "metric = \"position.rmse\"\n"
                      "paper = [1.0]\n";
  try {
    octb::load_suite(f.string(), "paper");
    FAIL("the suite was accepted");
  } catch (const octb::InputError& e) {
    const std::string m = e.what();
    CHECK_THAT(m, Catch::Contains(f.string() + ":10:28: unknown key 'representaton' in 'better'"));
    CHECK_THAT(m, Catch::Contains(":12:10: unknown metric 'position.rmse'"));
    CHECK_THAT(m, Catch::Contains(":13:9: 'paper' must be the two published numbers"));
  }
  // the paper suites' claims all parse, 29 of them
  size_t n = 0;
  for (const auto& e : fs::directory_iterator(fs::path(OCTB_TEST_SOURCE_DIR) / "suites" / "paper"))
    n += octb::load_suite(e.path().string(), "smoke").claims.size();
  CHECK(n == 29);
}

TEST_CASE("scripts/keep-run.sh stages a run's finished cells, with or without their models",
          "[findings][scripts]") {
  // a repository of its own: the script stages into that repository's index
  const fs::path repo = octb_test::scratch_dir("keep-run");
  fs::create_directories(repo / "scripts");
  fs::copy_file(std::string(OCTB_TEST_SOURCE_DIR) + "/scripts/keep-run.sh",
                repo / "scripts" / "keep-run.sh");
  const fs::path run = repo / "results" / "r";
  auto write = [](const fs::path& f, const std::string& text) {
    fs::create_directories(f.parent_path());
    std::ofstream(f) << text;
  };
  write(run / "run.json", "{}");
  write(run / "cells" / "done" / "metrics.json", "{\n  \"status\": \"ok\"\n}\n");
  write(run / "cells" / "done" / "predictions.csv", "volume\n");
  write(run / "cells" / "done" / "model" / "network-0.pt", "weights");
  write(run / "cells" / "done" / "checkpoint-3.pt", "state");
  write(run / "cells" / "running" / "task.json", "{}");
  const std::string git = "git -C " + repo.string();
  REQUIRE(octb_test::run(git + " init -q").rc == 0);
  auto staged = [&] { return octb_test::run(git + " diff --cached --name-only").output; };
  auto r = octb_test::run("bash " + (repo / "scripts" / "keep-run.sh").string() + " " +
                          run.string() + " --no-models");
  INFO(r.output);
  REQUIRE(r.rc == 0);
  CHECK_THAT(r.output, Catch::Contains("1 finished cells (1 not finished), 3 files"));
  std::string s = staged();
  CHECK_THAT(s, Catch::Contains("results/r/cells/done/predictions.csv") &&
                    Catch::Contains("results/r/run.json") && !Catch::Contains("model/") &&
                    !Catch::Contains("checkpoint") && !Catch::Contains("running"));
  r = octb_test::run("bash " + (repo / "scripts" / "keep-run.sh").string() + " " + run.string());
  REQUIRE(r.rc == 0);
  CHECK_THAT(staged(), Catch::Contains("results/r/cells/done/model/network-0.pt"));
  r = octb_test::run("bash " + (repo / "scripts" / "keep-run.sh").string() + " " + run.string() +
                     " --models");
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("unknown option '--models'"));
}
