#include "octbench/run_folder.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "octbench/atomic_file.h"
#include "octbench/error.h"

namespace fs = std::filesystem;

namespace octb {

RunFolder::RunFolder(const std::string& dir, const nlohmann::json& identity, bool shared)
    : dir_(dir) {
  fs::create_directories(dir);
  const std::string lock = (fs::path(dir) / ".lock").string();
  fd_ = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0)
    throw InputError(
        fmt::format("run folder '{}': cannot open '{}': {}", dir, lock, std::strerror(errno)));
  if (::flock(fd_, (shared ? LOCK_SH : LOCK_EX) | LOCK_NB) != 0) {
    char pid[32] = {0};
    (void)!::pread(fd_, pid, sizeof pid - 1, 0);
    ::close(fd_);
    fd_ = -1;
    throw InputError(fmt::format(
        "run folder '{}' is in use by another octbench process ({}): wait for it, or "
        "choose another --out",
        dir,
        shared ? std::string("a single-process run")
               : fmt::format("pid {}, or the tasks of a SLURM array: `octbench status {}`",
                             std::string(pid).substr(0, std::string(pid).find('\n')), dir)));
  }
  const std::string pid = fmt::format("{}\n", getpid());
  if (!shared && ::ftruncate(fd_, 0) == 0) (void)!::pwrite(fd_, pid.data(), pid.size(), 0);

  const fs::path owner = fs::path(dir) / "owner.json";
  auto describe = [](const nlohmann::json& j) {
    return fmt::format("suite '{}' at scale '{}' (hash {})", j.value("suite", "?"),
                       j.value("scale", "?"), j.value("suite_hash", "?"));
  };
  auto refuse = [&](const nlohmann::json& has) {
    ::close(fd_);
    fd_ = -1;
    throw InputError(fmt::format(
        "run folder '{}' belongs to {}; this run is {}: choose another --out (a folder holds "
        "the cells of one suite)",
        dir, describe(has), describe(identity)));
  };
  std::error_code ec;
  if (fs::exists(owner, ec)) {
    std::ifstream f(owner);
    auto has = nlohmann::json::parse(f, nullptr, false);
    if (has.is_discarded() || !has.is_object()) {
      ::close(fd_);
      fd_ = -1;
      throw InputError(fmt::format(
          "run folder '{}': owner.json is not valid JSON (damaged?): choose another --out", dir));
    }
    for (const char* k : {"suite", "scale", "suite_hash"})
      if (has.value(k, "") != identity.value(k, "")) refuse(has);
    return;
  }
  // A folder written before owner.json existed: its run.json names the suite and scale.
  if (fs::exists(fs::path(dir) / "run.json", ec)) {
    std::ifstream f(fs::path(dir) / "run.json");
    auto run = nlohmann::json::parse(f, nullptr, false);
    if (run.is_object() && (run.value("suite", "") != identity.value("suite", "") ||
                            run.value("scale", "") != identity.value("scale", "")))
      refuse({{"suite", run.value("suite", "?")},
              {"scale", run.value("scale", "?")},
              {"suite_hash", "not recorded"}});
  }
  write_text_atomic(owner.string(), identity.dump(2) + "\n");
}

RunFolder::~RunFolder() {
  if (fd_ >= 0) ::close(fd_);  // releases the flock
}

CellLock::CellLock(const std::string& cell_dir) : dir_(cell_dir) {}

CellLock::~CellLock() {
  if (fd_ >= 0) ::close(fd_);
}

bool CellLock::try_lock() {
  if (fd_ >= 0) return true;
  fs::create_directories(dir_);
  const std::string lock = (fs::path(dir_) / ".lock").string();
  fd_ = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0)
    throw InputError(
        fmt::format("cell folder '{}': cannot open '{}': {}", dir_, lock, std::strerror(errno)));
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    ::close(fd_);
    fd_ = -1;
    return false;
  }
  return true;
}

bool CellLock::held_elsewhere(const std::string& cell_dir) {
  const std::string lock = (fs::path(cell_dir) / ".lock").string();
  const int fd = ::open(lock.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return false;
  const bool held = ::flock(fd, LOCK_SH | LOCK_NB) != 0;
  ::close(fd);
  return held;
}

}  // namespace octb
