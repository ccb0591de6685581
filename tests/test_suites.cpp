#include <fmt/format.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>

#include "octbench/dataset.h"
#include "octbench/error.h"
#include "octbench/run_folder.h"
#include "octbench/run_plan.h"
#include "octbench/run_progress.h"
#include "octbench/run_results.h"
#include "octbench/suite.h"
#include "octbench/suite_run.h"
#include "test_util.h"

namespace fs = std::filesystem;
using octb_test::octbench;

static fs::path write_suite(const fs::path& dir, const std::string& text) {
  auto p = dir / "s.toml";
  std::ofstream(p) << text;
  return p;
}

// A suite with one dataset of 10 simulated marker-B volumes and the start of
// one cell on it ("[[cells]]\ndataset = \"b\"\n"); callers add the cell's keys.
static std::string one_cell_head(const std::string& name) {
  return "name = \"" + name +
         "\"\n[datasets.b]\nsimulate = { marker = \"B\", count = 10, split = [8, 1, 1], size = "
         "32 }\n[[cells]]\ndataset = \"b\"\n";
}

// A small suite: Inception (width 0.25) on two representations of 40 simulated marker-B volumes.
static std::string two_cell_suite(const std::string& name, int epochs, int seed,
                                  const std::string& representations) {
  return "name = \"" + name + "\"\n[training]\nepochs = " + std::to_string(epochs) +
         "\n[datasets.b]\nsimulate = { marker = \"B\", count = 40, split = [30, 5, 5], size = 32, "
         "seed = " +
         std::to_string(seed) + " }\n[[cells]]\ndataset = \"b\"\nrepresentation = [" +
         representations + "]\narchitecture_params = { width = 0.25 }\n";
}

TEST_CASE("a dataset source's declared ranges are enforced with line and column", "[suites]") {
  auto d = octb_test::scratch_dir("suite-source-range");
  auto p = write_suite(d, R"(name = "rg"
[datasets.b]
simulate = { marker = "B", count = -5, split = [8, 1, 1], size = 32, seed = -3 }
[[cells]]
dataset = "b"
representation = "vol"
)");
  auto r = octbench("run " + p.string() + " --out " + (d / "out").string());
  INFO(r.output);
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("s.toml:3:36: 'count' = -5 is outside [0, 16777216]") &&
                           Catch::Contains("s.toml:3:77: 'seed' = -3 is outside"));
  CHECK_FALSE(fs::exists(d / "out"));
}

TEST_CASE(
    "the demo suite's simulated task: field of view, hexapod ranges and acquisition reach the "
    "simulator, and are checked",
    "[suites]") {
  const auto quick =
      octb::load_suite(std::string(OCTB_TEST_SOURCE_DIR) + "/suites/quick.toml", "paper");
  const auto& b = quick.datasets.at("markerB").settings;
  CHECK(b.at("acquisition") == nlohmann::json::array({256, 64, 64}));  // Z, Y, X
  CHECK(b.at("lateral_fov_mm") == 6.0);
  CHECK(b.at("t_xy_mm") == 1.0);
  CHECK(b.at("t_z_mm") == 0.6);
  CHECK_FALSE(b.contains("theta_deg"));  // the paper's ±10°: not in the cache key
  REQUIRE(quick.cells.size() == 3);
  CHECK(quick.cells[0].train.schedule == "cosine");

  // written into the dataset: the field of view sets the voxel spacing
  auto d = octb_test::scratch_dir("suite-fov");
  auto small = quick.datasets.at("markerB");
  small.settings["count"] = 6;
  small.settings["split"] = {4, 1, 1};
  const auto file = octb::materialize_dataset(small, d.string());
  const auto ds = octb::Dataset::open(file);
  CHECK(ds->meta().fov_mm[2] == Approx(6.0));
  CHECK(ds->meta().spacing_mm[2] == Approx(6.0 / 32));
  const auto poses = ds->poses();
  CHECK(poses.leftCols(2).cwiseAbs().maxCoeff() <= 1.0 + 0.021);  // ± t_xy, plus repeatability
  CHECK(poses.col(2).cwiseAbs().maxCoeff() <= 0.6 + 0.021);

  // the paper's settings leave the cache key as it was
  auto p = write_suite(d, R"(name = "s"
[datasets.b]
simulate = { marker = "B", count = 10, split = [8, 1, 1], size = 32, acquisition = "128x128x512", theta_deg = 10 }
[[cells]]
dataset = "b"
)");
  const auto paper = octb::load_suite(p.string(), "paper").datasets.at("b").settings;
  CHECK_FALSE(paper.contains("acquisition"));
  CHECK_FALSE(paper.contains("theta_deg"));

  p = write_suite(d, R"(name = "s"
[datasets.b]
simulate = { marker = "B", count = 10, split = [8, 1, 1], size = 48, acquisition = "64x64", lateral_fov_mm = 0.1 }
[[cells]]
dataset = "b"
)");
  CHECK_THROWS_WITH(octb::load_suite(p.string(), "paper"),
                    Catch::Contains("s.toml:3:84: 'acquisition' '64x64' must be written XxYxZ") &&
                        Catch::Contains("'size' 48 must divide the acquisition 128x128x512") &&
                        Catch::Contains("'lateral_fov_mm' = 0.1 is outside [0.5, 50]"));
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
    CHECK_THAT(m, Catch::Contains(f + ":9:17: unknown architecture 'inceptoin' (registered: "
                                      "inception, resnet_a, resnet_b, resnext, torchscript)"));
    CHECK_THAT(m, Catch::Contains(f + ":11:9: method 'cnn': parameter 'split' = '4d' is not one "
                                      "of: 6d, 3d, 1d"));
    CHECK_THAT(
        m, Catch::Contains(
               f +
               ":12:33: architecture 'resnet_a': parameter 'width' = 9 is out of range [0.05, 4]"));
    CHECK_THAT(m, Catch::Contains(f + ":15:11: unknown dataset 'nope' (defined: b)"));
    CHECK_THAT(m, Catch::StartsWith("6 problems in suite:"));
  }
}

TEST_CASE("training.precision is validated", "[suites]") {
  auto d = octb_test::scratch_dir("suite-precision");
  auto with = [&](const std::string& precision) {
    return write_suite(d, "name = \"p\"\ntraining = { precision = \"" + precision + R"(" }
[datasets.b]
simulate = { marker = "B", count = 10, split = [8, 1, 1], size = 32 }
[[cells]]
dataset = "b"
)");
  };
  const auto bad = with("fp16");
  CHECK_THROWS_WITH(
      octb::load_suite(bad.string(), "paper"),
      Catch::Contains(bad.string() + ":2:26: 'training.precision' must be \"fp32\" or \"bf16\""));
  auto suite = octb::load_suite(with("bf16").string(), "paper");
  REQUIRE_FALSE(suite.cells.empty());
  CHECK(suite.cells.front().train.precision == "bf16");
  // the schedule alike; a cosine cell records it in its key (so its cache entry is its own)
  auto sched = [&](const std::string& v) {
    return write_suite(d, "name = \"p\"\ntraining = { schedule = \"" + v + R"(", epochs = 5 }
[datasets.b]
simulate = { marker = "B", count = 10, split = [8, 1, 1], size = 32 }
[[cells]]
dataset = "b"
)");
  };
  const auto bad_schedule = sched("onecycle");
  CHECK_THROWS_WITH(
      octb::load_suite(bad_schedule.string(), "paper"),
      Catch::Contains(bad_schedule.string() +
                      ":2:25: 'training.schedule' must be \"plateau\" or \"cosine\""));
  auto cosine = octb::load_suite(sched("cosine").string(), "paper");
  CHECK(cosine.cells.front().train.schedule == "cosine");
  CHECK(cosine.cells.front().key["training"]["schedule"] == "cosine");
}

