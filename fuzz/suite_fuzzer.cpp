// libFuzzer target: the suite parser and validator (docs/security.md). Any
// TOML text must give a Suite or one octb::InputError listing FILE:LINE:COL
// problems, never a crash. Nothing is simulated or trained.
#include <unistd.h>

#include <cstdio>
#include <string>

#include "octbench/error.h"
#include "octbench/suite.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path = "/dev/shm/octb-suite-fuzz-" + std::to_string(getpid()) + ".toml";
  FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return 0;
  std::fwrite(data, 1, size, f);
  std::fclose(f);
  for (const char* scale : {"paper", "smoke"}) {
    try {
      auto s = octb::load_suite(path, scale);
      volatile size_t n = s.cells.size();
      (void)n;
    } catch (const octb::InputError&) {
    }
  }
  return 0;
}
