// The sequential decision over seeds (octbench/sequential.h) measured on
// synthetic per-volume errors: no training, 10,000 claims each.
#include <fmt/format.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <random>

#include "octbench/paired_stats.h"
#include "octbench/sequential.h"

namespace {

// One claim's per-seed paired differences: each seed draws a seed effect for
// each side (sd 5 µm) and 60 test volumes whose errors are |N(0, 30)| µm plus
// that effect; the worse side's errors are `delta` larger. The difference of
// a seed is the mean over its volumes of worse − better, as a finding pairs them.
std::vector<double> claim(std::mt19937_64& rng, double delta, int seeds) {
  std::normal_distribution<double> seed_effect(0, 5), volume(0, 30);
  std::vector<double> d;
  for (int s = 0; s < seeds; ++s) {
    const double ub = seed_effect(rng), uw = seed_effect(rng);
    double sum = 0;
    for (int v = 0; v < 60; ++v)
      sum += (std::abs(volume(rng)) + uw + delta) - (std::abs(volume(rng)) + ub);
    d.push_back(sum / 60);
  }
  return d;
}

}  // namespace

TEST_CASE(
    "the sequential decision over seeds holds its false-verdict rate on 10,000 null claims "
    "and has the power the t-test formula bounds",
    "[findings][sequential]") {
  const octb::SequentialDesign design;  // up to 10 seeds, looks from 3, α 0.05, ρ 3
  double spent = 0;
  for (int k = design.first_look; k <= design.max_seeds; ++k) spent += octb::look_level(k, design);
  CHECK(spent == Approx(design.alpha).epsilon(1e-12));
  std::mt19937_64 rng(36);
  const int claims = 10000;

  SECTION("no difference: reproduced or reversed at most 5 % of the time") {
    int verdicts = 0, looks = 0;
    for (int c = 0; c < claims; ++c) {
      const auto v = octb::sequential_verdict(claim(rng, 0.0, design.max_seeds), design);
      verdicts += v.verdict != "inconclusive";
      looks += v.seeds;
    }
    const double rate = static_cast<double>(verdicts) / claims;
    const double mc = std::sqrt(0.05 * 0.95 / claims);
    WARN(
        fmt::format("null claims: {} of {} given a verdict ({:.2f} %, Monte-Carlo sd {:.2f} %); "
                    "{:.2f} seeds on average",
                    verdicts, claims, 100 * rate, 100 * mc, static_cast<double>(looks) / claims));
    CHECK(rate <= 0.05 + 3 * mc);
  }
  SECTION(
      "a planted difference: the power between the fixed-sample t-test's at the last look's "
      "level and at the whole α, and the verdict's sign right") {
    // the seed-to-seed sd of a difference, measured
    std::vector<double> many;
    for (int c = 0; c < 2000; ++c) many.push_back(claim(rng, 0.0, 1)[0]);
    double m = 0, ss = 0;
    for (double x : many) m += x;
    m /= many.size();
    for (double x : many) ss += (x - m) * (x - m);
    const double sd = std::sqrt(ss / (many.size() - 1));
    const double delta = 0.9 * sd;  // a fixed 10-seed t-test at 5 % has ~ 0.7 power
    int reproduced = 0, reversed = 0, seeds = 0;
    for (int c = 0; c < claims; ++c) {
      const auto v = octb::sequential_verdict(claim(rng, delta, design.max_seeds), design);
      reproduced += v.verdict == "reproduced";
      reversed += v.verdict == "reversed";
      seeds += v.seeds;
    }
    const double power = static_cast<double>(reproduced) / claims;
    const double lo =
        octb::t_test_power(delta, sd, design.max_seeds, octb::look_level(design.max_seeds, design));
    const double hi = octb::t_test_power(delta, sd, design.max_seeds, design.alpha);
    const double mc = std::sqrt(0.25 / claims);
    WARN(
        fmt::format("planted {:.2f} µm (seed sd {:.2f}): reproduced {:.1f} %, reversed {} of "
                    "{}; the fixed 10-seed t-test: {:.1f} % at the last look's level, {:.1f} % at "
                    "α; {:.2f} seeds on average",
                    delta, sd, 100 * power, reversed, claims, 100 * lo, 100 * hi,
                    static_cast<double>(seeds) / claims));
    CHECK(power >= lo - 3 * mc);
    CHECK(power <= hi + 3 * mc);
    CHECK(reversed <= claims / 1000);
  }
  SECTION(
      "a decided claim stays decided as seeds are added, and fewer seeds than the last look "
      "continue") {
    int checked = 0;
    for (int c = 0; c < 500; ++c) {
      const auto d = claim(rng, 8.0, design.max_seeds);
      const auto full = octb::sequential_verdict(d, design);
      if (full.verdict == "inconclusive") continue;
      const std::vector<double> at(d.begin(), d.begin() + full.seeds);
      const auto early = octb::sequential_verdict(at, design);
      CHECK(early.verdict == full.verdict);
      CHECK(early.seeds == full.seeds);
      ++checked;
    }
    CHECK(checked > 100);
    CHECK(octb::sequential_verdict({1.0, -1.0}, design).verdict == "continue");
  }
}
