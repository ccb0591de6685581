#include "octbench/progress.h"

#include <fmt/format.h>
#include <unistd.h>

#include <cstdio>

namespace octb {
namespace {
double g_log_every_s = 30;
// The last periodic log line; the clock starts when the library is loaded.
std::chrono::steady_clock::time_point g_last_log_line = std::chrono::steady_clock::now();
std::string g_log_prefix;
}  // namespace

void set_log_every_s(double seconds) { g_log_every_s = seconds > 0 ? seconds : 0; }
double log_every_s() { return g_log_every_s; }

const std::string& log_prefix() { return g_log_prefix; }
LogPrefix::LogPrefix(std::string prefix) : previous_(std::move(g_log_prefix)) {
  g_log_prefix = std::move(prefix);
}
LogPrefix::~LogPrefix() { g_log_prefix = std::move(previous_); }

bool log_line_due() {
  static const bool tty = isatty(STDOUT_FILENO) != 0;
  if (tty) return false;
  const auto now = std::chrono::steady_clock::now();
  if (std::chrono::duration<double>(now - g_last_log_line).count() < g_log_every_s) return false;
  g_last_log_line = now;
  return true;
}

Progress::Progress(std::string label, int64_t total)
    : label_(std::move(label)),
      total_(total > 0 ? total : 1),
      tty_(isatty(STDOUT_FILENO) != 0),
      start_(std::chrono::steady_clock::now()),
      last_(start_) {}

Progress::~Progress() { finish(); }

void Progress::update(int64_t done) {
  auto now = std::chrono::steady_clock::now();
  const double secs = std::chrono::duration<double>(now - start_).count();
  const double rate = secs > 0 ? done / secs : 0;
  const double eta = rate > 0 ? (total_ - done) / rate : 0;
  if (tty_) {
    if (done < total_ && now - last_ < std::chrono::milliseconds(100)) return;
    last_ = now;
    const int width = 30, filled = static_cast<int>(width * done / total_);
    fmt::print("\r{} [{}{}] {}/{} {:.1f}/s eta {:.0f}s ", label_, std::string(filled, '#'),
               std::string(width - filled, '.'), done, total_, rate, eta);
    std::fflush(stdout);
  } else {
    const int64_t decile = 10 * done / total_;
    if (decile == last_decile_) return;
    last_decile_ = decile;
    fmt::print("{}: {}/{} ({:.0f}%), {:.1f}/s, {:.1f}s elapsed\n", label_, done, total_,
               100.0 * done / total_, rate, secs);
    std::fflush(stdout);
  }
}

void Progress::finish() {
  if (finished_) return;
  finished_ = true;
  if (tty_) fmt::print("\n");
}

}  // namespace octb
