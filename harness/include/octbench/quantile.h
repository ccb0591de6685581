// Quantiles of a sample, by a named rule (numpy.quantile's names), so that
// every median and percentile in the project is computed by one function.
#pragma once
#include <vector>

namespace octb {

enum class QuantileRule {
  Linear,       // numpy "linear" (type 7): interpolate at (n-1)q; the median of an even
                // sample is the mean of the middle two
  InvertedCdf,  // numpy "inverted_cdf": the smallest value with at least ceil(q n) values at
                // or below it (the nearest-rank percentile)
  Higher,       // numpy "higher": the value at ceil((n-1)q) (the upper median)
};

/// The q-quantile (q in [0, 1]) of `v` by `rule`; NaN for an empty sample.
/// O(n): `v` is taken by value and partly reordered.
double quantile(std::vector<double> v, double q, QuantileRule rule = QuantileRule::Linear);

/// quantile(v, 0.5, Linear).
double median(std::vector<double> v);

}  // namespace octb
