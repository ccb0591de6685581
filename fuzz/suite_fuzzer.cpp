// libFuzzer target: the suite parser and validator (docs/security.md). Any
// TOML text must give a Suite or one octb::InputError listing FILE:LINE:COL
// problems, never a crash. Nothing is simulated or trained.
#include <string>

#include "octbench/error.h"
#include "octbench/suite.h"
#include "scratch_file.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = write_scratch_file("suite", ".toml", data, size);
  if (path.empty()) return 0;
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
