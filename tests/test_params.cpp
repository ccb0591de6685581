#include <catch2/catch.hpp>

#include "octbench/error.h"
#include "octbench/param.h"

using namespace octb;

static std::vector<ParamSpec> specs() {
  return {ParamSpec::integer("blocks", 4, 1, 16, "blocks"), ParamSpec::real("lr", 1e-4, 0, 1, "lr"),
          ParamSpec::choice("link", "residual", {"residual", "concat", "none"}, "link"),
          ParamSpec::boolean("ema", false, "ema")};
}

TEST_CASE("parameters take their defaults", "[params]") {
  std::vector<ParamIssue> issues;
  auto p = resolve_params(specs(), {}, issues);
  CHECK(issues.empty());
  CHECK(p.get_int("blocks") == 4);
  CHECK(p.get_real("lr") == Approx(1e-4));
  CHECK(p.get_string("link") == "residual");
  CHECK_FALSE(p.get_bool("ema"));
  CHECK(p.canonical() == "blocks=4,ema=false,link=residual,lr=0.0001");
}

TEST_CASE("every parameter problem is reported, not only the first", "[params]") {
  std::vector<ParamIssue> issues;
  resolve_params(specs(),
                 {{"blocks", int64_t{40}},
                  {"link", std::string("cocnat")},
                  {"lr", std::string("x")},
                  {"blcoks", int64_t{1}}},
                 issues);
  REQUIRE(issues.size() == 4);
  std::string all;
  for (auto& i : issues) all += i.message + "\n";
  CHECK_THAT(all, Catch::Contains("unknown parameter 'blcoks' (declared: blocks, lr, link, ema)"));
  CHECK_THAT(all, Catch::Contains("parameter 'blocks' = 40 is out of range [1, 16]"));
  CHECK_THAT(all,
             Catch::Contains("parameter 'link' = 'cocnat' is not one of: residual, concat, none"));
  CHECK_THAT(all, Catch::Contains("parameter 'lr' must be real (got 'x')"));
}

TEST_CASE("ints are accepted where a real is declared", "[params]") {
  std::vector<ParamIssue> issues;
  auto p = resolve_params(specs(), {{"lr", int64_t{1}}}, issues);
  CHECK(issues.empty());
  CHECK(p.get_real("lr") == 1.0);
}

TEST_CASE("key=value assignments parse to typed values", "[params]") {
  auto given = parse_param_assignments(specs(), {"blocks=3", "ema=true", "link=none", "lr=0.5"});
  auto p = resolve_params_or_throw(specs(), given, "test");
  CHECK(p.get_int("blocks") == 3);
  CHECK(p.get_bool("ema"));
  CHECK(p.get_string("link") == "none");
  CHECK(p.get_real("lr") == 0.5);
  CHECK_THROWS_WITH(
      resolve_params_or_throw(specs(), parse_param_assignments(specs(), {"blocks=x"}), "arch 'y'"),
      "arch 'y': parameter 'blocks' must be int (got 'x')");
  CHECK_THROWS_AS(parse_param_assignments(specs(), {"noequals"}), InputError);
}
