#include <catch2/catch.hpp>

#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "octbench/error.h"
#include "octbench/suite.h"
#include "test_util.h"

namespace fs = std::filesystem;
using octb_test::octbench;

static fs::path write_suite(const fs::path& dir, const std::string& text) {
  auto p = dir / "s.toml";
  std::ofstream(p) << text;
  return p;
}

TEST_CASE("suite validation reports every problem with line and column", "[suites]") {
  auto d = octb_test::scratch_dir("suite-invalid");
  auto p = write_suite(d, R"(name = "bad"
colour = "red"

[datasets.b]
simulate = { marker = "C", count = 10, split = [8, 1, 1], size = 32 }

[[cells]]
dataset = "b"
architecture = ["inceptoin", "resnet_a"]
representation = "vol"
split = "4d"
architecture_params = { width = 9.0 }

[[cells]]
dataset = "nope"
)");
  try {
    octb::load_suite(p.string(), "paper");
    FAIL("no error");
  } catch (const octb::InputError& e) {
    const std::string m = e.what();
    const std::string f = p.string();
    CHECK_THAT(m, Catch::Contains(f + ":2:1: unknown key 'colour' in the suite"));
    CHECK_THAT(m, Catch::Contains(f + ":5:23: unknown marker 'C' (markers: A, B)"));
    CHECK_THAT(m, Catch::Contains(f + ":9:17: unknown architecture 'inceptoin' (registered: inception, resnet_a, resnet_b, resnext)"));
    CHECK_THAT(m, Catch::Contains(f + ":11:9: unknown label split '4d' (splits: 6d, 3d, 1d)"));
    CHECK_THAT(m, Catch::Contains(f + ":12:33: architecture 'resnet_a': parameter 'width' = 9 is out of range [0.05, 4]"));
    CHECK_THAT(m, Catch::Contains(f + ":15:11: unknown dataset 'nope' (defined: b)"));
    CHECK_THAT(m, Catch::StartsWith("6 problems in suite:"));
  }
}

TEST_CASE("a TOML syntax error names the line and column", "[suites]") {
  auto d = octb_test::scratch_dir("suite-syntax");
  auto p = write_suite(d, "name = \"x\"\n[datasets\n");
  CHECK_THROWS_WITH(octb::load_suite(p.string(), "paper"), Catch::StartsWith(p.string() + ":2:"));
}

TEST_CASE("the matrix expands over architectures, representations, splits and seeds", "[suites]") {
  auto d = octb_test::scratch_dir("suite-matrix");
  auto p = write_suite(d, R"(seeds = [1, 2]
[datasets.b]
simulate = { marker = "B", count = 10, split = [8, 1, 1], size = 32 }
[[cells]]
dataset = "b"
architecture = ["inception", "resnet_b"]
representation = ["vol", "m3"]
split = ["3d", "6d"]
architecture_params = { width = 0.25 }
)");
  auto s = octb::load_suite(p.string(), "paper");
  CHECK(s.cells.size() == 16);
  CHECK(s.cells.front().name == "b-inception-vol-3d-s1");
  auto smoke = octb::load_suite(p.string(), "smoke");
  CHECK(smoke.cells.front().train.max_epochs == 2);
  CHECK(smoke.datasets.at("b").simulate.at("count") == 60);
  CHECK_THROWS_WITH(octb::load_suite(p.string(), "huge"), Catch::Contains("unknown scale 'huge'"));
}

TEST_CASE("a failing cell is recorded and the others go on; --resume keeps finished cells", "[suites]") {
  auto d = octb_test::scratch_dir("suite-run");
  auto p = write_suite(d, R"(name = "t"
[training]
epochs = 1
[datasets.b]
simulate = { marker = "B", count = 40, split = [30, 5, 5], size = 32, seed = 4 }
[[cells]]
dataset = "b"
representation = ["vol", "md"]
architecture_params = { width = 0.25 }
[[cells]]
dataset = "b"
representation = "m1"
architecture_params = { width = 0.25 }
training = { lr = 1000.0 }
)");
  auto out = d / "run";
  auto r = octbench("--threads 2 run " + p.string() + " --out " + out.string());
  INFO(r.output);
  CHECK(r.rc == 1);  // one cell failed
  auto run = nlohmann::json::parse(octb_test::read_file(out / "run.json"));
  REQUIRE(run.at("cells").size() == 3);
  CHECK(run["cells"][0]["status"] == "ok");
  CHECK(run["cells"][1]["status"] == "ok");
  CHECK(run["cells"][2]["status"] == "failed");
  CHECK_THAT(run["cells"][2]["error"].get<std::string>(), Catch::Contains("non-finite"));
  CHECK(run.at("provenance").contains("git_sha"));
  CHECK(fs::exists(out / "table.md"));
  CHECK(fs::exists(out / "table.tex"));
  CHECK_THAT(r.output, Catch::Contains("b-inception-md-3d-s1"));

  auto again = octbench("--threads 2 run " + p.string() + " --out " + out.string() + " --resume --cells 'b-inception-[vm][od]*'");
  CHECK(again.rc == 0);
  CHECK_THAT(again.output, Catch::Contains("b-inception-vol-3d-s1: finished earlier, kept"));
  CHECK_THAT(again.output, Catch::Contains("b-inception-md-3d-s1: finished earlier, kept"));
}