TEST_CASE("a scale sets training and seeds over every cell's", "[suites]") {
  auto d = octb_test::scratch_dir("suite-scale-training");
  const std::string suite = R"(name = "s"
seeds = [1]
training = { lr = 1e-4 }
[datasets.b]
simulate = { marker = "B", count = 10, split = [8, 1, 1], size = 32 }
[[cells]]
dataset = "b"
training = { batch = 7 }
[scales.fast]
epochs = 12
seeds = [4, 5, 6]
training = { schedule = "cosine", lr = 3e-3, warmup_epochs = 1, ema = true, augment_gain = 0.1, augment_noise = 0.05 }
)";
  auto p = write_suite(d, suite + "[scales.other]\ntraining = { lr = -1 }\n");
  // a bad table in any scale is an error, with its line and column
  CHECK_THROWS_WITH(octb::load_suite(p.string(), "fast"),
                    Catch::Contains(p.string() + ":14:19: 'training.lr' = -1 is out of range"));
  p = write_suite(d, suite);
  auto fast = octb::load_suite(p.string(), "fast");
  REQUIRE(fast.cells.size() == 3);
  std::vector<uint64_t> seeds;
  for (const auto& c : fast.cells) {
    seeds.push_back(c.train.seed);
    CHECK(c.train.schedule == "cosine");
    CHECK(c.train.lr == 3e-3);
    CHECK(c.train.ema);
    CHECK(c.train.max_epochs == 12);
    CHECK(c.train.batch == 7);  // the cell's own, where the scale says nothing
    CHECK(c.train.augment_gain == 0.1);
    CHECK(c.train.augment_noise == 0.05);
    CHECK(c.key["training"]["augment_gain"] == 0.1);  // another augmentation is another cell
  }
  CHECK(seeds == std::vector<uint64_t>{4, 5, 6});
  auto paper = octb::load_suite(p.string(), "paper");
  REQUIRE(paper.cells.size() == 1);
  CHECK(paper.cells.front().train.lr == 1e-4);
  CHECK(paper.cells.front().train.schedule == "plateau");
  CHECK(paper.cells.front().train.augment_gain == 0);
  p = write_suite(d, suite + "[scales.other]\ntraining = { augment_gain = 1 }\n");
  CHECK_THROWS_WITH(
      octb::load_suite(p.string(), "other"),
      Catch::Contains(":14:29: 'training.augment_gain' = 1 is out of range [0, 0.99]"));
  // seeds must be integers
  p = write_suite(d, R"(name = "s"
[datasets.b]
simulate = { marker = "B", count = 10, split = [8, 1, 1], size = 32 }
[[cells]]
dataset = "b"
[scales.fast]
seeds = ["one"]
)");
  CHECK_THROWS_WITH(octb::load_suite(p.string(), "fast"),
                    Catch::Contains(":7:10: 'scales.fast.seeds' entries must be integers"));
}

