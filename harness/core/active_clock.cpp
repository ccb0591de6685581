#include "octbench/active_clock.h"

#include <time.h>

#include <chrono>
#include <mutex>
#include <thread>

namespace octb {
namespace {

using Clock = std::chrono::steady_clock;
constexpr double kTick = 0.2;  // seconds between ticks
constexpr double kStop = 2.0;  // a gap longer than this is a stop

struct State {
  std::mutex m;
  Clock::time_point origin = Clock::now(), last_tick = origin;
  double stopped = 0;
};

double since(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

State& state() {
  static State* s = [] {
    auto* st = new State;  // never destroyed: the ticker may outlive static destructors
    std::thread([st] {
      for (;;) {
        std::this_thread::sleep_for(std::chrono::duration<double>(kTick));
        std::lock_guard<std::mutex> lock(st->m);
        const auto now = Clock::now();
        const double gap = since(st->last_tick, now);
        if (gap > kStop) st->stopped += gap - kTick;
        st->last_tick = now;
      }
    }).detach();
    return st;
  }();
  return *s;
}

// the stops so far, with one the ticker has not seen the end of yet
double stopped_now(State& s, Clock::time_point now) {
  const double pending = since(s.last_tick, now);
  return s.stopped + (pending > kStop ? pending - kTick : 0.0);
}

}  // namespace

double active_seconds() {
  State& s = state();
  std::lock_guard<std::mutex> lock(s.m);
  const auto now = Clock::now();
  return since(s.origin, now) - stopped_now(s, now);
}

double process_cpu_seconds() {
  timespec t{};
  if (::clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t) != 0) return 0;
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

double stopped_seconds() {
  State& s = state();
  std::lock_guard<std::mutex> lock(s.m);
  return stopped_now(s, Clock::now());
}

}  // namespace octb
