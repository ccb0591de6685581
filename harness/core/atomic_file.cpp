#include "octbench/atomic_file.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>

#include "octbench/error.h"

namespace fs = std::filesystem;

namespace octb {

[[noreturn]] void throw_write_error(const std::string& path, int err) {
  const char* hint = err == ENOSPC   ? " (free some space, or write elsewhere with --out)"
                     : err == EFBIG  ? " (the file size limit, ulimit -f, was reached)"
                     : err == EDQUOT ? " (disk quota exceeded)"
                     : err == EACCES || err == EPERM || err == EROFS
                         ? " (no permission to write there: choose another --out)"
                         : "";
  throw Error(fmt::format("writing '{}' failed: {}{}", path, std::strerror(err), hint));
}

namespace {
std::string partial_name(const std::string& path) {
  return fmt::format("{}.partial-{}", path, getpid());
}

void fsync_path(const std::string& file, const std::string& report_as) {
  const int fd = ::open(file.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw_write_error(report_as, errno);
  if (::fsync(fd) != 0 && errno != EINVAL) {
    const int e = errno;
    ::close(fd);
    throw_write_error(report_as, e);
  }
  ::close(fd);
}
}  // namespace

void remove_partial_files(const std::string& path) {
  const std::filesystem::path p(path);
  const std::string prefix = p.filename().string() + ".partial-";
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(
           p.has_parent_path() ? p.parent_path() : std::filesystem::path("."), ec))
    if (e.path().filename().string().rfind(prefix, 0) == 0) std::filesystem::remove(e.path(), ec);
}

void fsync_dir(const std::string& dir) {
  const int fd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return;
  (void)::fsync(fd);
  ::close(fd);
}

void write_file_atomic(const std::string& path, std::string_view bytes) {
  const std::string tmp = partial_name(path);
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) {
    if (errno == EEXIST) {  // a partial file of an earlier process with our pid: ours to replace
      ::unlink(tmp.c_str());
      return write_file_atomic(path, bytes);
    }
    throw_write_error(path, errno);
  }
  auto fail = [&](int err) {
    ::close(fd);
    ::unlink(tmp.c_str());
    throw_write_error(path, err);
  };
  size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t w = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (w < 0) {
      if (errno == EINTR) continue;
      fail(errno);
    }
    if (w == 0) fail(EIO);
    done += static_cast<size_t>(w);
  }
  if (::fsync(fd) != 0 && errno != EINVAL) fail(errno);
  if (::close(fd) != 0) {
    const int e = errno;
    ::unlink(tmp.c_str());
    throw_write_error(path, e);
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const int e = errno;
    ::unlink(tmp.c_str());
    throw_write_error(path, e);
  }
  fsync_dir(fs::path(path).parent_path().string());
}

AtomicFile::AtomicFile(std::string path) : path_(std::move(path)), tmp_(partial_name(path_)) {
  ::unlink(tmp_.c_str());
}

AtomicFile::~AtomicFile() { discard(); }

void AtomicFile::discard() {
  if (done_) return;
  ::unlink(tmp_.c_str());
  done_ = true;
}

void AtomicFile::commit() {
  if (done_) throw Error(fmt::format("'{}': committed twice", path_));
  try {
    fsync_path(tmp_, path_);
  } catch (...) {
    discard();
    throw;
  }
  if (::rename(tmp_.c_str(), path_.c_str()) != 0) {
    const int e = errno;
    discard();
    throw_write_error(path_, e);
  }
  done_ = true;
  fsync_dir(fs::path(path_).parent_path().string());
}

}  // namespace octb
