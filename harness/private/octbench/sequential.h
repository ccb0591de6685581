// Deciding a claim by adding seeds and looking after each one, without
// inflating false verdicts (docs/findings.md, "Deciding with more seeds").
//
// A group-sequential design over seeds with an alpha-spending function
// (Lan & DeMets 1983; the power family A(t) = α t^ρ of Kim & DeMets 1987,
// Jennison & Turnbull, "Group Sequential Methods", 2000, §7.2; ρ = 3 spends
// little early, close to O'Brien–Fleming's boundary). Look k (after seed n_k,
// from `first_look` seeds on, at most `max_seeds`) tests the per-seed paired
// differences d_1..d_{n_k} with the two-sided one-sample t-test at level
// α_k = A(n_k / max_seeds) − A(n_{k−1} / max_seeds). The claim is decided at the
// first look whose p < α_k: "reproduced" when the mean difference is positive
// (the claim holds), "reversed" when negative; after max_seeds seeds without
// a decision it is "inconclusive". Since Σ α_k = A(1) = α, the union bound
// holds the rate of false verdicts (any verdict when there is no difference)
// at α or below, whatever the correlation between looks (conservative: the
// exact group-sequential boundary would spend the same α with more power).
// tests/test_sequential.cpp measures it on 10,000 null claims.
//
// Futility (non-binding stochastic curtailment; Lan, Simon & Halperin 1982,
// "Stochastically curtailed tests in long-term clinical trials", Sequential
// Analysis 1; the B-value form of Lan & Wittes 1988, Biometrics 44; Jennison
// & Turnbull 2000, §10.2): from `futility_from` seeds on, a look that does not
// decide computes the conditional power, the chance that the last look
// (max_seeds) decides if the remaining seeds' differences follow the current
// trend (their mean and sd so far), and stops the claim as inconclusive when
// it is below `futility`. Stopping for futility only removes chances to give
// a verdict, so the false-verdict rate stays at or below α (the boundaries
// are those of the design without it: "non-binding"); the price is a little
// power, measured in tests/test_sequential.cpp.
#pragma once
#include <string>
#include <vector>

namespace octb {

struct SequentialDesign {
  int max_seeds = 10;      // the last look
  int first_look = 3;      // the first seed count looked at (a t-test needs n >= 2)
  double alpha = 0.05;     // the whole design's false-verdict rate, two-sided
  double rho = 3.0;        // the spending function's power
  double futility = 0.10;  // stop when the conditional power is below this (0: never)
  int futility_from = 4;   // the first seed count a futility stop may come at
};

/// α spent by the look at `seeds` seeds: A(seeds / max_seeds) − A(previous look's).
double look_level(int seeds, const SequentialDesign& d);

struct SequentialVerdict {
  std::string verdict;                // "reproduced" | "reversed" | "inconclusive" | "continue"
  int seeds = 0;                      // the seeds it rests on (the deciding look's, or all)
  double mean = 0, p = 1, level = 0;  // at the deciding (or last) look
  /// at the last look that did not decide (before max_seeds): the chance the
  /// last look decides under the current trend; -1: not computed
  double conditional_power = -1;
  bool futile = false;  // "inconclusive" because conditional_power < futility
};

/// The conditional power after the first `seeds.size()` differences (n of
/// them) of a design with K = d.max_seeds > n: with their mean m and sd s taken
/// as the truth for the K − n still to come, the probability that the t
/// statistic of all K exceeds the last look's two-sided critical value
/// (t quantile at 1 − look_level(K)/2, K − 1 df) in either direction:
/// Φ((S + (K−n)m − cσ√K) / (σ√(K−n))) + Φ((−S − (K−n)m − cσ√K) / (σ√(K−n)))
/// with S the sum so far and σ = s. Counting the last look only, it is a
/// little below the design's true chance (the looks between can decide
/// too), which stops slightly more often. s = 0: 1 when m ≠ 0, else 0.
double conditional_power(const std::vector<double>& seeds, const SequentialDesign& d);

/// Applies the design to `differences` (one per seed, in the order the seeds
/// were run): the first look that decides, else the first look from
/// futility_from seeds whose conditional power is below `futility`
/// ("inconclusive", futile), else "continue" while fewer than max_seeds seeds
/// have run, else "inconclusive". Looking again with more seeds gives the
/// same verdict for the seeds already looked at.
SequentialVerdict sequential_verdict(const std::vector<double>& differences,
                                     const SequentialDesign& d = {});

}  // namespace octb
