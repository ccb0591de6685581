// Progress reporting: a bar when stdout is a terminal, plain log lines otherwise.
#pragma once
#include <chrono>
#include <cstdint>
#include <string>

namespace octb {

/// How often long work writes a line when stdout is not a terminal (a log, a
/// SLURM job's output): at most once every `log_every_s()` seconds, 30 by
/// default, set by `octbench --log-every S` (0: every chance). A terminal gets
/// a status line instead, redrawn every second.
void set_log_every_s(double seconds);
double log_every_s();

/// True when stdout is not a terminal and log_every_s() has passed since the
/// last time this returned true (process-wide, so the trainer's lines inside an
/// epoch and a suite's lines between epochs share one clock; it starts when the
/// process does). Every caller that writes a periodic log line asks it first.
bool log_line_due();

/// What the trainer's progress lines start with (process-wide; empty by
/// default). A suite's cell indents them as it does its other lines under the
/// cell's name; LogPrefix sets it for a scope.
const std::string& log_prefix();
class LogPrefix {
 public:
  explicit LogPrefix(std::string prefix);
  ~LogPrefix();
  LogPrefix(const LogPrefix&) = delete;
  LogPrefix& operator=(const LogPrefix&) = delete;

 private:
  std::string previous_;
};

class Progress {
 public:
  Progress(std::string label, int64_t total);
  ~Progress();
  void update(int64_t done);  // cheap; prints at most ~10 times a second (terminal) or every 10 %
  void finish();

 private:
  std::string label_;
  int64_t total_, last_decile_ = -1;
  bool tty_, finished_ = false;
  std::chrono::steady_clock::time_point start_, last_;
};

}  // namespace octb
