#include "process.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <spawn.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>

#include "octbench/error.h"
#include "octbench/subprocess.h"

extern char** environ;

namespace fs = std::filesystem;

namespace octb {

std::string self_exe() {
  std::error_code ec;
  auto p = fs::read_symlink("/proc/self/exe", ec);
  if (ec) throw Error("cannot find the octbench executable (/proc/self/exe)");
  return p.string();
}

std::string shell_quote(const std::string& s) {
  if (!s.empty() && s.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ"
                                        "0123456789_-./=:,+@%") == std::string::npos)
    return s;
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

std::vector<std::string> child_global_args(const GlobalOptions& g) {
  std::vector<std::string> args;
  for (const auto& p : g.plugins) args.insert(args.end(), {"--plugin", fs::absolute(p).string()});
  if (g.device != GlobalOptions{}.device) args.insert(args.end(), {"--device", g.device});
  if (g.log_every != GlobalOptions{}.log_every)  // the children's logs as often
    args.insert(args.end(), {"--log-every", fmt::format("{}", g.log_every)});
  return args;
}

pid_t spawn_process(const std::vector<std::string>& argv, const std::string& log) {
  if (argv.empty()) throw Error("spawn_process: no program");
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  int fd = -1;
  if (!log.empty()) {
    fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
    if (fd < 0) {
      posix_spawn_file_actions_destroy(&fa);
      throw Error(fmt::format("cannot open the log '{}': {}", log, std::strerror(errno)));
    }
    posix_spawn_file_actions_adddup2(&fa, fd, 1);
    posix_spawn_file_actions_adddup2(&fa, fd, 2);
  }
  pid_t pid = -1;
  const SpawnAttr attr;  // SIGTERM and SIGUSR1 as any program has them
  const int rc = posix_spawn(&pid, args[0], &fa, attr.get(), args.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  if (fd >= 0) ::close(fd);
  if (rc != 0) throw Error(fmt::format("cannot start '{}': {}", argv[0], std::strerror(rc)));
  return pid;
}

}  // namespace octb
