// Writing files so that readers see the old content or the new, never half.
//
// Contract: every file octbench writes goes through here. The bytes go to
// `<path>.partial-<pid>` (created exclusively), every write is checked, the
// file is fsync'ed, renamed onto `path`, and the folder is fsync'ed. On any
// failure the partial file is removed and octb::Error is thrown with one line
// naming the file and the system's reason ("No space left on device", "File
// too large", ...); `path` keeps its old content.
#pragma once
#include <string>
#include <string_view>

namespace octb {

/// Writes `bytes` to `path` atomically (see above).
void write_file_atomic(const std::string& path, std::string_view bytes);

/// The same for text.
inline void write_text_atomic(const std::string& path, const std::string& text) {
  write_file_atomic(path, text);
}

/// For writers that need a file name of their own (HDF5, libpng): write to
/// tmp_path(), then commit(). Destroyed without commit(), the partial file is
/// removed.
class AtomicFile {
 public:
  explicit AtomicFile(std::string path);
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;
  const std::string& path() const { return path_; }
  const std::string& tmp_path() const { return tmp_; }
  /// fsyncs the partial file, renames it onto path() and fsyncs the folder.
  void commit();
  /// Removes the partial file now (idempotent).
  void discard();

 private:
  std::string path_, tmp_;
  bool done_ = false;
};

/// Removes every `<path>.partial-<pid>` (what writers that were killed left).
/// Only while no other process can be writing `path` (its lock held).
void remove_partial_files(const std::string& path);

/// fsync of a folder (after a rename into it); errors are ignored where the
/// file system does not support it.
void fsync_dir(const std::string& dir);

/// Throws Error("writing '<path>' failed: <strerror(err)>[, hint]").
[[noreturn]] void throw_write_error(const std::string& path, int err);

}  // namespace octb
