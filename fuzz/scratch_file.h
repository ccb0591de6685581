// The fuzz input as a file (the readers read files, not buffers): one path in
// /dev/shm per process and target, rewritten on every run.
#pragma once
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <string>

/// Writes `data` to /dev/shm/octb-NAME-fuzz-PID.EXT and returns the path, or ""
/// when the file cannot be written (the run is then skipped).
inline std::string write_scratch_file(const char* name, const char* ext, const uint8_t* data,
                                      size_t size) {
  const std::string path =
      "/dev/shm/octb-" + std::string(name) + "-fuzz-" + std::to_string(getpid()) + ext;
  FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return "";
  const bool ok = std::fwrite(data, 1, size, f) == size;
  return std::fclose(f) == 0 && ok ? path : "";
}
