// libFuzzer target: a run folder's run.json, the way `octbench report` reads
// it (docs/security.md). Any bytes must give a RunRecord whose tables every
// reporter renders, or one octb::InputError naming the field, never a crash
// or another exception.
#include <sstream>
#include <string>

#include "octbench/error.h"
#include "octbench/reporter.h"
#include "octbench/results.h"
#include "octbench/run_results.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  auto j = nlohmann::json::parse(data, data + size, nullptr, false);
  if (j.is_discarded() || !j.is_object()) return 0;  // read_run refuses these first
  try {
    octb::upgrade_run(j);
    octb::RunRecord run = octb::run_from_json(j, "run.json");
    octb::aggregate_run(run);
    for (const auto* e : octb::reporters().entries()) {
      std::ostringstream out;
      e->create()->report(run, out);
    }
  } catch (const octb::InputError&) {
  }
  return 0;
}
