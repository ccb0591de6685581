// The sequential decision over seeds (octbench/sequential.h) measured on
// synthetic per-volume errors: no training, 10,000 claims each.
#include <fmt/format.h>

#include <boost/math/distributions/students_t.hpp>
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

  SECTION(
      "no difference: reproduced or reversed at most 5 % of the time, with and without "
      "the futility stop, which saves seeds") {
    octb::SequentialDesign never = design;
    never.futility = 0;
    int verdicts = 0, verdicts_never = 0, looks = 0, looks_never = 0, futile = 0;
    for (int c = 0; c < claims; ++c) {
      const auto d = claim(rng, 0.0, design.max_seeds);
      const auto v = octb::sequential_verdict(d, design), w = octb::sequential_verdict(d, never);
      verdicts += v.verdict != "inconclusive";
      verdicts_never += w.verdict != "inconclusive";
      looks += v.seeds;
      looks_never += w.seeds;
      futile += v.futile;
      CHECK_FALSE(w.futile);
      if (v.futile) CHECK(v.conditional_power < design.futility);
    }
    const double rate = static_cast<double>(verdicts) / claims;
    const double rate_never = static_cast<double>(verdicts_never) / claims;
    const double mc = std::sqrt(0.05 * 0.95 / claims);
    WARN(fmt::format(
        "null claims: {} of {} given a verdict ({:.2f} %, Monte-Carlo sd {:.2f} %), {} stopped "
        "for futility, {:.2f} seeds on average; without the futility stop {:.2f} % after {:.2f} "
        "seeds",
        verdicts, claims, 100 * rate, 100 * mc, futile, static_cast<double>(looks) / claims,
        100 * rate_never, static_cast<double>(looks_never) / claims));
    CHECK(rate <= 0.05 + 3 * mc);
    CHECK(rate_never <= 0.05 + 3 * mc);
    CHECK(rate <= rate_never);  // non-binding: futility only takes verdicts away
    CHECK(futile > claims / 2);
    CHECK(static_cast<double>(looks) / claims < static_cast<double>(looks_never) / claims - 2);
  }
  SECTION(
      "the fixed 3-seed test first, then the design for the claims it left inconclusive (what "
      "run --decide does without --decide-all): at most 10 % by the union bound") {
    int verdicts = 0, fixed = 0;
    for (int c = 0; c < claims; ++c) {
      const auto d = claim(rng, 0.0, design.max_seeds);
      const std::vector<double> three(d.begin(), d.begin() + 3);
      if (octb::t_interval(three).p < 0.05) {
        ++fixed;
        ++verdicts;
        continue;
      }
      verdicts += octb::sequential_verdict(d, design).verdict != "inconclusive";
    }
    const double rate = static_cast<double>(verdicts) / claims;
    const double mc = std::sqrt(0.1 * 0.9 / claims);
    WARN(fmt::format(
        "null claims, fixed 3-seed test then the design: {} of {} given a verdict ({:.2f} %), "
        "{} of them by the fixed test",
        verdicts, claims, 100 * rate, fixed));
    CHECK(rate <= 0.10 + 3 * mc);
    CHECK(rate > 0.05);  // the fixed look spends its own 5 %: the two-stage rate is above α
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
    octb::SequentialDesign never = design;
    never.futility = 0;
    int reproduced = 0, reversed = 0, seeds = 0, reproduced_never = 0;
    for (int c = 0; c < claims; ++c) {
      const auto d = claim(rng, delta, design.max_seeds);
      const auto v = octb::sequential_verdict(d, design);
      reproduced += v.verdict == "reproduced";
      reversed += v.verdict == "reversed";
      seeds += v.seeds;
      reproduced_never += octb::sequential_verdict(d, never).verdict == "reproduced";
    }
    const double power = static_cast<double>(reproduced) / claims;
    const double power_never = static_cast<double>(reproduced_never) / claims;
    const double lo =
        octb::t_test_power(delta, sd, design.max_seeds, octb::look_level(design.max_seeds, design));
    const double hi = octb::t_test_power(delta, sd, design.max_seeds, design.alpha);
    const double mc = std::sqrt(0.25 / claims);
    WARN(fmt::format(
        "planted {:.2f} µm (seed sd {:.2f}): reproduced {:.1f} % ({:.1f} % without the futility "
        "stop), reversed {} of {}; the fixed 10-seed t-test: {:.1f} % at the last look's level, "
        "{:.1f} % at α; {:.2f} seeds on average",
        delta, sd, 100 * power, 100 * power_never, reversed, claims, 100 * lo, 100 * hi,
        static_cast<double>(seeds) / claims));
    CHECK(power_never >= lo - 3 * mc);
    CHECK(power_never <= hi + 3 * mc);
    // the price of the futility stop: a few points of power at this size
    CHECK(power <= power_never);
    CHECK(power >= power_never - 0.06);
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

TEST_CASE(
    "the conditional power of the futility stop is the chance the last look decides on the "
    "current trend, and a claim without an effect stops at the first futility look",
    "[findings][sequential]") {
  const octb::SequentialDesign design;  // K 10, futility 0.1 from 4 seeds
  std::mt19937_64 rng(41);
  SECTION("the formula against a Monte-Carlo draw of the remaining seeds") {
    const boost::math::students_t t(design.max_seeds - 1.0);
    const double c = boost::math::quantile(
        boost::math::complement(t, octb::look_level(design.max_seeds, design) / 2));
    for (const std::vector<double>& x :
         {std::vector<double>{25.0, 30.0, 5.0, 40.0}, std::vector<double>{2.0, -6.0, 9.0, -1.0},
          std::vector<double>{10.0, 3.0, 14.0, 6.0, 1.0, 12.0}}) {
      const double cp = octb::conditional_power(x, design);
      const int n = static_cast<int>(x.size()), K = design.max_seeds;
      double sum = 0, ss = 0;
      for (double v : x) sum += v;
      const double m = sum / n;
      for (double v : x) ss += (v - m) * (v - m);
      const double s = std::sqrt(ss / (n - 1));
      std::normal_distribution<double> rest(m, s);
      const int draws = 200000;
      int hits = 0;
      for (int i = 0; i < draws; ++i) {
        double total = sum;
        for (int k = n; k < K; ++k) total += rest(rng);
        hits += std::abs(total) > c * s * std::sqrt(static_cast<double>(K));
      }
      const double mcp = static_cast<double>(hits) / draws;
      INFO(fmt::format("conditional power {:.4f}, Monte Carlo {:.4f}", cp, mcp));
      CHECK(cp == Approx(mcp).margin(3 * std::sqrt(0.25 / draws) + 1e-3));
    }
    CHECK(octb::conditional_power({1.0, 2.0}, design) >= 0);
    CHECK(octb::conditional_power(std::vector<double>(10, 1.0), design) == -1);  // at K: none
    CHECK(octb::conditional_power({3.0, 3.0, 3.0}, design) == 1.0);              // no spread
    CHECK(octb::conditional_power({0.0, 0.0, 0.0}, design) == 0.0);
  }
  SECTION("stops") {
    const auto v = octb::sequential_verdict({1.0, -1.0, 0.5, -0.5, 8.0, 9.0}, design);
    CHECK(v.verdict == "inconclusive");
    CHECK(v.futile);
    CHECK(v.seeds == 4);
    CHECK(v.conditional_power < 0.01);
    // three seeds are too few for the futility stop; no look decides yet
    const auto three = octb::sequential_verdict({1.0, -1.0, 0.5}, design);
    CHECK(three.verdict == "continue");
    CHECK_FALSE(three.futile);
    // a strong trend continues with a high conditional power
    const auto strong = octb::sequential_verdict({25.0, 30.0, 5.0, 40.0}, design);
    CHECK(strong.verdict == "continue");
    CHECK(strong.conditional_power > 0.5);
    octb::SequentialDesign never = design;
    never.futility = 0;
    CHECK(octb::sequential_verdict({1.0, -1.0, 0.5, -0.5}, never).verdict == "continue");
  }
}
