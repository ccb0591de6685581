// Predictive uncertainty: the measures against closed forms on planted
// Gaussian cases, σ scaling, the deep-ensemble combination, and the cnn
// method's uncertainty heads end to end (docs/metrics.md, "Uncertainty").
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>

#include "octbench/uncertainty.h"
#include "test_util.h"

namespace fs = std::filesystem;
using octb_test::octbench;

namespace {

// N volumes with σ_i uniform in [lo, hi] and K = 6 outputs of error ~ N(0, (scale σ_i)²)
struct Planted {
  Eigen::VectorXd sigma, mse, rmse;
};
Planted planted(int n, double lo, double hi, double scale, uint32_t seed) {
  std::mt19937_64 g(seed);
  std::uniform_real_distribution<double> u(lo, hi);
  std::normal_distribution<double> z(0, 1);
  Planted p{Eigen::VectorXd(n), Eigen::VectorXd(n), Eigen::VectorXd(n)};
  for (int i = 0; i < n; ++i) {
    p.sigma(i) = u(g);
    double s = 0;
    for (int k = 0; k < 6; ++k) {
      const double e = scale * p.sigma(i) * z(g);
      s += e * e;
    }
    p.mse(i) = s / 6;
    p.rmse(i) = std::sqrt(p.mse(i));
  }
  return p;
}

}  // namespace

TEST_CASE("the Gaussian NLL of a planted case matches its closed form", "[uncertainty]") {
  // E[e_i / σ_i² + log σ_i²] = 1 + E[log σ²]; for σ uniform on [a, b]:
  // E[log σ] = (b ln b − a ln a)/(b − a) − 1
  const double a = 0.01, b = 0.05;
  const auto p = planted(200000, a, b, 1.0, 7);
  const double e_log_sigma = (b * std::log(b) - a * std::log(a)) / (b - a) - 1;
  const double want = 1 + 2 * e_log_sigma;
  const double got = octb::gaussian_nll(p.mse, p.sigma.array().square().matrix());
  // within 4 standard errors of the Monte-Carlo mean of the per-volume terms
  const Eigen::ArrayXd terms =
      p.mse.array() / p.sigma.array().square() + p.sigma.array().square().log();
  const double se = std::sqrt((terms - terms.mean()).square().mean() / terms.size());
  CHECK(got == Approx(want).margin(4 * se));
  CHECK(se < 3e-3);
  // a variance too small by 4 (σ halved): e/σ² has mean 4, log σ² is 2 ln 2 lower
  const double small = octb::gaussian_nll(p.mse, (p.sigma / 2).array().square().matrix());
  CHECK(small == Approx(want + 3 - 2 * std::log(2.0)).margin(2e-2));
  // the NLL without ½ and log 2π, as Laves et al.'s nll_criterion_gaussian: one volume by hand
  Eigen::VectorXd e(1), v(1);
  e << 0.04;
  v << 0.01;
  CHECK(octb::gaussian_nll(e, v) == Approx(4 + std::log(0.01)));
}

TEST_CASE("the UCE of a planted Gaussian case matches its closed form", "[uncertainty]") {
  // RMSE over 6 outputs of N(0, σ²) errors has mean c6 σ, c6 = sqrt(2/6) Γ(3.5)/Γ(3):
  // each bin's |mean σ − mean error| is (1 − c6) mean σ, so UCE = (1 − c6) E[σ]
  const double c6 = std::sqrt(2.0 / 6) * std::tgamma(3.5) / std::tgamma(3.0);
  const auto p = planted(200000, 0.01, 0.05, 1.0, 11);
  const auto c = octb::calibration_error(p.rmse, p.sigma);
  CHECK(c.uce == Approx((1 - c6) * 0.03).epsilon(0.03));
  CHECK(c.lower.size() == 15);
  double share = 0;
  for (double s : c.share) share += s;
  CHECK(share == Approx(1.0 - 1.0 / 200000));  // the smallest σ lies in no bin, as theirs
  // errors equal to σ: UCE 0
  CHECK(octb::calibration_error(p.sigma, p.sigma).uce == Approx(0).margin(1e-15));
  // one σ for every volume: one bin of all, not an empty UCE of 0
  Eigen::VectorXd same = Eigen::VectorXd::Constant(4, 0.5), e4(4);
  e4 << 0.1, 0.2, 0.3, 0.4;
  CHECK(octb::calibration_error(e4, same).uce == Approx(0.25));
  // by hand: σ 1, 2, 3, 4, 5 in 2 bins (1, 3] and (3, 5]; the volume of σ 1 is in none;
  // errors 9, 2, 2, 6, 6: bin 1 holds σ 2, 3 (mean 2.5, error 2): 0.4 × 0.5; bin 2 σ 4, 5
  // (mean 4.5, error 6): 0.4 × 1.5
  Eigen::VectorXd s(5), err(5);
  s << 1, 2, 3, 4, 5;
  err << 9, 2, 2, 6, 6;
  const auto h = octb::calibration_error(err, s, 2);
  CHECK(h.uce == Approx(0.4 * 0.5 + 0.4 * 1.5));
  REQUIRE(h.mean_sigma.size() == 2);
  CHECK(h.mean_sigma[1] == Approx(4.5));
  CHECK(h.mean_error[1] == Approx(6));
}