TEST_CASE("lite's built-in schedule is the base under the suite's own training", "[suites]") {
  auto d = octb_test::scratch_dir("suite-lite-preset");
  const std::string head = one_cell_head("s");
  auto p = write_suite(d, head);
  const auto lite = octb::load_suite(p.string(), "lite").cells.at(0).train;
  CHECK(lite.schedule == "cosine");
  CHECK(lite.lr == 3e-3);
  CHECK(lite.ema);
  CHECK(lite.warmup_epochs == 1);
  const auto paper = octb::load_suite(p.string(), "paper").cells.at(0).train;
  CHECK(paper.schedule == "plateau");  // the published protocol stays the default at paper
  CHECK(paper.lr == 1e-4);
  CHECK_FALSE(paper.ema);
  CHECK(octb::load_suite(p.string(), "smoke").cells.at(0).train.schedule == "plateau");
  // the suite's own settings win over the preset, key by key
  p = write_suite(d, "training = { lr = 1e-3 }\n" + head + "training = { ema = false }\n");
  const auto own = octb::load_suite(p.string(), "lite").cells.at(0).train;
  CHECK(own.lr == 1e-3);
  CHECK_FALSE(own.ema);
  CHECK(own.schedule == "cosine");
  // and so does the suite's [scales.lite.training]
  p = write_suite(d, head + "[scales.lite]\ntraining = { schedule = \"plateau\" }\n");
  CHECK(octb::load_suite(p.string(), "lite").cells.at(0).train.schedule == "plateau");
  // every paper suite runs three seeds at lite, one at paper scale
  for (const char* name : {"architectures", "baseline", "label_split", "links", "markers",
                           "occlusion", "representations"}) {
    const std::string path = std::string(OCTB_TEST_SOURCE_DIR) + "/suites/paper/" + name + ".toml";
    INFO(path);
    std::set<uint64_t> at_lite, at_paper;
    for (const auto& c : octb::load_suite(path, "lite").cells) at_lite.insert(c.train.seed);
    for (const auto& c : octb::load_suite(path, "paper").cells) at_paper.insert(c.train.seed);
    CHECK(at_lite == std::set<uint64_t>{1, 2, 3});
    CHECK(at_paper == std::set<uint64_t>{1});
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
  CHECK(smoke.datasets.at("b").settings.at("count") == 60);
  CHECK_THROWS_WITH(octb::load_suite(p.string(), "huge"), Catch::Contains("unknown scale 'huge'"));
}

TEST_CASE("a failing cell is recorded and the others go on, --resume keeps finished cells",
          "[suites]") {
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

  auto again = octbench("--threads 2 run " + p.string() + " --out " + out.string() +
                        " --resume --cells 'b-inception-[vm][od]*'");
  CHECK(again.rc == 0);
  CHECK_THAT(again.output, Catch::Contains("b-inception-vol-3d-s1: finished earlier, kept"));
  CHECK_THAT(again.output, Catch::Contains("b-inception-md-3d-s1: finished earlier, kept"));
  // a kept cell keeps the seconds it took when it ran, not the moment of reading it back
  auto kept = nlohmann::json::parse(octb_test::read_file(out / "run.json"));
  CHECK(kept["cells"][0]["skipped"] == true);
  CHECK(kept["cells"][0]["seconds"].get<double>() == run["cells"][0]["seconds"].get<double>());
  CHECK(kept["cells"][0]["seconds"].get<double>() > 0.1);
  // --cells that match nothing: exit 2, naming the suite's cells and writing nothing
  auto none = octbench("--threads 2 run " + p.string() + " --out " + (d / "none").string() +
                       " --cells 'b-resnet*'");
  CHECK(none.rc == 2);
  CHECK_THAT(none.output, Catch::Contains("matches --cells 'b-resnet*'; its 3 cells: "
                                          "b-inception-vol-3d-s1, b-inception-md-3d-s1"));
  CHECK_FALSE(fs::exists(d / "none"));
}

TEST_CASE("a crash in a cell names it, records it as failed, keeps the cells before it",
          "[suites]") {
  auto d = octb_test::scratch_dir("suite-crash");
  auto p = write_suite(d, two_cell_suite("c", 1, 4, "\"md\", \"m1\""));
  const auto out = d / "run";
  // OCTBENCH_INJECT_CRASH raises SIGSEGV where the cell would start training
  auto r = octb_test::run("env -u OCTBENCH_PLUGIN_PATH OCTBENCH_INJECT_CRASH='*-m1-*' " +
                          std::string(OCTB_BINARY) + " --threads 1 run " + p.string() + " --out " +
                          out.string());
  INFO(r.output);
  CHECK(r.rc == 128 + 11);  // the process still dies of the signal
  CHECK_THAT(r.output, Catch::Contains("octbench: crashed with signal 11 (SIGSEGV, invalid memory "
                                       "access) in cell b-inception-m1-3d-s1 of suite c"));
  CHECK_THAT(r.output, Catch::Contains("s.toml --out " + out.string() + " --resume` goes on"));
  CHECK_THAT(r.output, Catch::Contains("octbench: backtrace"));
  CHECK_THAT(r.output, Catch::Contains("liboctbench.so(+0x"));
  // the first cell's results are on disk, in run.json too
  CHECK(fs::exists(out / "cells" / "b-inception-md-3d-s1" / "metrics.json"));
  auto partial = nlohmann::json::parse(octb_test::read_file(out / "run.json"));
  REQUIRE(partial["cells"].size() == 1);
  CHECK(partial["cells"][0]["status"] == "ok");
  // the crashed cell is failed, with the signal, for status and --retry-failed
  const auto failed = nlohmann::json::parse(
      octb_test::read_file(out / "cells" / "b-inception-m1-3d-s1" / "failed.json"));
  CHECK_THAT(failed["error"].get<std::string>(),
             Catch::StartsWith("crashed with signal 11 (SIGSEGV"));
  CHECK(failed["task"].contains("pid"));
  auto st = octbench("status " + out.string());
  CHECK(st.rc == 1);
  CHECK_THAT(st.output, Catch::Contains("1 done, 0 running, 1 failed"));
  CHECK_THAT(st.output, Catch::Contains("crashed with signal 11"));
  // --resume keeps the first cell and runs the crashed one
  auto resumed = octbench("--threads 1 run " + p.string() + " --out " + out.string() + " --resume");
  INFO(resumed.output);
  CHECK(resumed.rc == 0);
  CHECK_THAT(resumed.output, Catch::Contains("b-inception-md-3d-s1: finished earlier, kept"));
  CHECK_FALSE(fs::exists(out / "cells" / "b-inception-m1-3d-s1" / "failed.json"));
  CHECK(octbench("status " + out.string()).rc == 0);
}

TEST_CASE(
    "run --jobs: cells in processes of their own give a 1-thread run's numbers, a crash "
    "fails one cell only",
    "[suites]") {
  auto d = octb_test::scratch_dir("suite-jobs");
  auto p = write_suite(d, two_cell_suite("j", 1, 4, "\"md\", \"m1\", \"vol\""));
  auto seq =
      octbench("--threads 1 run " + p.string() + " --no-cache --out " + (d / "seq").string());
  REQUIRE(seq.rc == 0);
  const auto out = d / "jobs";
  auto r = octb_test::run("env -u OCTBENCH_PLUGIN_PATH OCTBENCH_INJECT_CRASH='*-m1-*' " +
                          std::string(OCTB_BINARY) + " --threads 2 run " + p.string() +
                          " --no-cache --jobs 2 --out " + out.string());
  INFO(r.output);
  CHECK(r.rc == 1);  // one cell failed; the others ran
  CHECK_THAT(r.output, Catch::Contains("2 at a time, 1 thread each"));
  CHECK_THAT(r.output, Catch::Contains("[2/3] b-inception-m1-3d-s1: FAILED after"));
  CHECK_THAT(r.output, Catch::Contains("crashed with signal 11 (SIGSEGV"));
  CHECK_THAT(r.output, Catch::Contains("[3/3] b-inception-vol-3d-s1: position MAE"));
  CHECK_THAT(r.output, Catch::Contains("3 cells: 2 done, 1 failed"));
  CHECK_THAT(r.output, Catch::Contains("--jobs 2 --resume"));
  for (const char* c : {"b-inception-md-3d-s1", "b-inception-m1-3d-s1", "b-inception-vol-3d-s1"})
    CHECK(fs::exists(out / "logs" / (std::string(c) + ".log")));
  CHECK_THAT(octb_test::read_file(out / "logs" / "b-inception-m1-3d-s1.log"),
             Catch::Contains("octbench: backtrace"));
  auto metrics_of = [](const fs::path& run) {
    std::map<std::string, nlohmann::json> m;
    const auto j = nlohmann::json::parse(octb_test::read_file(run / "run.json"));
    for (const auto& c : j["cells"]) m[c["name"].get<std::string>()] = c;
    return m;
  };
  auto want = metrics_of(d / "seq");
  auto got = metrics_of(out);
  REQUIRE(got.size() == 3);
  CHECK(got["b-inception-m1-3d-s1"]["status"] == "failed");
  for (const char* c : {"b-inception-md-3d-s1", "b-inception-vol-3d-s1"}) {
    CHECK(got[c]["status"] == "ok");
    CHECK(got[c]["metrics"] == want[c]["metrics"]);  // bit for bit
  }
  // --resume keeps the two and runs the crashed one, to the 1-thread run's numbers
  auto again = octbench("--threads 2 run " + p.string() + " --no-cache --jobs 2 --resume --out " +
                        out.string());
  INFO(again.output);
  CHECK(again.rc == 0);
  CHECK_THAT(again.output, Catch::Contains("[1/3] b-inception-md-3d-s1: finished earlier, kept"));
  got = metrics_of(out);
  for (const auto& [name, cell] : want) CHECK(got[name]["metrics"] == cell["metrics"]);
  // refused with the options it cannot go with
  auto bad = octbench("run " + p.string() + " --jobs 2 --gather --out " + out.string());
  CHECK(bad.rc == 2);
  CHECK_THAT(bad.output, Catch::Contains("--jobs runs each cell in a process of its own; it does "
                                         "not go with --gather"));
}

TEST_CASE("the cell cache: a second run trains nothing, a changed setting trains, status counts",
          "[suites][cache]") {
  auto d = octb_test::scratch_dir("suite-cache");
  auto p = write_suite(d, two_cell_suite("cc", 1, 4, "\"md\", \"vol\""));
  const std::string run = "--threads 1 run " + p.string() + " --cache " + (d / "cache").string();
  auto first = octbench(run + " --out " + (d / "first").string());
  INFO(first.output);
  REQUIRE(first.rc == 0);
  CHECK_THAT(first.output, !Catch::Contains("in the cell cache"));
  auto ls = octbench("cache ls --cache " + (d / "cache").string());
  CHECK_THAT(ls.output, Catch::Contains("2 cells") && Catch::Contains("b-inception-md-3d-s1"));

  auto second = octbench(run + " --out " + (d / "second").string());
  INFO(second.output);
  REQUIRE(second.rc == 0);
  CHECK_THAT(second.output,
             Catch::Contains("b-inception-md-3d-s1: in the cell cache, not trained") &&
                 Catch::Contains("b-inception-vol-3d-s1: in the cell cache") &&
                 Catch::Contains("2 from the cell cache"));
  CHECK(fs::exists(d / "second" / "cells" / "b-inception-md-3d-s1" / "cached.json"));
  // report.html says where a cached cell came from instead of the 0 s it took here
  const auto html = octb_test::read_file(d / "second" / "report.html");
  CHECK_THAT(html, Catch::Contains("°, from the cell cache</p>"));
  CHECK_THAT(octb_test::read_file(d / "first" / "report.html"),
             !Catch::Contains("from the cell cache"));
  CHECK(octb_test::read_file(d / "first" / "table.txt") ==
        octb_test::read_file(d / "second" / "table.txt"));
  auto a = nlohmann::json::parse(octb_test::read_file(d / "first" / "run.json"));
  auto b = nlohmann::json::parse(octb_test::read_file(d / "second" / "run.json"));
  CHECK(a["cells"][0]["metrics"] == b["cells"][0]["metrics"]);
  CHECK(b["cells"][0].contains("cached_from"));
  // resumed, the cached cells are kept and still say where they came from
  auto resumed = octbench(run + " --out " + (d / "second").string() + " --resume");
  CHECK(resumed.rc == 0);
  auto c = nlohmann::json::parse(octb_test::read_file(d / "second" / "run.json"));
  CHECK(c["cells"][0]["skipped"] == true);
  CHECK(c["cells"][0]["cached_from"] == b["cells"][0]["cached_from"]);
  CHECK_THAT(octb_test::read_file(d / "second" / "report.html"),
             Catch::Contains("°, from the cell cache</p>"));
  {  // with --jobs each cell's process restores it; the run.json the parent gathers says
     // so, and a restored cell took no training time in this run
    auto jobs = octbench(run + " --jobs 2 --out " + (d / "jobs").string());
    INFO(jobs.output);
    REQUIRE(jobs.rc == 0);
    auto j = nlohmann::json::parse(octb_test::read_file(d / "jobs" / "run.json"));
    for (const auto& cell : j["cells"]) {
      CHECK(cell.value("cached_from", "") != "");
      CHECK(cell["seconds"].get<double>() == 0.0);
    }
  }
  // without the earlier run.json, the cell's cached.json says it
  fs::remove(d / "second" / "run.json");
  CHECK(octbench(run + " --out " + (d / "second").string() + " --resume").rc == 0);
  auto e = nlohmann::json::parse(octb_test::read_file(d / "second" / "run.json"));
  CHECK(e["cells"][0]["cached_from"] == b["cells"][0]["cached_from"]);

  // another seed of the dataset is other content: a new key, trained
  fs::create_directories(d / "other");
  auto p2 = write_suite(d / "other", two_cell_suite("cc", 1, 5, "\"md\""));
  auto third = octbench("--threads 1 run " + p2.string() + " --cache " + (d / "cache").string() +
                        " --out " + (d / "third").string());
  CHECK(third.rc == 0);
  CHECK_THAT(third.output, !Catch::Contains("in the cell cache"));
  // and another thread count is another key
  auto fourth =
      octbench("--threads 2 run " + p.string() + " --cells b-inception-md-3d-s1 --cache " +
               (d / "cache").string() + " --out " + (d / "fourth").string());
  CHECK_THAT(fourth.output, !Catch::Contains("in the cell cache"));

  auto st = octbench("status " + (d / "first").string());
  CHECK(st.rc == 0);
  CHECK_THAT(st.output, Catch::Contains("2 cells: 2 done, 0 running, 0 failed, 0 pending"));
  auto st4 = octbench("status " + (d / "fourth").string());
  CHECK(st4.rc == 1);  // the vol cell was not run there
  CHECK_THAT(st4.output, Catch::Contains("1 done, 0 running, 0 failed, 1 pending"));

  auto gc = octbench("cache gc --cache " + (d / "cache").string() + " --max-size 1K");
  CHECK(gc.rc == 0);
  CHECK_THAT(gc.output, Catch::Contains("freed 4 cells"));
  CHECK_THAT(octbench("cache ls --cache " + (d / "cache").string()).output,
             Catch::Contains("0 cells"));
}

TEST_CASE("status shows a cell that is starting (locked, no task.json yet)", "[suites][slurm]") {
  auto d = octb_test::scratch_dir("status-starting");
  octb::RunPlan plan;
  plan.suite = "x";
  plan.suite_file = (d / "s.toml").string();
  plan.scale = "smoke";
  plan.cells = {"a", "b"};
  octb::write_run_plan(d.string(), plan);
  octb::CellLock lock((d / "cells" / "a").string());
  REQUIRE(lock.try_lock());
  auto st = octbench("status " + d.string());
  INFO(st.output);
  CHECK(st.rc == 1);
  CHECK_THAT(st.output, Catch::Contains("0 done, 1 running, 0 failed, 1 pending") &&
                            Catch::Contains("starting"));
}

TEST_CASE("submit --dry-run prints the array and merge scripts and writes nothing",
          "[suites][slurm]") {
  auto d = octb_test::scratch_dir("submit-dry");
  auto p = write_suite(d, two_cell_suite("dry", 1, 4, "\"md\", \"vol\""));
  const fs::path out = d / "run";
  auto r =
      octbench("--threads 1 submit " + p.string() + " --slurm --scale smoke --out " + out.string() +
               " --partition gpu --gres gpu:1 --time 4:00:00 --cpus-per-task 3 --mem 8G "
               "--array-parallelism 1 --sbatch-arg=--account=lab --cells-per-task 2 --dry-run");
  INFO(r.output);
  REQUIRE(r.rc == 0);
  for (const char* want :
       {"#SBATCH --partition=gpu", "#SBATCH --gres=gpu:1", "#SBATCH --time=4:00:00",
        "#SBATCH --cpus-per-task=3", "#SBATCH --mem=8G", "#SBATCH --account=lab",
        "#SBATCH --requeue", "#SBATCH --signal=B:USR1@120", "--resume --cells-only",
        "scontrol requeue", "--gather", "--array=0-0%1",
        "b-inception-md-3d-s1,b-inception-vol-3d-s1", "--dependency=afterany:<array job id>"})
    CHECK_THAT(r.output, Catch::Contains(want));
  CHECK_FALSE(fs::exists(out));  // nothing written

  auto no_flag = octbench("submit " + p.string() + " --out " + out.string());
  CHECK(no_flag.rc == 2);
  CHECK_THAT(no_flag.output, Catch::Contains("submit needs --slurm"));
  auto no_plan = octbench("submit --retry-failed " + d.string());
  CHECK(no_plan.rc == 2);
  CHECK_THAT(no_plan.output, Catch::Contains("plan.json' is missing"));
  auto st = octbench("status " + d.string());
  CHECK(st.rc == 2);
}

TEST_CASE("a suite killed mid-cell resumes to the same numbers as an uninterrupted run",
          "[suites]") {
  auto d = octb_test::scratch_dir("suite-kill");
  auto p = write_suite(d, two_cell_suite("k", 4, 5, "\"md\", \"vol\""));
  auto straight = octbench("--threads 1 run " + p.string() + " --out " + (d / "straight").string());
  REQUIRE(straight.rc == 0);
  // kill -9 once the second cell has written its first checkpoint
  const fs::path killed = d / "killed";
  const std::string second =
      (killed / "cells" / "b-inception-vol-3d-s1" / "checkpoint-0.pt").string();
  auto r = octb_test::run("env -u OCTBENCH_PLUGIN_PATH " + std::string(OCTB_BINARY) +
                          " --threads 1 run " + p.string() + " --out " + killed.string() +
                          " > /dev/null & pid=$!; for i in $(seq 1 600); do [ -f " + second +
                          " ] && break; sleep 0.1; done; kill -9 $pid; wait $pid; echo killed");
  REQUIRE_THAT(r.output, Catch::Contains("killed"));
  REQUIRE(fs::exists(second));
  auto partial = nlohmann::json::parse(octb_test::read_file(killed / "run.json"));
  REQUIRE(partial["cells"].size() == 1);  // the first cell's results survived the kill
  auto resumed =
      octbench("--threads 1 run " + p.string() + " --out " + killed.string() + " --resume");
  INFO(resumed.output);
  REQUIRE(resumed.rc == 0);
  CHECK_THAT(resumed.output, Catch::Contains("b-inception-md-3d-s1: finished earlier, kept"));
  auto a = nlohmann::json::parse(octb_test::read_file(d / "straight" / "run.json"));
  auto b = nlohmann::json::parse(octb_test::read_file(killed / "run.json"));
  REQUIRE(a["cells"].size() == 2);
  REQUIRE(b["cells"].size() == 2);
  for (size_t i = 0; i < 2; ++i) {
    CHECK(a["cells"][i]["name"] == b["cells"][i]["name"]);
    CHECK(a["cells"][i]["metrics"]["position"]["mae"]["mean"].get<double>() ==
          b["cells"][i]["metrics"]["position"]["mae"]["mean"].get<double>());
    CHECK(a["cells"][i]["metrics"]["orientation"]["mae"]["mean"].get<double>() ==
          b["cells"][i]["metrics"]["orientation"]["mae"]["mean"].get<double>());
  }
}

// A hand-made run.json: one configuration with three seeds of position MAE.
static void write_run(const fs::path& dir, const std::vector<double>& pos_mae,
                      const std::string& suite = "t", int first_seed = 1) {
  nlohmann::json run{{"schema_version", 1},
                     {"suite", suite},
                     {"scale", "smoke"},
                     {"cells", nlohmann::json::array()}};
  int seed = first_seed;
  for (double m : pos_mae) {
    nlohmann::json metrics;
    for (const char* part : {"position", "orientation"})
      for (const char* k : {"mae", "rmae", "acc"})
        metrics[part][k] = {
            {"mean", std::string(part) == "position" && std::string(k) == "mae" ? m : 0.5},
            {"std", 1.0}};
    metrics["nmse"] = 0.01;
    run["cells"].push_back({{"name", "b-inception-vol-3d-s" + std::to_string(seed++)},
                            {"key",
                             {{"dataset", "b"},
                              {"architecture", "inception"},
                              {"representation", "vol"},
                              {"split", "3d"}}},
                            {"status", "ok"},
                            {"metrics", metrics}});
  }
  fs::create_directories(dir);
  std::ofstream(dir / "run.json") << run.dump();
}

TEST_CASE("compare flags a planted regression and not seed noise", "[suites]") {
  auto d = octb_test::scratch_dir("compare");
  write_run(d / "base", {100, 104, 96});
  write_run(d / "noise", {103, 99, 105});
  write_run(d / "worse", {150, 154, 146});
  auto same = octbench("compare " + (d / "base").string() + " " + (d / "noise").string());
  CHECK(same.rc == 0);
  CHECK_THAT(same.output, Catch::Contains("same within noise"));
  auto bad = octbench("compare " + (d / "base").string() + " " + (d / "worse").string());
  CHECK(bad.rc == 1);
  CHECK_THAT(bad.output, Catch::Contains("REGRESSION"));
  CHECK_THAT(bad.output, Catch::Contains("1 regression"));
}

TEST_CASE("merge combines shards and refuses overlapping ones", "[suites]") {
  auto d = octb_test::scratch_dir("merge");
  write_run(d / "s1", {100}, "t", 1);
  write_run(d / "s2", {104, 96}, "t", 2);
  auto r = octbench("merge " + (d / "s1").string() + " " + (d / "s2").string() + " --out " +
                    (d / "m").string());
  REQUIRE(r.rc == 0);
  auto m = nlohmann::json::parse(octb_test::read_file(d / "m" / "run.json"));
  CHECK(m["cells"].size() == 3);
  CHECK(m["groups"][0]["position"]["mae"]["mean"].get<double>() == Approx(100.0));
  CHECK(m["groups"][0]["position"]["mae"]["n"] == 3);
  auto twice = octbench("merge " + (d / "s1").string() + " " + (d / "s1").string() + " --out " +
                        (d / "m2").string());
  CHECK(twice.rc == 2);
  CHECK_THAT(twice.output, Catch::Contains("is in both"));
}

TEST_CASE("shards merged equal a single run", "[suites]") {
  auto d = octb_test::scratch_dir("suite-shards");
  auto p = write_suite(d, two_cell_suite("sh", 1, 4, "\"vol\", \"md\""));
  // the runs in this process (octbench/suite_run.h); the merge through the command line
  const octb::Suite suite = octb::load_suite(p.string(), "paper");
  auto run = [&](const fs::path& out, const std::string& shard) {
    octb::RunRequest r;
    r.suite = &suite;
    r.suite_file = p.string();
    r.out = out.string();
    r.shard = shard;
    r.cache = "off";
    r.dataset_cache = (d / "datasets").string();
    octb::RunSink quiet;
    return octb::run_suite(r, quiet).failed;
  };
  REQUIRE(run(d / "all", "") == 0);
  REQUIRE(run(d / "s1", "1/2") == 0);
  REQUIRE(run(d / "s2", "2/2") == 0);
  REQUIRE(octbench("merge " + (d / "s1").string() + " " + (d / "s2").string() + " --out " +
                   (d / "m").string())
              .rc == 0);
  auto all = nlohmann::json::parse(octb_test::read_file(d / "all" / "run.json"));
  auto merged = nlohmann::json::parse(octb_test::read_file(d / "m" / "run.json"));
  REQUIRE(merged["cells"].size() == 2);
  std::map<std::string, std::string> a, m;
  for (const auto& c : all["cells"]) a[c["name"]] = c["metrics"].dump();
  for (const auto& c : merged["cells"]) m[c["name"]] = c["metrics"].dump();
  CHECK(a == m);
}

// [example]: it loads the DenseNet3D plugin that the example_plugin fixture builds
TEST_CASE("the real needle suite runs at smoke scale with its published results table",
          "[suites][real][example]") {
  const std::string src = octb_test::shared_dir() + "/data/oct-needle-laves2020/volumes";
  if (!fs::is_directory(src)) {
    WARN("the needle data is not at " + src);
    return;
  }
  auto d = octb_test::scratch_dir("suite-needle");
  const std::string suite = std::string(OCTB_TEST_SOURCE_DIR) + "/suites/real/needle.toml";
  // the suite names the plugin under build/; this build's is given (of the same file name)
  const std::string plugin = std::string(" --plugin ") + OCTB_DENSENET3D_SO;
  auto r = octb_test::run("cd " + d.string() + " && env -u OCTBENCH_PLUGIN_PATH " + OCTB_BINARY +
                          " --threads 2" + plugin + " run " + suite +
                          " --scale smoke --jobs 1 --dataset-dir needle=" + src + " --out run");
  INFO(r.output);
  REQUIRE(r.rc == 0);
  auto run = nlohmann::json::parse(octb_test::read_file(d / "run" / "run.json"));
  // DenseNet3D plain and Gaussian over 3 seeds and as two ensembles, MC dropout on 1, and 6
  // cells of one seed
  REQUIRE(run["cells"].size() == 15);
  int uncertain = 0;
  for (const auto& c : run["cells"]) {
    REQUIRE(c["status"] == "ok");
    REQUIRE(c["metrics"]["label_max"] == nlohmann::json({1, 1, 0.6, 6, 6, 8}));
    if (c["metrics"].contains("uncertainty")) {
      ++uncertain;
      CHECK(c["metrics"]["uncertainty"]["calibration_volumes"] == 12);
      CHECK(std::isfinite(c["metrics"]["uncertainty"]["nll_aux"].get<double>()));
      CHECK_THAT(c["name"].get<std::string>(), Catch::Contains("-gaussian-") ||
                                                   Catch::Contains("-mc_dropout-s1") ||
                                                   Catch::Contains("-ensemble"));
    }
  }
  CHECK(uncertain == 6);
  CHECK_THAT(octb_test::read_file(d / "run" / "report.html"), Catch::Contains("calibration:"));
  // run.json records the dataset's split and points at the file list of a cell
  const auto& rec = run.at("datasets").at("needle");
  CHECK(rec.at("volumes") == 60);
  CHECK(rec.at("split") == nlohmann::json{{"train", 36}, {"val", 12}, {"test", 12}});
  CHECK(rec.at("source").at("files") == 60);
  const auto files =
      octb_test::read_file(d / "run" / rec.at("files").at("file").get<std::string>());
  CHECK(files.rfind("index,split,source_file\n", 0) == 0);
  CHECK(octb_test::csv_rows(files).size() == 60);
  CHECK(rec.at("files").at("names_recorded") == true);
  const std::string table = octb_test::read_file(d / "run" / "table.txt");
  CHECK_THAT(table, Catch::Contains("published results to compare with"));
  CHECK_THAT(table, Catch::Contains("0.002120") && Catch::Contains("0.001341"));  // six rows
  CHECK_THAT(table,
             Catch::Contains("Laves et al., 2D DenseNet-201 (pretrained), results_levi/oct"));
  CHECK_THAT(table, Catch::Contains("UCE ×100 σ-scaled") && Catch::Contains("-5.046") &&
                        Catch::Contains("uncertainty=gaussian"));
  // the auxiliary recalibration: each uncertain cell's figures, and the published ones
  CHECK_THAT(table, Catch::Contains("NLL aux") && Catch::Contains("-5.613"));
  CHECK_THAT(table, Catch::Contains("Needle tip, 6D pose: 3D CNNs vs feature registration"));
  // the import was cached under the working directory and is reused
  auto again = octb_test::run("cd " + d.string() + " && env -u OCTBENCH_PLUGIN_PATH " +
                              OCTB_BINARY + " --threads 2" + plugin + " run " + suite +
                              " --scale smoke --dataset-dir needle=" + src +
                              " --out run2 --cells 'needle-zhang*'");
  REQUIRE(again.rc == 0);
  CHECK_THAT(again.output, !Catch::Contains("importing dataset"));
}

TEST_CASE("a component is one resolved tree however the suite spells it", "[suites][params]") {
  auto d = octb_test::scratch_dir("suite-components");
  const std::string head = one_cell_head("c");
  std::ofstream(d / "a.toml") << head
                              << "architecture = \"inception\"\narchitecture_params = { link = "
                                 "\"concat\", width = 0.25 }\n";
  std::ofstream(d / "b.toml") << head
                              << "architecture = { name = \"inception\", link = \"concat\", "
                                 "width = 0.25 }\n";
  auto a = octb::load_suite((d / "a.toml").string(), "paper");
  auto b = octb::load_suite((d / "b.toml").string(), "paper");
  REQUIRE(a.cells.size() == 1);
  REQUIRE(b.cells.size() == 1);
  CHECK(a.cells[0].name == "b-inception_link=concat_-vol-3d-s1");
  CHECK(a.cells[0].name == b.cells[0].name);
  CHECK(a.cells[0].key == b.cells[0].key);
  const auto& key = a.cells[0].key;
  CHECK(key["architecture"] == "inception");
  CHECK(key["representation"] == "vol");
  CHECK(key["params"]["architecture"]["params"]["link"] == "concat");
  CHECK(key["params"]["architecture"]["params"]["width"] == 0.25);
  CHECK(key["params"]["representation"]["params"]["size"] == 32);  // the dataset's size
  CHECK(octb::key_value(key, "architecture.link") == "concat");
  CHECK(octb::key_value(key, "architecture_params.link") == "concat");  // the schema-1 spelling
  CHECK(octb::key_value(key, "architecture.width") == "0.25");
  CHECK(octb::key_value(key, "split") == "3d");
  CHECK(octb::key_value(key, "architecture.nope").empty());

  // a schema-1 key (parameters as text) upgrades to the same tree
  nlohmann::json v1{{"dataset", "b"},
                    {"method", "cnn"},
                    {"architecture", "inception"},
                    {"architecture_params", "link=concat,width=0.25"},
                    {"representation", "vol"},
                    {"representation_params", "size=32"},
                    {"split", "3d"},
                    {"training", key["training"]}};
  CHECK(octb::upgrade_cell_key(v1) == key);

  // a problem inside an inline component table is reported at its value
  std::ofstream(d / "e.toml") << head
                              << "architecture = [\"resnet_b\", { name = \"inception\", link = "
                                 "\"resid\" }]\n";
  CHECK_THROWS_WITH(
      octb::load_suite((d / "e.toml").string(), "paper"),
      Catch::Contains((d / "e.toml").string() +
                      ":6:58: architecture 'inception': parameter 'link' = 'resid' is "
                      "not one of: residual, concat, none"));
}

TEST_CASE("file is a registered dataset source, file = PATH is its short form", "[suites]") {
  auto d = octb_test::scratch_dir("suite-file-source");
  const auto data = octb_test::small_dataset("resume", 72, "48,12,12", 2);
  std::ofstream(d / "s.toml") << "name = \"f\"\n[datasets.a]\nfile = \"" << data
                              << "\"\n[datasets.b]\nfile = { path = \"" << data
                              << "\" }\n[datasets.c]\nfile = { path = \"missing.h5\" }\n"
                                 "[[cells]]\ndataset = [\"a\", \"b\"]\n";
  try {
    octb::load_suite((d / "s.toml").string(), "paper");
    FAIL("no error");
  } catch (const octb::InputError& e) {
    CHECK_THAT(e.what(), Catch::Contains((d / "s.toml").string() + ":7:17: dataset file '" +
                                         (d / "missing.h5").string() + "' does not exist"));
    CHECK_THAT(e.what(), Catch::StartsWith("1 problem in suite:"));
  }
  std::ofstream(d / "s.toml") << "name = \"f\"\n[datasets.a]\nfile = \"" << data
                              << "\"\n[datasets.b]\nfile = { path = \"" << data
                              << "\" }\n[[cells]]\ndataset = [\"a\", \"b\"]\n";
  auto s = octb::load_suite((d / "s.toml").string(), "paper");
  for (const char* n : {"a", "b"}) {
    CHECK(s.datasets.at(n).source == "file");
    CHECK(octb::materialize_dataset(s.datasets.at(n), (d / "cache").string()) == data);
  }
  CHECK_FALSE(fs::exists(d / "cache"));  // nothing written: the file is used where it is
  REQUIRE(s.cells.size() == 2);
  CHECK(s.cells[0].key["params"]["representation"]["params"]["size"] == 32);
}

TEST_CASE("a suite in a log prints a progress line between epochs when one is due (--log-every)",
          "[suites][cli]") {
  auto d = octb_test::scratch_dir("suite-log-every");
  auto p = write_suite(d, one_cell_head("t") +
                              "representation = \"md\"\narchitecture_params = { width = 0.25 }\n"
                              "training = { epochs = 3 }\nsplit = \"6d\"\n");
  // Every chance: each epoch gets its line (test output is a pipe, not a terminal).
  auto r =
      octbench("--threads 1 --log-every 0 run " + p.string() + " --out " + (d / "every").string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  for (int e = 1; e <= 3; ++e)
    CHECK_THAT(r.output, Catch::Contains(fmt::format("    network 0 (pose) epoch {} of at most 3: "
                                                     "train ",
                                                     e)));
  // inside the epoch too, indented under the cell as the other lines are
  CHECK_THAT(r.output, Catch::Contains("\n    network 0 epoch 1: batch 1/1"));
  // The default, 30 s: a run this short prints none.
  auto q = octbench("--threads 1 run " + p.string() + " --out " + (d / "default").string());
  CHECK(q.rc == 0);
  CHECK_THAT(q.output, !Catch::Contains("of at most 3"));
  CHECK_THAT(q.output, !Catch::Contains("batch 1/1"));
  auto bad = octbench("--log-every -1 run " + p.string() + " --out " + (d / "bad").string());
  CHECK(bad.rc == 2);
  CHECK_THAT(bad.output, Catch::Contains("--log-every"));
  CHECK_FALSE(fs::exists(d / "bad"));
}

TEST_CASE("status estimates the training left from the epoch times measured in the run",
          "[suites][cli]") {
  auto d = octb_test::scratch_dir("status-time-left");
  auto p = write_suite(d, one_cell_head("t") +
                              "representation = \"vol\"\ntraining = { epochs = 3, schedule = "
                              "\"cosine\" }\nseeds = [1, 2]\n[[cells]]\ndataset = \"b\"\n"
                              "representation = \"md\"\ntraining = { epochs = 3, schedule = "
                              "\"cosine\" }\n");
  const auto suite = octb::load_suite(p.string(), "paper");
  REQUIRE(suite.cells.size() == 3);
  const auto out = d / "run";
  { octb::RunFolder folder(out.string(), octb::run_identity(suite, "paper")); }
  octb::write_run_plan(out.string(), octb::make_run_plan(suite, p.string(), "paper", {}));
  auto cell = [&](size_t i, const std::string& curves, bool done) {
    const auto c = out / "cells" / suite.cells[i].name;
    fs::create_directories(c);
    std::ofstream(c / "curves.csv") << "network,epoch,train_loss,val_loss,lr,seconds,rss_mib\n"
                                    << curves;
    if (done) std::ofstream(c / "metrics.json") << R"({"status": "ok"})";
  };
  // vol, seed 1: done; 6 epochs of 10 s, and one of 100 s (a pause) the median ignores
  cell(0,
       "0,1,1,1,1,10,1\n0,2,1,1,1,10,1\n0,3,1,1,1,100,1\n1,1,1,1,1,10,1\n1,2,1,1,1,10,1\n"
       "1,3,1,1,1,10,1\n",
       true);
  // vol, seed 2: 2 of its 6 epochs done (12 s each); md: nothing yet
  cell(1, "0,1,1,1,1,12,1\n0,2,1,1,1,12,1\n", false);
  std::vector<octb::CellState> states;
  for (const auto& c : suite.cells) states.push_back(octb::cell_state(out.string(), c.name));
  CHECK(states[0].status == octb::CellStatus::done);
  std::vector<std::string> names;
  for (const auto& c : suite.cells) names.push_back(c.name);
  const auto t =
      octb::estimate_time_left(suite, states, octb::read_run_progress(out.string(), names));
  CHECK(t.cells == 2);
  CHECK(t.epochs == 4 + 6);
  CHECK(t.guessed_cells == 1);  // md has no epoch of its own: the run's median
  CHECK_FALSE(t.at_most);       // cosine: exactly its epochs
  CHECK(t.seconds == Approx(4 * 10.0 + 6 * 10.0));
  const auto pr = octb::read_cell_progress((out / "cells" / suite.cells[1].name).string());
  CHECK(pr.epochs() == 2);
  CHECK(pr.network == 0);
  CHECK(pr.epoch == 2);
  auto r = octbench("status " + out.string());
  INFO(r.output);
  CHECK(r.rc == 1);  // not all done
  CHECK_THAT(r.output, Catch::Contains("training left: about 2 min (10 epochs in 2 cells, at the "
                                       "median epoch time of their configuration here; 1 at the "
                                       "whole run's median epoch"));
  CHECK_THAT(r.output, Catch::Contains("checkpointed, resumes") ||
                           Catch::Contains("network 0, epoch 2 done"));
  auto j = nlohmann::json::parse(octbench("status --json " + out.string()).output);
  CHECK(j["time_left"]["epochs"] == 10);
  CHECK(j["time_left"]["seconds"].get<double>() == Approx(100));
  CHECK(j["cells"][1]["progress"]["epochs"] == 2);
  CHECK(j["time_left"]["wall_seconds"].is_null());  // nothing runs now
  {  // two cells running side by side (run --jobs 2, or two array tasks) share the rest
    octb::CellLock l1((out / "cells" / suite.cells[1].name).string()),
        l2((out / "cells" / suite.cells[2].name).string());
    REQUIRE(l1.try_lock());
    REQUIRE(l2.try_lock());
    auto side = octbench("status " + out.string());
    INFO(side.output);
    CHECK_THAT(side.output, Catch::Contains("1 done, 2 running") &&
                                Catch::Contains("2 cells run at a time now, so about 50 s of wall "
                                                "time"));
    auto js = nlohmann::json::parse(octbench("status --json " + out.string()).output);
    CHECK(js["time_left"]["running_at_once"] == 2);
    CHECK(js["time_left"]["wall_seconds"].get<double>() == Approx(50));
  }
  {  // a running `run --cells` selected only cell 1: cell 2 is left out of the time left
    char host[256] = {0};
    gethostname(host, sizeof host - 1);
    const auto stale = out / "selections" / "gone-2147483647.json";  // a killed run's, pid gone
    fs::create_directories(stale.parent_path());
    std::ofstream(stale) << nlohmann::json{{"host", host}, {"pid", 2147483647}, {"cells", names}};
    CHECK_FALSE(octb::live_cell_selections(out.string()).has_value());
    // a damaged one (pid not a number) is read as no one's, without an exception
    std::ofstream(out / "selections" / "damaged.json")
        << R"({"host": 7, "pid": "x", "cells": ["a"]})";
    CHECK_FALSE(octb::live_cell_selections(out.string()).has_value());
    fs::remove(out / "selections" / "damaged.json");
    octb::CellSelection selection(out.string(), {suite.cells[1].name});
    CHECK_FALSE(fs::exists(stale));  // removed by the next selection on this host
    const auto live = octb::live_cell_selections(out.string());
    REQUIRE(live.has_value());
    CHECK(*live == std::set<std::string>{suite.cells[1].name});
    auto sel = octbench("status " + out.string());
    INFO(sel.output);
    CHECK_THAT(sel.output,
               Catch::Contains("training left: about 40 s (4 epochs in 1 cell, at the median "
                               "epoch time of its configuration here; not counted: 1 pending cell "
                               "that no running octbench selected (--cells, --shard)") &&
                   Catch::Contains("no running octbench selected it"));
    auto js = nlohmann::json::parse(octbench("status --json " + out.string()).output);
    CHECK(js["time_left"]["not_selected"] == 1);
    CHECK(js["cells"][2]["selected"] == false);
    CHECK_FALSE(js["cells"][1].contains("selected"));
  }
  CHECK(fs::is_empty(out / "selections"));  // the selection's file went with it
  CHECK_FALSE(octb::live_cell_selections(out.string()).has_value());  // its file is gone
  // the suite file changed since the run started: no estimate, and why
  std::ofstream(p, std::ios::app) << "[[cells]]\ndataset = \"b\"\nrepresentation = \"m1\"\n";
  CHECK_THAT(octbench("status " + out.string()).output,
             Catch::Contains("training left: not estimated (" + p.string() +
                             " has changed since this run started)"));
  // the pace now: the last 20 epochs timed, not an early stretch that shared the cores
  std::string slow_then_fast;
  for (int i = 0; i < 30; ++i)
    slow_then_fast += fmt::format("0,{},1,1,1,{},1\n", i + 1, i < 20 ? 100 : 10);
  cell(0, slow_then_fast, true);
  const auto now =
      octb::estimate_time_left(suite, states, octb::read_run_progress(out.string(), names));
  // the configuration's last 20: eight of 100 s, ten of 10 s, cell 1's two of 12 s: median 11 s
  CHECK(now.seconds == Approx(4 * 11.0 + 6 * 11.0));
  CHECK(octb::format_duration(7530) == "2 h 06 min");
  CHECK(octb::format_duration(40) == "40 s");
}

TEST_CASE(
    "status times a configuration with no epoch done by the same configuration on another "
    "dataset of the same size",
    "[suites][cli]") {
  auto d = octb_test::scratch_dir("status-similar");
  // markers A and B of the same size, and a larger marker B: A's epochs time B's cell,
  // not the larger one's
  auto p = write_suite(
      d,
      "name = \"t\"\ntraining = { epochs = 3, schedule = \"cosine\" }\n"
      "[datasets.a]\nsimulate = { marker = \"A\", count = 10, split = [8, 1, 1], size = 32 }\n"
      "[datasets.b]\nsimulate = { marker = \"B\", count = 10, split = [8, 1, 1], size = 32, seed = "
      "2 }\n"
      "[datasets.big]\nsimulate = { marker = \"B\", count = 20, split = [16, 2, 2], size = 32 }\n"
      "[[cells]]\ndataset = [\"a\", \"b\", \"big\"]\n");
  const auto suite = octb::load_suite(p.string(), "paper");
  REQUIRE(suite.cells.size() == 3);
  const auto out = d / "run";
  { octb::RunFolder folder(out.string(), octb::run_identity(suite, "paper")); }
  octb::write_run_plan(out.string(), octb::make_run_plan(suite, p.string(), "paper", {}));
  const auto a = out / "cells" / suite.cells[0].name;
  fs::create_directories(a);
  std::ofstream(a / "curves.csv") << "network,epoch,train_loss,val_loss,lr,seconds,rss_mib\n"
                                  << "0,1,1,1,1,10,1\n0,2,1,1,1,10,1\n0,3,1,1,1,10,1\n";
  std::vector<octb::CellState> states;
  std::vector<std::string> names;
  for (const auto& c : suite.cells) {
    states.push_back(octb::cell_state(out.string(), c.name));
    names.push_back(c.name);
  }
  const auto t =
      octb::estimate_time_left(suite, states, octb::read_run_progress(out.string(), names));
  CHECK(t.cells == 3);
  CHECK(t.similar_cells == 1);  // b, from a's epochs
  CHECK(t.guessed_cells == 1);  // big: another size, the run's median
  CHECK(t.epochs == 3 + 6 + 6);
  CHECK(t.seconds == Approx(15 * 10.0));
  auto r = octbench("status " + out.string());
  INFO(r.output);
  CHECK_THAT(r.output, Catch::Contains("1 at the epoch time of their configuration on another "
                                       "dataset of the same size; 1 at the whole run's median "
                                       "epoch"));
  auto j = nlohmann::json::parse(octbench("status --json " + out.string()).output);
  CHECK(j["time_left"]["similar_cells"] == 1);
}
