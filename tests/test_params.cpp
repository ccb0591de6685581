#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cstdio>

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

// Composable parameters: the cnn method's architecture is a component {name, params}.
#include "octbench/architecture.h"
#include "octbench/method.h"

TEST_CASE("a component parameter resolves recursively against its registry", "[params]") {
  const auto& cnn = methods().at("cnn");
  std::vector<ParamIssue> issues;
  auto p = resolve_params(cnn.params, {}, issues);
  REQUIRE(issues.empty());
  CHECK(p.get_component("architecture").name == "inception");
  // the default component with every parameter it declares
  CHECK(format_value(p.get_component("architecture").params.at("link")) == "residual");
  CHECK(format_value(p.get_component("architecture").params.at("width")) == "1");
  CHECK(p.get_component("representation").name == "vol");

  auto given = parse_param_assignments(
      cnn.params, {"architecture.link=concat", "architecture.width=0.5", "split=6d"});
  p = resolve_params_or_throw(cnn.params, given, "t");
  CHECK(p.get_component("architecture").name == "inception");
  CHECK(std::get<std::string>(p.get_component("architecture").params.at("link")) == "concat");
  CHECK(std::get<double>(p.get_component("architecture").params.at("width")) == 0.5);
  CHECK(p.get_string("split") == "6d");
  // the tree's JSON form, and back
  const auto j = p.to_json();
  CHECK(j["architecture"]["name"] == "inception");
  CHECK(j["architecture"]["params"]["link"] == "concat");
  auto again = resolve_params_or_throw(cnn.params, params_from_json(j, "t"), "t");
  CHECK(again.canonical() == p.canonical());

  // a chosen component's own parameters type the dotted assignments
  given =
      parse_param_assignments(cnn.params, {"architecture=resnext", "architecture.cardinality=8"});
  p = resolve_params_or_throw(cnn.params, given, "t");
  CHECK(p.get_component("architecture").name == "resnext");
  CHECK(std::get<int64_t>(p.get_component("architecture").params.at("cardinality")) == 8);
}

TEST_CASE("problems inside a component are keyed by their path", "[params]") {
  const auto& cnn = methods().at("cnn");
  std::vector<ParamIssue> issues;
  resolve_params(
      cnn.params,
      parse_param_assignments(
          cnn.params, {"architecture.link=resid", "representation=vol_x", "architecture.wdth=1"}),
      issues);
  REQUIRE(issues.size() == 3);
  std::map<std::string, std::string> by_key;
  for (const auto& i : issues) by_key[i.key] = i.message;
  CHECK(by_key["architecture.link"] ==
        "architecture 'inception': parameter 'link' = 'resid' is not one of: residual, concat, "
        "none");
  CHECK_THAT(by_key["architecture.wdth"], Catch::Contains("unknown parameter 'wdth'"));
  CHECK_THAT(by_key["representation"],
             Catch::StartsWith("unknown representation 'vol_x' (registered: "));
  // a scalar where a component is declared names the registry
  issues.clear();
  resolve_params(cnn.params, {{"architecture", int64_t{3}}}, issues);
  REQUIRE(issues.size() == 1);
  CHECK(issues[0].message ==
        "parameter 'architecture' must name a registered architecture (got '3')");
}

// In a child process: the architecture registered here must not show in other
// tests' registered lists.
TEST_CASE("the cnn method refuses an architecture that cannot take the representation",
          "[params]") {
  const pid_t pid = fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    int fails = 0;
    auto expect = [&](bool ok, const char* what) {
      if (!ok) {
        std::fprintf(stderr, "failed: %s\n", what);
        ++fails;
      }
    };
    ArchitectureEntry e;
    e.name = "test_volume_only";
    e.help = "test: accepts volumes only";
    e.params = common_architecture_params();
    e.layouts = {Layout::Volume};
    e.create = [](const ArchitectureConfig&) -> std::shared_ptr<Network> { return nullptr; };
    e.origin = "test";
    expect(!architectures().try_add(e).has_value(), "registered");
    const auto& cnn = methods().at("cnn");
    expect(static_cast<bool>(cnn.check), "cnn declares check()");
    auto vol = resolve_params_or_throw(
        cnn.params, parse_param_assignments(cnn.params, {"architecture=test_volume_only"}), "t");
    expect(cnn.check(vol).empty(), "volume accepted");
    auto m3 = resolve_params_or_throw(
        cnn.params,
        parse_param_assignments(cnn.params, {"architecture=test_volume_only", "representation=m3"}),
        "t");
    const auto issues = cnn.check(m3);
    const std::string want =
        "architecture 'test_volume_only' does not accept representation 'm3' (image input)";
    expect(issues.size() == 1 && issues[0].key == "representation" && issues[0].message == want,
           "m3 refused, keyed 'representation'");
    try {
      cnn.create(m3);
      expect(false, "create() throws");
    } catch (const InputError& x) {
      expect(x.what() == want, "create() throws the same message");
    }
    std::fflush(stderr);
    _exit(fails == 0 ? 0 : 1);
  }
  int status = 0;
  REQUIRE(waitpid(pid, &status, 0) == pid);
  CHECK(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 0);
}
