#include "octbench/subprocess.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstring>

#include "octbench/error.h"

extern char** environ;

namespace octb {

SpawnAttr::SpawnAttr() {
  posix_spawnattr_init(&attr_);
  sigset_t none, reset;
  sigemptyset(&none);
  sigemptyset(&reset);
  sigaddset(&reset, SIGTERM);
  sigaddset(&reset, SIGUSR1);
  posix_spawnattr_setsigmask(&attr_, &none);
  posix_spawnattr_setsigdefault(&attr_, &reset);
  posix_spawnattr_setflags(&attr_, POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF);
}

SpawnAttr::~SpawnAttr() { posix_spawnattr_destroy(&attr_); }

bool process_alive(int64_t pid) {
  return pid > 0 && (::kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM);
}

namespace {

// posix_spawn of argv (no shell) with SpawnAttr, stdout and stderr to `fd`
// (-1: this process's); posix_spawn's error number, 0 when it started.
int spawn_to_fd(const std::vector<std::string>& argv, int fd, pid_t& pid) {
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  if (fd >= 0) {
    posix_spawn_file_actions_adddup2(&fa, fd, STDOUT_FILENO);
    posix_spawn_file_actions_adddup2(&fa, fd, STDERR_FILENO);
  }
  const SpawnAttr attr;  // SIGTERM and SIGUSR1 as any program has them
  const int rc = ::posix_spawn(&pid, args[0], &fa, attr.get(), args.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  return rc;
}

}  // namespace

pid_t spawn_process(const std::vector<std::string>& argv, const std::string& log) {
  if (argv.empty()) throw Error("spawn_process: no program");
  int fd = -1;
  if (!log.empty()) {
    fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
    if (fd < 0) throw Error(fmt::format("cannot open the log '{}': {}", log, std::strerror(errno)));
  }
  pid_t pid = -1;
  const int rc = spawn_to_fd(argv, fd, pid);
  if (fd >= 0) ::close(fd);
  if (rc != 0) throw Error(fmt::format("cannot start '{}': {}", argv[0], std::strerror(rc)));
  return pid;
}

CommandResult run_command(const std::string& cmd) {
  CommandResult r;
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) return r;
  pid_t pid = -1;
  const int rc = spawn_to_fd({"/bin/sh", "-c", cmd}, fds[1], pid);
  ::close(fds[1]);
  if (rc != 0) {
    ::close(fds[0]);
    return r;
  }
  char buf[4096];
  for (;;) {
    const ssize_t n = ::read(fds[0], buf, sizeof buf);
    if (n > 0) {
      r.output.append(buf, static_cast<size_t>(n));
    } else if (n == 0 || errno != EINTR) {
      break;
    }
  }
  ::close(fds[0]);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  r.rc = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  return r;
}

}  // namespace octb