TEST_CASE("σ scaling recovers a planted scale and lowers the NLL and UCE", "[uncertainty]") {
  // errors twice the predicted σ: the fitted S is 2
  const auto p = planted(50000, 0.01, 0.05, 2.0, 3);
  const double s = octb::fit_sigma_scale(p.mse, p.sigma);
  CHECK(s == Approx(2.0).epsilon(0.01));
  // it is the NLL's minimum: a little either side is worse
  auto nll = [&](double k) {
    return octb::gaussian_nll(p.mse, (k * p.sigma).array().square().matrix());
  };
  CHECK(nll(s) < nll(s * 1.01));
  CHECK(nll(s) < nll(s * 0.99));
  CHECK(nll(s) < nll(1.0));
  CHECK(octb::calibration_error(p.rmse, s * p.sigma).uce <
        octb::calibration_error(p.rmse, p.sigma).uce / 5);
}

namespace {
// Volumes whose errors follow σ_true = 0.02 (σ / 0.02)^power, σ log-uniform in [lo, hi]:
// power 1 is calibrated, power 2 is miscalibrated in a way no one factor mends
// (the log σ² of the truth has slope 2 in the predicted log σ²).
struct Skewed {
  Eigen::VectorXd sigma, mse, rmse, sigma_true;
};
Skewed skewed(int n, double lo, double hi, double power, uint32_t seed) {
  std::mt19937_64 g(seed);
  std::uniform_real_distribution<double> u(std::log(lo), std::log(hi));
  std::normal_distribution<double> z(0, 1);
  Skewed p{Eigen::VectorXd(n), Eigen::VectorXd(n), Eigen::VectorXd(n), Eigen::VectorXd(n)};
  for (int i = 0; i < n; ++i) {
    p.sigma(i) = std::exp(u(g));
    p.sigma_true(i) = 0.02 * std::pow(p.sigma(i) / 0.02, power);
    double s = 0;
    for (int k = 0; k < 6; ++k) {
      const double e = p.sigma_true(i) * z(g);
      s += e * e;
    }
    p.mse(i) = s / 6;
    p.rmse(i) = std::sqrt(p.mse(i));
  }
  return p;
}
double nll_of(const Skewed& p, const Eigen::VectorXd& sigma) {
  return octb::gaussian_nll(p.mse, sigma.array().square().matrix());
}
}  // namespace

TEST_CASE("the auxiliary recalibration mends a miscalibration that σ scaling cannot",
          "[uncertainty]") {
  // fitted on one set (the validation split's role), judged on another
  const auto cal = skewed(2000, 0.01, 0.05, 2.0, 11), test = skewed(20000, 0.01, 0.05, 2.0, 12);
  const auto aux = octb::fit_aux_recalibration(cal.mse, cal.sigma);
  REQUIRE(aux.w1.size() == 16);
  CHECK(aux.steps == 3000);
  const double s = octb::fit_sigma_scale(cal.mse, cal.sigma);
  const double oracle = nll_of(test, test.sigma_true), scaled = nll_of(test, s * test.sigma),
               recal = nll_of(test, aux.apply(test.sigma));
  INFO("oracle " << oracle << ", σ-scaled " << scaled << ", aux " << recal);
  // the truth's NLL is the floor; one factor stays far above it, the network comes near
  CHECK(recal < scaled - 0.1);
  CHECK(recal == Approx(oracle).margin(0.03));
  CHECK(octb::calibration_error(test.rmse, aux.apply(test.sigma)).uce <
        octb::calibration_error(test.rmse, s * test.sigma).uce / 2);
  // deterministic: the same inputs give the same weights; another seed, other weights
  const auto again = octb::fit_aux_recalibration(cal.mse, cal.sigma);
  CHECK(again.w1 == aux.w1);
  CHECK(again.b2 == aux.b2);
  octb::AuxOptions seed1;
  seed1.seed = 1;
  CHECK(octb::fit_aux_recalibration(cal.mse, cal.sigma, seed1).w1 != aux.w1);
}

