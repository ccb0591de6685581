#include "octbench/paired_stats.h"

#include <algorithm>
#include <boost/math/distributions/non_central_t.hpp>
#include <boost/math/distributions/normal.hpp>
#include <boost/math/distributions/students_t.hpp>
#include <cmath>
#include <numeric>
#include <random>

namespace octb {

WilcoxonResult wilcoxon_signed_rank(const std::vector<double>& d) {
  std::vector<double> v;
  for (double x : d)
    if (x != 0 && std::isfinite(x)) v.push_back(x);
  WilcoxonResult r;
  r.n = static_cast<int64_t>(v.size());
  if (r.n == 0) return r;
  std::vector<size_t> order(v.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(),
            [&](size_t a, size_t b) { return std::abs(v[a]) < std::abs(v[b]); });
  std::vector<double> rank(v.size());
  double tie_term = 0;  // sum of t³ − t over groups of tied |d|
  for (size_t i = 0; i < order.size();) {
    size_t j = i;
    while (j + 1 < order.size() && std::abs(v[order[j + 1]]) == std::abs(v[order[i]])) ++j;
    const double avg = 0.5 * static_cast<double>(i + j) + 1.0;
    for (size_t k = i; k <= j; ++k) rank[order[k]] = avg;
    const double t = static_cast<double>(j - i + 1);
    tie_term += t * t * t - t;
    i = j + 1;
  }
  for (size_t i = 0; i < v.size(); ++i)
    if (v[i] > 0) r.w_plus += rank[i];
  const double n = static_cast<double>(r.n);
  const double mean = n * (n + 1) / 4;
  if (r.n <= 25 && tie_term == 0) {
    // exact: the number of subsets of {1..n} with each rank sum
    const int max_sum = static_cast<int>(r.n * (r.n + 1) / 2);
    std::vector<double> count(static_cast<size_t>(max_sum) + 1, 0.0);
    count[0] = 1;
    for (int k = 1; k <= r.n; ++k)
      for (int s = max_sum; s >= k; --s)
        count[static_cast<size_t>(s)] += count[static_cast<size_t>(s - k)];
    const double total = std::ldexp(1.0, static_cast<int>(r.n));
    const int w = static_cast<int>(std::lround(std::min(r.w_plus, n * (n + 1) / 2 - r.w_plus)));
    double tail = 0;
    for (int s = 0; s <= w; ++s) tail += count[static_cast<size_t>(s)];
    r.p = std::min(1.0, 2 * tail / total);
    return r;
  }
  const double var = n * (n + 1) * (2 * n + 1) / 24 - tie_term / 48;
  if (var <= 0) return r;
  const double diff = r.w_plus - mean;
  const double corrected = diff == 0 ? 0 : diff - (diff > 0 ? 0.5 : -0.5);
  r.z = corrected / std::sqrt(var);
  const boost::math::normal norm;
  r.p = std::min(1.0, 2 * boost::math::cdf(boost::math::complement(norm, std::abs(r.z))));
  return r;
}

MeanInterval t_interval(const std::vector<double>& x, double level) {
  MeanInterval m;
  m.n = static_cast<int64_t>(x.size());
  if (m.n == 0) return m;
  m.mean = std::accumulate(x.begin(), x.end(), 0.0) / static_cast<double>(m.n);
  m.lo = m.hi = m.mean;
  if (m.n < 2) return m;
  double ss = 0;
  for (double v : x) ss += (v - m.mean) * (v - m.mean);
  const double se = std::sqrt(ss / static_cast<double>(m.n - 1) / static_cast<double>(m.n));
  const boost::math::students_t t(static_cast<double>(m.n - 1));
  const double q = boost::math::quantile(boost::math::complement(t, (1 - level) / 2));
  m.lo = m.mean - q * se;
  m.hi = m.mean + q * se;
  if (se > 0) {
    m.p = 2 * boost::math::cdf(boost::math::complement(t, std::abs(m.mean) / se));
  } else {
    m.p = m.mean == 0 ? 1 : 0;
  }
  return m;
}

MeanInterval welch_interval(const std::vector<double>& a, const std::vector<double>& b,
                            double level) {
  MeanInterval m;
  m.n = static_cast<int64_t>(a.size() + b.size());
  if (a.empty() || b.empty()) return m;
  auto mean_var = [](const std::vector<double>& x) {
    const double n = static_cast<double>(x.size());
    const double mu = std::accumulate(x.begin(), x.end(), 0.0) / n;
    double ss = 0;
    for (double v : x) ss += (v - mu) * (v - mu);
    return std::pair<double, double>{mu, x.size() > 1 ? ss / (n - 1) : 0.0};
  };
  const auto [ma, va] = mean_var(a);
  const auto [mb, vb] = mean_var(b);
  m.mean = m.lo = m.hi = ma - mb;
  if (a.size() < 2 || b.size() < 2) return m;
  const double na = static_cast<double>(a.size()), nb = static_cast<double>(b.size());
  const double sa = va / na, sb = vb / nb, se = std::sqrt(sa + sb);
  if (se == 0) {
    m.p = m.mean == 0 ? 1 : 0;
    return m;
  }
  const double dof = (sa + sb) * (sa + sb) / (sa * sa / (na - 1) + sb * sb / (nb - 1));
  const boost::math::students_t t(dof);
  const double q = boost::math::quantile(boost::math::complement(t, (1 - level) / 2));
  m.lo = m.mean - q * se;
  m.hi = m.mean + q * se;
  m.p = 2 * boost::math::cdf(boost::math::complement(t, std::abs(m.mean) / se));
  return m;
}

MeanInterval bootstrap_mean_interval(const std::vector<double>& in, uint64_t seed, double level,
                                     int resamples) {
  std::vector<double> x;
  for (double v : in)
    if (std::isfinite(v)) x.push_back(v);
  MeanInterval m;
  m.n = static_cast<int64_t>(x.size());
  if (x.empty()) return m;
  m.mean = std::accumulate(x.begin(), x.end(), 0.0) / static_cast<double>(m.n);
  m.lo = m.hi = m.mean;
  if (m.n < 2 || resamples < 1) return m;
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<size_t> pick(0, x.size() - 1);
  std::vector<double> means(static_cast<size_t>(resamples));
  int64_t at_most_0 = 0, at_least_0 = 0;
  for (auto& mu : means) {
    double s = 0;
    for (size_t k = 0; k < x.size(); ++k) s += x[pick(rng)];
    mu = s / static_cast<double>(x.size());
    at_most_0 += mu <= 0;
    at_least_0 += mu >= 0;
  }
  std::sort(means.begin(), means.end());
  const double a = (1 - level) / 2;
  const auto at = [&](double q) {  // the q-quantile of the resampled means (nearest rank)
    const auto i = static_cast<size_t>(
        std::clamp<double>(std::ceil(q * resamples) - 1, 0, static_cast<double>(resamples - 1)));
    return means[i];
  };
  m.lo = at(a);
  m.hi = at(1 - a);
  m.p = std::min(1.0, static_cast<double>(2 * std::min(at_most_0, at_least_0) + 1) /
                          static_cast<double>(resamples + 1));
  return m;
}

double t_test_power(double effect, double sd, int64_t n, double alpha) {
  if (n < 2) return 0;
  if (!(sd > 0)) return effect != 0 ? 1 : 0;
  const double df = static_cast<double>(n - 1);
  const boost::math::students_t t(df);
  const double crit = boost::math::quantile(boost::math::complement(t, alpha / 2));
  const double ncp = std::abs(effect) * std::sqrt(static_cast<double>(n)) / sd;
  const boost::math::non_central_t nct(df, ncp);
  return boost::math::cdf(boost::math::complement(nct, crit)) + boost::math::cdf(nct, -crit);
}

int64_t samples_for_power(double effect, double sd, double power, double alpha, int64_t max_n) {
  if (t_test_power(effect, sd, max_n, alpha) < power) return 0;
  int64_t lo = 2, hi = max_n;  // power grows with n: the first n that reaches it
  while (lo < hi) {
    const int64_t mid = lo + (hi - lo) / 2;
    if (t_test_power(effect, sd, mid, alpha) >= power)
      hi = mid;
    else
      lo = mid + 1;
  }
  return lo;
}

}  // namespace octb
