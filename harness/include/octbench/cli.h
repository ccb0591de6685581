// The command registry. The octbench executable (harness/cli) builds its
// command line from it: each of its commands lives in harness/cli/NAME.cpp and
// registers itself with OCTB_CLI_COMMAND; a plugin may register more the same way.
#pragma once
#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "octbench/registry.h"  // OCTB_CONCAT

namespace CLI {
class App;
}

namespace octb {

/// Options every subcommand sees.
struct GlobalOptions {
  std::vector<std::string> plugins;  // --plugin PATH (repeatable)
  int threads = 0;                   // --threads N (0 = all cores)
  std::string device = "cpu";        // --device cpu|cuda
  double log_every = 30;             // --log-every S (progress.h)
};

/// setup(sub, globals) adds the subcommand's options to `sub` and returns the
/// function that runs it (called after plugins are loaded). It returns the exit code.
struct CliCommand {
  std::string name;
  std::string help;
  std::function<std::function<int()>(CLI::App& sub, const GlobalOptions& globals)> setup;
};

std::vector<CliCommand>& cli_commands();
bool add_cli_command(CliCommand c) noexcept;

/// Parses a CLI size 'XxYxZ' into {Z, Y, X}; throws InputError naming `flag`.
std::array<int64_t, 3> parse_size(const std::string& s, const char* flag);

/// Applies --threads (torch intra-op threads, OpenMP) once per process.
void apply_threads(int threads);

}  // namespace octb

#define OCTB_CLI_COMMAND(key, help_text)                                                       \
  static std::function<int()> OCTB_CONCAT(octb_cli_setup_, key)(CLI::App&,                     \
                                                                const ::octb::GlobalOptions&); \
  static const bool OCTB_CONCAT(octb_cli_registered_, key) =                                   \
      ::octb::add_cli_command({#key, help_text, &OCTB_CONCAT(octb_cli_setup_, key)});          \
  static std::function<int()> OCTB_CONCAT(octb_cli_setup_, key)
