#include "octbench/sequential.h"

#include <algorithm>
#include <boost/math/distributions/normal.hpp>
#include <boost/math/distributions/students_t.hpp>
#include <cmath>
#include <numeric>

#include "octbench/paired_stats.h"

namespace octb {

namespace {
double spent(int seeds, const SequentialDesign& d) {
  if (seeds < d.first_look) return 0.0;
  const double t = std::min(1.0, static_cast<double>(seeds) / d.max_seeds);
  return d.alpha * std::pow(t, d.rho);
}
}  // namespace

double look_level(int seeds, const SequentialDesign& d) {
  if (seeds < d.first_look || seeds > d.max_seeds) return 0.0;
  return spent(seeds, d) - (seeds == d.first_look ? 0.0 : spent(seeds - 1, d));
}

double conditional_power(const std::vector<double>& x, const SequentialDesign& d) {
  const int n = static_cast<int>(x.size()), K = d.max_seeds;
  if (n < 2 || n >= K) return -1;
  const double sum = std::accumulate(x.begin(), x.end(), 0.0), m = sum / n;
  double ss = 0;
  for (double v : x) ss += (v - m) * (v - m);
  const double s = std::sqrt(ss / (n - 1));
  if (!(s > 0)) return m != 0 ? 1.0 : 0.0;
  const boost::math::students_t t(static_cast<double>(K - 1));
  const double c = boost::math::quantile(boost::math::complement(t, look_level(K, d) / 2));
  const boost::math::normal z;
  const double rest = K - n, total = sum + rest * m, spread = s * std::sqrt(rest);
  const double bar = c * s * std::sqrt(static_cast<double>(K));
  return boost::math::cdf(z, (total - bar) / spread) + boost::math::cdf(z, (-total - bar) / spread);
}

SequentialVerdict sequential_verdict(const std::vector<double>& differences,
                                     const SequentialDesign& d) {
  SequentialVerdict v;
  const int n = static_cast<int>(std::min<size_t>(differences.size(), d.max_seeds));
  for (int k = d.first_look; k <= n; ++k) {
    const std::vector<double> first(differences.begin(), differences.begin() + k);
    const MeanInterval t = t_interval(first);
    v.seeds = k;
    v.mean = t.mean;
    v.p = t.p;
    v.level = look_level(k, d);
    if (t.p < v.level) {
      v.verdict = t.mean > 0 ? "reproduced" : "reversed";
      return v;
    }
    if (k < d.max_seeds) {
      v.conditional_power = conditional_power(first, d);
      if (d.futility > 0 && k >= d.futility_from && v.conditional_power < d.futility) {
        v.verdict = "inconclusive";
        v.futile = true;
        return v;
      }
    } else {
      v.conditional_power = -1;
    }
  }
  v.seeds = n;
  v.verdict = n >= d.max_seeds ? "inconclusive" : "continue";
  return v;
}

}  // namespace octb