TEST_CASE("the auxiliary recalibration leaves a calibrated σ about as it was", "[uncertainty]") {
  const auto cal = skewed(2000, 0.01, 0.05, 1.0, 21), test = skewed(20000, 0.01, 0.05, 1.0, 22);
  const auto aux = octb::fit_aux_recalibration(cal.mse, cal.sigma);
  const double before = nll_of(test, test.sigma), after = nll_of(test, aux.apply(test.sigma));
  INFO("uncalibrated " << before << ", aux " << after);
  CHECK(after == Approx(before).margin(0.02));
  CHECK_THROWS(octb::fit_aux_recalibration(cal.mse, Eigen::VectorXd::Zero(cal.mse.size())));
}

TEST_CASE("the rejection curve falls when σ ranks the errors", "[uncertainty]") {
  Eigen::VectorXd err(4), s(4);
  err << 1, 2, 3, 10;
  s << 0.1, 0.2, 0.3, 0.4;
  const auto c = octb::rejection_curve(err, s, {0, 0.25, 0.5, 0.75});
  REQUIRE(c.size() == 4);
  CHECK(c[0] == Approx(4.0));
  CHECK(c[1] == Approx(2.0));  // the volume of largest σ rejected
  CHECK(c[2] == Approx(1.5));
  CHECK(c[3] == Approx(1.0));
  // σ that ranks them backwards: rejecting raises the error
  Eigen::VectorXd r = -s;
  CHECK(octb::rejection_curve(err, r, {0.25})[0] == Approx(5.0));  // above c[0]
  CHECK_THROWS(octb::rejection_curve(err, s, {1.0}));
}

TEST_CASE("a deep ensemble: poses averaged, the mixture's variance", "[uncertainty]") {
  octb::Predictions a, b;
  a.poses = Eigen::MatrixXd::Constant(3, 6, 1.0);
  b.poses = Eigen::MatrixXd::Constant(3, 6, 3.0);
  a.variances = Eigen::MatrixXd::Constant(3, 6, 0.5);
  a.uncertainty = "gaussian";
  const auto e = octb::combine_ensemble({a, b});
  CHECK(e.poses(0, 0) == Approx(2.0));
  // mean of the members' variances (0.5 and none: 0) + the spread of the poses (1)
  CHECK(e.variances(2, 5) == Approx(0.25 + 1.0));
  CHECK(e.uncertainty == "ensemble+gaussian");
  b.poses.resize(2, 6);
  CHECK_THROWS(octb::combine_ensemble({a, b}));
}

TEST_CASE("evaluate_uncertainty normalises by label_max and fits S on the calibration set",
          "[uncertainty]") {
  // one volume per set; errors 0.1 mm on t_x only, variance 0.01 mm² everywhere
  Eigen::VectorXd lm(6);
  lm << 2, 1, 1, 1, 1, 1;
  octb::UncertainSet t{Eigen::MatrixXd::Zero(2, 6), Eigen::MatrixXd::Constant(2, 6, 0.01),
                       Eigen::MatrixXd::Zero(2, 6)};
  t.truth(0, 0) = 0.2;
  t.truth(1, 0) = 0.2;
  const auto j = octb::evaluate_uncertainty(t, t, lm, "gaussian");
  // normalised: error 0.1 on t_x (0.2 / 2), variance 0.0025 there, 0.01 elsewhere
  const double mse = 0.01 / 6, var = (0.0025 + 5 * 0.01) / 6;
  CHECK(j["nll"].get<double>() == Approx(mse / var + std::log(var)));
  CHECK(j["per_component"]["nll"][0].get<double>() == Approx(0.01 / 0.0025 + std::log(0.0025)));
  CHECK(j["sigma_scale"].get<double>() == Approx(std::sqrt(mse / var)));
  CHECK(j["nll_scaled"].get<double>() == Approx(1 + std::log(mse)));
  // the auxiliary recalibration, fitted on the same set, and its figures
  CHECK(std::isfinite(j["nll_aux"].get<double>()));
  CHECK(j["uce_aux"].get<double>() >= 0);
  CHECK(j["aux"]["steps"] == 3000);
  CHECK(j["calibration_aux"]["uce"] == j["uce_aux"]);
  CHECK(j["kind"] == "gaussian");
  CHECK(j["rejection"]["fraction"].size() == j["rejection"]["nmse"].size());
}

