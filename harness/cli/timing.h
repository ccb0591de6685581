// Wall-clock timing of repeated calls, shared by `octbench bench` and `peak`.
#pragma once
#include <chrono>
#include <cmath>
#include <cstdint>
#include <functional>
#include <vector>

namespace octb {

/// Seconds per call: mean and sample standard deviation.
struct Spread {
  double mean_s = 0, std_s = 0;
};

/// The seconds of each of `reps` timed calls of `f`, after `warmup` untimed
/// ones (allocations, oneDNN primitive creation).
inline std::vector<double> call_seconds(const std::function<void()>& f, int64_t reps,
                                        int64_t warmup = 1) {
  for (int64_t i = 0; i < warmup; ++i) f();
  std::vector<double> s;
  for (int64_t i = 0; i < reps; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    f();
    s.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  return s;
}

/// Mean and sample standard deviation of `s` (0 for fewer than two).
inline Spread spread_of(const std::vector<double>& s) {
  Spread r;
  for (double v : s) r.mean_s += v / static_cast<double>(s.size());
  for (double v : s) r.std_s += (v - r.mean_s) * (v - r.mean_s);
  r.std_s = s.size() > 1 ? std::sqrt(r.std_s / static_cast<double>(s.size() - 1)) : 0;
  return r;
}

/// `reps` timed calls of `f` after `warmup` untimed ones.
inline Spread time_calls(const std::function<void()>& f, int64_t reps, int64_t warmup = 1) {
  return spread_of(call_seconds(f, reps, warmup));
}

}  // namespace octb
