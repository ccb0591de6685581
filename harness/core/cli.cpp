// The command registry (octbench/cli.h): the command line's own commands and
// any a plugin adds register here; harness/cli builds the command line from it.
#include "octbench/cli.h"

#include <fmt/format.h>
#include <torch/torch.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <thread>

#include "octbench/blas_threads.h"
#include "octbench/error.h"

namespace octb {

std::vector<CliCommand>& cli_commands() {
  static std::vector<CliCommand> c;
  return c;
}
bool add_cli_command(CliCommand c) noexcept {
  try {
    for (const auto& x : cli_commands())
      if (x.name == c.name) {
        startup_errors().push_back("duplicate command '" + c.name + "'");
        return false;
      }
    cli_commands().push_back(std::move(c));
    return true;
  } catch (...) {
    return false;
  }
}

void apply_threads(int threads) {
  static bool done = false;
  if (done) return;
  done = true;
  // 0: every core the machine reports. LibTorch's own default can be lower (it
  // counts physical cores through cpuinfo, and gave 1 on a 2-core VM).
  if (threads <= 0) threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  set_compute_threads(threads);
  torch::set_num_interop_threads(1);
}

std::array<int64_t, 3> parse_size(const std::string& s, const char* flag) {
  std::array<int64_t, 3> v{0, 0, 0};
  // one number is a cube, as a suite's `size = 32` is
  char* end = nullptr;
  const long cube = std::strtol(s.c_str(), &end, 10);
  if (!s.empty() && end && *end == 0)
    v = {cube, cube, cube};
  else if (std::sscanf(s.c_str(), "%ldx%ldx%ld", &v[0], &v[1], &v[2]) != 3)
    v = {0, 0, 0};
  if (v[0] <= 0 || v[1] <= 0 || v[2] <= 0)
    throw InputError(
        fmt::format("{} '{}' must be written XxYxZ or N (a cube), e.g. 64x64x64 or 64", flag, s));
  return {v[2], v[1], v[0]};  // X x Y x Z on the command line, stored as Z, Y, X
}

}  // namespace octb