TEST_CASE("cnn's uncertainty heads train, predict variances and report NLL and UCE",
          "[uncertainty][training]") {
  auto data = octb_test::small_dataset("uncertainty", 60, "40,10,10");
  auto d = octb_test::scratch_dir("uncertainty-heads");
  const std::string net =
      " --representation vol --repr-param size=32 --architecture inception --arch-param "
      "width=0.25 --split 6d --lr 1e-3 --label-max 1,1,0.6,6,6,8";
  for (const char* mode : {"gaussian", "mc_dropout"}) {
    DYNAMIC_SECTION(mode) {
      const fs::path out = d / mode;
      auto r = octbench("--threads 2 train --dataset " + data + net +
                        " --epochs 2 --param uncertainty=" + mode + " --param mc_samples=5 --out " +
                        out.string());
      INFO(r.output);
      REQUIRE(r.rc == 0);
      CHECK_THAT(r.output, Catch::Contains(std::string("uncertainty (") + mode + ")"));
      const auto m = nlohmann::json::parse(octb_test::read_file(out / "metrics.json"));
      const auto& u = m["metrics"]["uncertainty"];
      CHECK(u["kind"] == mode);
      CHECK(std::isfinite(u["nll"].get<double>()));
      CHECK(u["uce"].get<double>() >= 0);
      CHECK(u["sigma_scale"].get<double>() > 0);  // fitted on the 10 validation volumes
      CHECK(u["calibration_volumes"] == 10);
      CHECK(std::isfinite(u["nll_aux"].get<double>()));
      CHECK(u["uce_aux"].get<double>() >= 0);
      CHECK(u["per_component"]["uce"].size() == 6);
      CHECK(m["method"]["params"]["uncertainty"] == mode);
      CHECK(fs::exists(out / "calibration.svg"));
      CHECK(fs::exists(out / "rejection.svg"));
      // predictions.csv carries each component's predicted σ, all positive
      const auto rows = octb_test::csv_rows(octb_test::read_file(out / "predictions.csv"));
      REQUIRE(rows.size() == 10);
      REQUIRE(rows[0].size() == 22);
      for (const auto& row : rows)
        for (int k = 16; k < 22; ++k) CHECK(std::stod(row[k]) > 0);
      // the saved model predicts the same (MC dropout too: its passes are seeded)
      auto e = octbench("evaluate --model " + out.string() + " --dataset " + data + " --out " +
                        (d / (std::string(mode) + ".json")).string());
      INFO(e.output);
      REQUIRE(e.rc == 0);
      const auto ej =
          nlohmann::json::parse(octb_test::read_file(d / (std::string(mode) + ".json")));
      CHECK(ej["metrics"]["nmse"].get<double>() ==
            Approx(m["metrics"]["nmse"].get<double>()).epsilon(1e-6));
      CHECK(ej["metrics"]["uncertainty"]["nll"].get<double>() ==
            Approx(u["nll"].get<double>()).epsilon(1e-6));
    }
  }
  // without uncertainty the configuration is what it was before the parameter existed
  auto r = octbench("--threads 2 train --dataset " + data + net + " --epochs 1 --out " +
                    (d / "plain").string());
  REQUIRE(r.rc == 0);
  const auto m = nlohmann::json::parse(octb_test::read_file(d / "plain" / "metrics.json"));
  CHECK_FALSE(m["method"]["params"].contains("uncertainty"));
  CHECK_FALSE(m["metrics"].contains("uncertainty"));
  // two plain models as an ensemble: the spread across them is its variance
  auto r2 = octbench("--threads 2 train --dataset " + data + net + " --epochs 1 --seed 2 --out " +
                     (d / "plain2").string());
  REQUIRE(r2.rc == 0);
  auto e = octbench("evaluate --model " + (d / "plain").string() + " --model " +
                    (d / "plain2").string() + " --dataset " + data);
  INFO(e.output);
  REQUIRE(e.rc == 0);
  CHECK_THAT(e.output, Catch::Contains("uncertainty (ensemble)"));
}

