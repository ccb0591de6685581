#define CATCH_CONFIG_RUNNER
#include <stdlib.h>

#include <catch2/catch.hpp>

int main(int argc, char* argv[]) {
  // The tests train what they time, resume and compare: no cell comes from
  // the shared cell cache unless a test names a --cache of its own.
  setenv("OCTBENCH_CELL_CACHE", "off", 0);
  // Two tests' octbench processes share the cores: idle OpenMP threads sleep
  // (what octbench's long commands choose for themselves; README, "Sharing
  // the machine"), set here so that they need not start themselves again.
  setenv("OMP_WAIT_POLICY", "PASSIVE", 0);
  return Catch::Session().run(argc, argv);
}
