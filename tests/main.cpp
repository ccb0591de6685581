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
  // A run's cells in one process unless a test names --jobs: the numbers the
  // tests compare depend on the thread count, which --jobs auto chooses by a
  // measurement of this machine (the tests of that choice name it).
  setenv("OCTBENCH_JOBS", "1", 0);
  return Catch::Session().run(argc, argv);
}
