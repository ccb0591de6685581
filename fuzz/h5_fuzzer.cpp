// libFuzzer target: the HDF5 dataset reader (docs/security.md). The input is
// written to a file in /dev/shm (HDF5 reads files), opened, and every volume
// (up to 8) read: an octb::InputError or data, never a crash. Crashes inside
// libhdf5 itself are listed in docs/security.md.
#include <string>

#include "octbench/dataset.h"
#include "octbench/error.h"
#include "scratch_file.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = write_scratch_file("h5", ".h5", data, size);
  if (path.empty()) return 0;
  try {
    auto d = octb::Dataset::open(path);
    for (int64_t i = 0; i < d->size() && i < 8; ++i) d->volume(i);
    (void)d->split("train");
  } catch (const octb::InputError&) {
  }
  return 0;
}
