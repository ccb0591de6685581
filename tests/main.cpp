#define CATCH_CONFIG_RUNNER
#include <stdlib.h>

#include <catch2/catch.hpp>

int main(int argc, char* argv[]) {
  // The tests train what they time, resume and compare: no cell comes from
  // the shared cell cache unless a test names a --cache of its own.
  setenv("OCTBENCH_CELL_CACHE", "off", 0);
  return Catch::Session().run(argc, argv);
}
