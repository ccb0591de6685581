// Progress reporting: a bar when stdout is a terminal, plain log lines otherwise.
#pragma once
#include <chrono>
#include <cstdint>
#include <string>

namespace octb {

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
