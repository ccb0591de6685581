// Starting octbench again as a child process: a suite's cells run in their own
// processes (`run --jobs`), and SLURM scripts name the executable.
#pragma once
#include <sys/types.h>

#include <string>
#include <vector>

#include "octbench/cli.h"
#include "octbench/subprocess.h"  // spawn_process

namespace octb {

/// The running octbench executable (from /proc/self/exe); throws Error if unknown.
std::string self_exe();

/// `s` quoted for a POSIX shell when it needs to be.
std::string shell_quote(const std::string& s);

/// The global options a child octbench needs to act as this one: --plugin
/// (absolute paths), --device, --log-every when not the default. Not
/// --threads: each child is given its own.
std::vector<std::string> child_global_args(const GlobalOptions& g);

}  // namespace octb
