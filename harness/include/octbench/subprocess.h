// Running a shell command line and collecting what it printed.
#pragma once
#include <string>

namespace octb {

struct CommandResult {
  int rc = -1;         // exit status; 128 + N when killed by signal N; -1 when it could not start
  std::string output;  // stdout and stderr together
};

/// Runs `cmd` with /bin/sh, stderr merged into stdout, and waits for it.
CommandResult run_command(const std::string& cmd);

}  // namespace octb
