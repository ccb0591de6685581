// Running a shell command line and collecting what it printed; how a child
// process is started.
#pragma once
#include <spawn.h>
#include <sys/types.h>

#include <string>
#include <vector>

namespace octb {

struct CommandResult {
  int rc = -1;         // exit status; 128 + N when killed by signal N; -1 when it could not start
  std::string output;  // stdout and stderr together
};

/// Whether process `pid` of this machine exists (kill(pid, 0)); false for pid <= 0.
bool process_alive(int64_t pid);

/// Runs `cmd` with /bin/sh, stderr merged into stdout, and waits for it.
CommandResult run_command(const std::string& cmd);

/// Starts argv[0] with these arguments (no shell), its stdout and stderr
/// appended to `log` ("" keeps this process's), with SpawnAttr. Returns the
/// child's pid; throws Error naming the program and the system's reason when
/// it cannot start, or when `log` cannot be opened.
pid_t spawn_process(const std::vector<std::string>& argv, const std::string& log);

/// posix_spawn attributes every child of octbench starts with: SIGTERM and
/// SIGUSR1 unblocked and at their default action (octbench's own threads block
/// them; preemption.h), so that the child can be stopped as any program can.
class SpawnAttr {
 public:
  SpawnAttr();
  ~SpawnAttr();
  SpawnAttr(const SpawnAttr&) = delete;
  SpawnAttr& operator=(const SpawnAttr&) = delete;
  const posix_spawnattr_t* get() const { return &attr_; }

 private:
  posix_spawnattr_t attr_;
};

}  // namespace octb
