// The conformance check (octbench/conformance.h) on the built-ins, and
// `octbench check-plugin` on the example plugin and on the built-ins.
#include <catch2/catch.hpp>

#include "octbench/conformance.h"
#include "test_util.h"

TEST_CASE("every built-in plugin passes the conformance check", "[plugins]") {
  const auto problems = octb::check_conformance("built-in");
  for (const auto& p : problems) UNSCOPED_INFO(p);
  CHECK(problems.empty());
  auto r = octb_test::octbench("check-plugin --builtins");
  INFO(r.output);
  CHECK(r.rc == 0);
  CHECK_THAT(r.output, Catch::Contains("built-in plugins: conforms"));
}

TEST_CASE("check-plugin loads a plugin and checks what it registers", "[example]") {
  auto r = octb_test::octbench(std::string("check-plugin ") + OCTB_EXAMPLE_PLUGIN_SO);
  INFO(r.output);
  CHECK(r.rc == 0);
  CHECK_THAT(r.output, Catch::Contains("plugin plain_cnn") && Catch::Contains("conforms"));
  r = octb_test::octbench("check-plugin /nonexistent/x.so");
  CHECK(r.rc == 2);
}
