// Starting octbench again as a child process: a suite's cells run in their own
// processes (`run --jobs`), and SLURM scripts name the executable.
#pragma once
#include <sys/types.h>

#include <string>
#include <vector>

#include "octbench/cli.h"

namespace octb {

/// The running octbench executable (from /proc/self/exe); throws Error if unknown.
std::string self_exe();

/// `s` quoted for a POSIX shell when it needs to be.
std::string shell_quote(const std::string& s);

/// The global options a child octbench needs to act as this one: --plugin
/// (absolute paths), --device, --log-every when not the default. Not
/// --threads: each child is given its own.
std::vector<std::string> child_global_args(const GlobalOptions& g);

/// Starts argv[0] with these arguments (no shell), its stdout and stderr
/// appended to `log` ("" keeps this process's). Returns the child's pid;
/// throws Error naming the program and the system's reason when it cannot
/// start, or when `log` cannot be opened.
pid_t spawn_process(const std::vector<std::string>& argv, const std::string& log);

}  // namespace octb
