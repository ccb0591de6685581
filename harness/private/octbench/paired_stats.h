// Paired statistics for comparing two configurations on the same test volumes
// and seeds (docs/findings.md): the Wilcoxon signed-rank test on per-volume
// differences within a seed, and a Student-t interval of the mean difference
// (over volumes with one seed, over per-seed means with several).
#pragma once
#include <cstdint>
#include <vector>

namespace octb {

/// Two-sided Wilcoxon signed-rank test of "the differences are centred on 0".
/// Zero differences are dropped (Wilcoxon's rule); tied |d| get average ranks.
/// p comes from the exact null distribution for n <= 25 without ties, else from
/// the normal approximation with tie and continuity corrections. n = 0 gives p = 1.
struct WilcoxonResult {
  int64_t n = 0;      // non-zero differences
  double w_plus = 0;  // sum of the ranks of the positive differences
  double z = 0;       // normal score (0 when the exact distribution was used)
  double p = 1;
};
WilcoxonResult wilcoxon_signed_rank(const std::vector<double>& d);

/// The mean of x with its two-sided Student-t interval at `level` and the
/// one-sample t-test p-value against 0. n < 2 gives lo = hi = mean and p = 1.
struct MeanInterval {
  int64_t n = 0;
  double mean = 0, lo = 0, hi = 0;
  double p = 1;
};
MeanInterval t_interval(const std::vector<double>& x, double level = 0.95);

/// The mean of x with the percentile interval of `resamples` bootstrap means
/// (volumes drawn with replacement, from std::mt19937_64 seeded with `seed`:
/// the same input and seed give the same interval) and the bootstrap p of
/// "the mean is 0": 2 min(#{mean* <= 0}, #{mean* >= 0}) + 1 over resamples + 1,
/// at most 1. Interval and p come from the same resamples, so the interval
/// excludes 0 exactly when p < 1 − level (up to the +1 and the quantile's
/// rounding). Heavy tails (a method that fails badly on a few volumes) widen
/// both alike, where a t-interval beside a rank test's p disagree.
/// Non-finite values are dropped; n < 2 gives lo = hi = mean, p = 1.
MeanInterval bootstrap_mean_interval(const std::vector<double>& x, uint64_t seed,
                                     double level = 0.95, int resamples = 10000);

/// The power of the two-sided one-sample t-test at level `alpha` with `n`
/// samples to detect a mean of `effect` when the samples' standard deviation
/// is `sd`: P(|T| > t(1 − alpha/2, n − 1)) for T noncentral t with n − 1
/// degrees of freedom and noncentrality effect √n / sd. n < 2 or sd <= 0
/// gives 0 (no test), unless sd is 0 and effect is not (1).
double t_test_power(double effect, double sd, int64_t n, double alpha = 0.05);

/// The fewest samples n >= 2 at which t_test_power reaches `power`, or 0 when
/// more than `max_n` would be needed (a difference indistinguishable from 0).
int64_t samples_for_power(double effect, double sd, double power = 0.8, double alpha = 0.05,
                          int64_t max_n = 1000);

/// The difference of means mean(a) − mean(b) of two independent samples with
/// its Welch (unequal variances) t-interval at `level` and two-sided p-value.
/// Either sample below 2 gives lo = hi = the difference and p = 1.
MeanInterval welch_interval(const std::vector<double>& a, const std::vector<double>& b,
                            double level = 0.95);

}  // namespace octb
