// libFuzzer target: the HDF5 dataset reader (docs/security.md). The input is
// written to a file in /dev/shm (HDF5 reads files), opened, and every volume
// (up to 8) read: an octb::InputError or data, never a crash. Crashes inside
// libhdf5 itself are listed in docs/security.md.
#include <unistd.h>

#include <cstdio>
#include <string>

#include "octbench/dataset.h"
#include "octbench/error.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path = "/dev/shm/octb-h5-fuzz-" + std::to_string(getpid()) + ".h5";
  FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return 0;
  std::fwrite(data, 1, size, f);
  std::fclose(f);
  try {
    auto d = octb::Dataset::open(path);
    for (int64_t i = 0; i < d->size() && i < 8; ++i) d->volume(i);
    (void)d->split("train");
  } catch (const octb::InputError&) {
  }
  return 0;
}
