#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "octbench/architecture.h"
#include "octbench/metric.h"
#include "octbench/representation.h"
#include "test_util.h"

using namespace octb;

TEST_CASE("a duplicate name is an error naming both registrants", "[registry]") {
  struct E : EntryBase {};
  Registry<E> reg("widget");
  E a;
  a.name = "x";
  a.origin = "built-in (a.cpp)";
  E b = a;
  b.origin = "plugin 'p' (/tmp/p.so)";
  CHECK_FALSE(reg.try_add(a).has_value());
  auto err = reg.try_add(b);
  REQUIRE(err.has_value());
  CHECK(*err ==
        "duplicate widget 'x': registered by built-in (a.cpp) and again by plugin 'p' (/tmp/p.so)");
  CHECK(reg.at("x").origin == "built-in (a.cpp)");
  CHECK_THROWS_WITH(reg.at("y"), "unknown widget 'y' (registered: x)");
}

TEST_CASE("static registration left no startup errors", "[registry]") {
  CHECK(startup_errors().empty());
}

// Every built-in must survive linking: this list is the contract.
TEST_CASE("every built-in plugin is listed by octbench list --json", "[registry][cli]") {
  auto r = octb_test::octbench("list --json");
  REQUIRE(r.rc == 0);
  auto j = nlohmann::json::parse(r.output);
  auto names = [&](const char* kind) {
    std::vector<std::string> v;
    for (const auto& e : j.at(kind)) v.push_back(e.at("name").get<std::string>());
    return v;
  };
  using V = std::vector<std::string>;
  CHECK(names("architectures") == V{"inception", "resnet_a", "resnet_b", "resnext", "torchscript"});
  CHECK(names("metrics") == V{"acc", "mae", "mse", "rmae", "rmse"});
  CHECK(names("methods") == V{"cnn", "zhang_woern"});
  CHECK(names("reporters") == V{"console", "csv", "json", "latex", "markdown"});
  CHECK(names("representations") == V{"d1", "d3", "m1", "m3", "md", "vol", "vol2d"});
  for (const auto& kind :
       {"architectures", "representations", "methods", "metrics", "reporters", "datasets"})
    CHECK(j.contains(kind));
  CHECK(j.at("schema_version") == 1);
}

TEST_CASE("list rejects an unknown kind with the list of kinds", "[cli]") {
  auto r = octb_test::octbench("list gizmos");
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("unknown kind 'gizmos' (kinds: architectures"));
}

TEST_CASE("list --params prints parameters with defaults and ranges", "[cli]") {
  auto r = octb_test::octbench("list architectures --params");
  REQUIRE(r.rc == 0);
  CHECK_THAT(r.output,
             Catch::Contains("link           choice = residual   {residual|concat|none}"));
  CHECK_THAT(r.output, Catch::Contains("[3566851 parameters]"));
}
