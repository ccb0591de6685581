// libFuzzer target: the .npz reader (docs/security.md). Any input must give
// arrays or an octb::InputError, never a crash, a leak or an allocation beyond
// what a well-formed header may declare.
#include <cstddef>
#include <cstdint>

#include "octbench/error.h"
#include "octbench/npz.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    auto arrays = octb::read_npz_buffer(data, size, "fuzz.npz", {"data", "pos"});
    volatile size_t n = 0;
    for (const auto& [name, a] : arrays) n += a.bytes.size();
  } catch (const octb::InputError&) {
  }
  return 0;
}
