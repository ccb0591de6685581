// One stable hash for cache keys and configuration hashes: 64-bit FNV-1a of
// the bytes, the same on every machine, build and run.
#pragma once
#include <cstdint>
#include <string_view>

namespace octb {
inline uint64_t stable_hash(std::string_view bytes) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : bytes) h = (h ^ c) * 1099511628211ull;
  return h;
}
}  // namespace octb
