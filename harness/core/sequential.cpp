#include "octbench/sequential.h"

#include <algorithm>
#include <cmath>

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
  }
  v.seeds = n;
  v.verdict = n >= d.max_seeds ? "inconclusive" : "continue";
  return v;
}

}  // namespace octb
