#include "octbench/quantile.h"

#include <algorithm>
#include <cmath>
#include <cstddef>

namespace octb {

double quantile(std::vector<double> v, double q, QuantileRule rule) {
  if (v.empty()) return std::nan("");
  const size_t n = v.size();
  q = std::clamp(q, 0.0, 1.0);
  auto nth = [&](size_t k) {
    k = std::min(k, n - 1);
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
    return v[k];
  };
  switch (rule) {
    case QuantileRule::InvertedCdf: {
      const double rank = std::ceil(q * static_cast<double>(n));
      return nth(rank < 1 ? 0 : static_cast<size_t>(rank) - 1);
    }
    case QuantileRule::Higher:
      return nth(static_cast<size_t>(std::ceil(static_cast<double>(n - 1) * q)));
    case QuantileRule::Linear:
    default: {
      const double h = static_cast<double>(n - 1) * q;
      const size_t lo = static_cast<size_t>(std::floor(h));
      const double a = nth(lo);
      if (lo + 1 >= n) return a;
      // the next value up: the smallest of those after position lo
      const double b = *std::min_element(v.begin() + static_cast<std::ptrdiff_t>(lo) + 1, v.end());
      const double f = h - static_cast<double>(lo);
      return f == 0 ? a : (1 - f) * a + f * b;
    }
  }
}

double median(std::vector<double> v) { return quantile(std::move(v), 0.5, QuantileRule::Linear); }

}  // namespace octb