TEST_CASE("an ensemble cell combines the seeds of its configuration, in one process or with jobs",
          "[uncertainty][suites]") {
  auto d = octb_test::scratch_dir("uncertainty-ensemble-cell");
  // with a claim between the configuration and M1: the ensemble cell is no seed of its side
  std::ofstream(d / "e.toml") << octb_test::tiny_suite_head("ens", "seeds = [1, 2]\n")
                              << "[[cells]]\ndataset = \"b\"\narchitecture = \"inception\"\n"
                                 "architecture_params = { width = 0.25 }\nrepresentation = "
                                 "[\"vol\", \"m1\"]\nsplit = \"6d\"\nensemble = true\n"
                                 "[[claims]]\ntext = \"vol beats m1\"\nbetter = { "
                                 "representation = \"vol\" }\nworse = { representation = "
                                 "\"m1\" }\nmetric = \"position.mae\"\n";
  std::string first;
  for (const char* jobs : {"1", "2"}) {
    DYNAMIC_SECTION("--jobs " << jobs) {
      const fs::path out = d / (std::string("run-j") + jobs);
      auto r = octbench("--threads 2 run " + (d / "e.toml").string() + " --jobs " + jobs +
                        " --no-cache --out " + out.string());
      INFO(r.output);
      REQUIRE(r.rc == 0);
      const auto run = nlohmann::json::parse(octb_test::read_file(out / "run.json"));
      REQUIRE(run["cells"].size() == 6);
      const auto& e = run["cells"][2];
      CHECK(e["name"] == "b-inception-vol-6d-ensemble");
      REQUIRE(e["status"] == "ok");
      CHECK(e["key"]["ensemble"] == nlohmann::json({1, 2}));
      CHECK(e["metrics"]["uncertainty"]["kind"] == "ensemble");
      CHECK(run["groups"].size() == 4);  // an ensemble is a configuration of its own
      // the claim pairs the two seeds, not the ensemble cell
      const auto& finding = run["findings"]["findings"][0];
      CHECK(finding["seeds"].size() == 2);
      for (const auto& sd : finding["seeds"]) CHECK_THAT(sd.dump(), !Catch::Contains("ensemble"));
      // its nMSE is that of the two models' averaged poses: evaluate's ensemble
      auto ev = octbench("evaluate --model " + (out / "cells" / "b-inception-vol-6d-s1").string() +
                         " --model " + (out / "cells" / "b-inception-vol-6d-s2").string() +
                         " --dataset " + run["datasets"]["b"]["path"].get<std::string>() +
                         " --out " + (out / "ev.json").string());
      INFO(ev.output);
      REQUIRE(ev.rc == 0);
      const auto evj = nlohmann::json::parse(octb_test::read_file(out / "ev.json"));
      CHECK(e["metrics"]["nmse"].get<double>() ==
            Approx(evj["metrics"]["nmse"].get<double>()).epsilon(1e-9));
      CHECK(e["metrics"]["uncertainty"]["nll"].get<double>() ==
            Approx(evj["metrics"]["uncertainty"]["nll"].get<double>()).epsilon(1e-9));
      CHECK(fs::exists(out / "cells" / "b-inception-vol-6d-ensemble" / "calibration.svg"));
      CHECK_THAT(octb_test::read_file(out / "table.txt"), Catch::Contains("ensemble of 2"));
      // resumed: kept, not combined again
      auto again = octbench("--threads 2 run " + (d / "e.toml").string() + " --jobs " + jobs +
                            " --no-cache --resume --out " + out.string());
      INFO(again.output);
      REQUIRE(again.rc == 0);
    }
  }
  // one seed cannot be an ensemble: refused at its line
  std::ofstream(d / "bad.toml") << octb_test::tiny_suite_head("bad")
                                << "[[cells]]\ndataset = \"b\"\nensemble = true\n";
  auto bad = octbench("run " + (d / "bad.toml").string() + " --out " + (d / "bad").string());
  CHECK(bad.rc == 2);
  CHECK_THAT(bad.output, Catch::Contains("bad.toml:8:12: 'ensemble = true' needs at least two "
                                         "seeds"));
}
