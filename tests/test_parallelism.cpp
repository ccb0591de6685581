// Threads and processes chosen by measurement: the decision on planted
// timings, the calibration cache, and `run --jobs auto` / `calibrate` end to end.
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <ostream>

#include "octbench/blas_threads.h"
#include "octbench/cell_cache.h"
#include "octbench/parallelism.h"
#include "test_util.h"

namespace octb {
// for Catch's messages
inline std::ostream& operator<<(std::ostream& o, const Plan& p) { return o << p.str(); }
}  // namespace octb

namespace fs = std::filesystem;
using octb::ConfigTiming;
using octb::Plan;
using octb::PlanTiming;
using octb_test::octbench;

namespace {

ConfigTiming timing(const std::string& key, double work, double one_proc, double two_procs) {
  ConfigTiming t;
  t.key = key;
  t.work = work;
  t.plans.push_back({Plan{1, 2}, one_proc, {one_proc}});
  t.plans.push_back({Plan{2, 1}, two_procs, {two_procs / 2, two_procs / 2}});
  return t;
}

std::string read(const fs::path& p) {
  std::ifstream f(p);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

}  // namespace

// OpenBLAS keeps a thread pool LibTorch's set_num_threads does not reach
// (blas_threads.h): octbench sets it, and the cell cache names it when it is
// not OpenBLAS's default.
TEST_CASE("OpenBLAS's threads follow the thread count, and the cell cache keys on them",
          "[parallelism]") {
  const int initial = octb::blas_threads();
  if (initial == 0) {
    WARN("no OpenBLAS in this process (another BLAS build of LibTorch): nothing to set");
    CHECK(octb::set_blas_threads(1) == 0);
    return;
  }
  CHECK(octb::blas_default_threads() >= 1);
  const auto key = [] {
    return octb::cell_cache_key({{"method", "m"}}, "d", {1.0}, {{"seed", 1}}, 1, {});
  };
  CHECK(octb::set_blas_threads(octb::blas_default_threads()) == octb::blas_default_threads());
  const auto at_default = key();
  CHECK_FALSE(at_default.inputs.contains("blas_threads"));  // as every entry from before
  const int other = octb::blas_default_threads() == 1 ? 2 : 1;
  CHECK(octb::set_blas_threads(other) == other);
  CHECK(octb::blas_threads() == other);
  const auto at_other = key();
  CHECK(at_other.inputs["blas_threads"] == other);
  CHECK(at_other.hex != at_default.hex);
  CHECK(octb::set_blas_threads(0) == 1);  // at least one
  octb::set_blas_threads(initial);
}

TEST_CASE("the candidate plans split the thread budget into processes", "[parallelism]") {
  using V = std::vector<Plan>;
  CHECK(octb::candidate_plans(2, 10) == V{{1, 2}, {2, 1}});
  CHECK(octb::candidate_plans(2, 1) == V{{1, 2}, {1, 1}});  // one cell: 2 threads or 1
  CHECK(octb::candidate_plans(6, 4) == V{{1, 6}, {2, 3}, {3, 2}, {4, 1}});
  CHECK(octb::candidate_plans(16, 3) == V{{1, 16}, {2, 8}, {3, 5}, {3, 1}});
  CHECK(octb::candidate_plans(1, 8) == V{{1, 1}});
  CHECK(octb::candidate_plans(0, 8).empty());
}

TEST_CASE("the chosen plan minimises the estimated training time over configurations",
          "[parallelism]") {
  // one configuration: two 1-thread processes train 4.2x the samples/s
  auto c = octb::choose_plan({timing("a", 100, 10, 42)}, 2, 1);
  CHECK(c.plan == Plan{2, 1});
  CHECK(c.baseline == Plan{1, 2});
  CHECK(c.ratio == Approx(4.2));
  CHECK(c.measured);
  // two configurations that disagree: the one with most work decides
  // plan (1,2): 1000/100 + 10/10 = 11 s; plan (2,1): 1000/80 + 10/40 = 12.75 s
  c = octb::choose_plan({timing("big", 1000, 100, 80), timing("small", 10, 10, 40)}, 2, 2);
  CHECK(c.plan == Plan{1, 2});
  CHECK(c.ratio == Approx(1.0));
  // the small one with more work turns it: (1,2) 1000/100 + 1000/10 = 110; (2,1) 12.5 + 25 = 37.5
  c = octb::choose_plan({timing("big", 1000, 100, 80), timing("small", 1000, 10, 40)}, 2, 2);
  CHECK(c.plan == Plan{2, 1});
  CHECK(c.ratio == Approx(110.0 / 37.5));
  // a plan one configuration lacks is not chosen
  auto partial = timing("p", 10, 10, 40);
  partial.plans.pop_back();
  c = octb::choose_plan({timing("big", 1000, 100, 200), partial}, 2, 2);
  CHECK(c.plan == Plan{1, 2});
  // nothing timed: every thread in one process
  c = octb::choose_plan({}, 2, 0);
  CHECK(c.plan == Plan{1, 2});
  CHECK_FALSE(c.measured);
}

TEST_CASE("calibrations round-trip through their cache, a damaged one is measured again",
          "[parallelism]") {
  auto d = octb_test::scratch_dir("calibration-cache");
  const nlohmann::json config{{"method", "cnn"}, {"machine", octb::machine_class()}};
  auto t = timing(octb::calibration_key(config), 5, 12.5, 30.25);
  t.config = config;
  t.date = "2026-12-19T00:00:00Z";
  t.seconds = 7.5;
  octb::write_calibration(d.string(), t);
  std::string warning;
  auto back = octb::read_calibration(d.string(), t.key, &warning);
  REQUIRE(back);
  CHECK(warning.empty());
  CHECK(back->from_cache);
  REQUIRE(back->plans.size() == 2);
  CHECK(back->find(Plan{2, 1})->samples_per_s == 30.25);
  CHECK(back->find(Plan{2, 1})->per_process == std::vector<double>{15.125, 15.125});
  CHECK(back->config == config);
  CHECK_FALSE(octb::read_calibration(d.string(), "0000000000000000", &warning));  // none
  CHECK(warning.empty());
  // damaged: not JSON, a negative rate, a file under another key's name
  const fs::path file = d / (t.key + ".json");
  auto j = nlohmann::json::parse(read(file));
  std::ofstream(file) << "{ not json";
  CHECK_FALSE(octb::read_calibration(d.string(), t.key, &warning));
  CHECK_THAT(warning, Catch::Contains(file.string()) && Catch::Contains("measuring again"));
  j["plans"][0]["samples_per_s"] = -1;
  std::ofstream(file) << j.dump();
  CHECK_FALSE(octb::read_calibration(d.string(), t.key, &warning));
  CHECK_THAT(warning, Catch::Contains("not positive"));
  j["plans"][0]["samples_per_s"] = 1;
  j["config"]["method"] = "other";
  std::ofstream(file) << j.dump();
  CHECK_FALSE(octb::read_calibration(d.string(), t.key, &warning));
  CHECK_THAT(warning, Catch::Contains("does not match its name"));
  // the machine class names what the timing depends on
  const auto m = octb::machine_class();
  for (const char* k :
       {"cpu", "cpu_flags", "onednn_isa", "cpu_count", "libtorch", "wait_policy", "spin_count"})
    CHECK(m.contains(k));
}

TEST_CASE("run --jobs auto measures, says what it chose and why, records it, and reuses it",
          "[parallelism][suites][heavy]") {
  auto d = octb_test::scratch_dir("jobs-auto");
  const auto suite = d / "s.toml";
  std::ofstream(suite) << "name = \"ja\"\n[training]\nepochs = 1\n[datasets.b]\n"
                          "simulate = { marker = \"B\", count = 40, split = [30, 5, 5], size = 32, "
                          "seed = 4 }\n[[cells]]\ndataset = \"b\"\nrepresentation = [\"vol\", "
                          "\"md\"]\narchitecture_params = { width = 0.25 }\n";
  const std::string cal = (d / "calibration").string();
  const std::string run = "env OCTBENCH_JOBS=auto " + std::string(OCTB_BINARY) +
                          " --threads 2 run " + suite.string() + " --no-cache --calibration " + cal;
  auto first = octb_test::run(run + " --out " + (d / "first").string());
  INFO(first.output);
  REQUIRE(first.rc == 0);
  // the largest configuration is timed with both plans; the second costs more than it decides
  CHECK_THAT(first.output, Catch::Contains("calibrating b-inception-vol-3d-s1 (1 cell): 1 × 2 "
                                           "threads") &&
                               Catch::Contains("; 2 × 1 thread "));
  CHECK_THAT(first.output, !Catch::Contains("calibrating b-inception-md"));
  CHECK_THAT(first.output, Catch::Contains("1 of 2 configurations timed)"));
  const auto choice = nlohmann::json::parse(read(d / "first" / "parallelism.json"));
  const int jobs = choice["jobs"].get<int>();
  CHECK(jobs * choice["threads"].get<int>() == 2);
  CHECK(choice["measured"] == true);
  CHECK(choice["ratio"].get<double>() > 0);
  CHECK_THAT(first.output,
             Catch::Contains(jobs == 2 ? "parallelism: 2 cells at a time, 1 thread each: "
                                       : "parallelism: 1 cell at a time, 2 threads each: ") &&
                 Catch::Contains("the training samples/s of 1 × 2 threads on this CPU"));
  const auto rj = nlohmann::json::parse(read(d / "first" / "run.json"));
  CHECK(rj["provenance"]["parallelism"] == choice);
  // the cache: nothing timed again, the same choice
  REQUIRE(fs::exists(cal));
  auto second = octb_test::run(run + " --out " + (d / "second").string());
  INFO(second.output);
  REQUIRE(second.rc == 0);
  CHECK_THAT(second.output, !Catch::Contains("calibrating"));
  CHECK_THAT(second.output, Catch::Contains("1 from " + cal));
  const auto again = nlohmann::json::parse(read(d / "second" / "parallelism.json"));
  CHECK(again["jobs"] == choice["jobs"]);
  // the numbers are those of the same cells run with the chosen plan named
  auto named = octbench("--threads 2 run " + suite.string() + " --no-cache --jobs " +
                        std::to_string(jobs) + " --out " + (d / "named").string());
  REQUIRE(named.rc == 0);
  CHECK_THAT(named.output, Catch::Contains("--jobs as given"));
  const auto a = nlohmann::json::parse(read(d / "second" / "run.json"));
  const auto b = nlohmann::json::parse(read(d / "named" / "run.json"));
  REQUIRE(a["cells"].size() == 2);
  for (size_t i = 0; i < 2; ++i) CHECK(a["cells"][i]["metrics"] == b["cells"][i]["metrics"]);
  // `calibrate` prints every configuration's plans (the cached one, the one not timed before)
  auto cal_run =
      octbench("--threads 2 calibrate " + suite.string() + " --cache " + cal + " --seconds 0.5");
  INFO(cal_run.output);
  CHECK(cal_run.rc == 0);
  CHECK_THAT(cal_run.output, Catch::Contains("calibrating b-inception-md-3d-s1") &&
                                 !Catch::Contains("calibrating b-inception-vol") &&
                                 Catch::Contains("b-inception-vol-3d-s1") &&
                                 Catch::Contains("2 of 2 configurations timed, 1 from"));
  // one cell: two threads or one, and the cell trains with what was chosen
  auto one =
      octb_test::run(run + "-one --cells b-inception-md-3d-s1 --out " + (d / "one").string());
  INFO(one.output);
  REQUIRE(one.rc == 0);
  CHECK_THAT(one.output, Catch::Contains("calibrating b-inception-md-3d-s1 (1 cell): 1 × 2 "
                                         "threads") &&
                             Catch::Contains("; 1 × 1 thread "));
  const auto solo = nlohmann::json::parse(read(d / "one" / "parallelism.json"));
  CHECK(solo["jobs"] == 1);
  const auto cell =
      nlohmann::json::parse(read(d / "one" / "cells" / "b-inception-md-3d-s1" / "metrics.json"));
  CHECK(cell["provenance"]["threads"] == solo["threads"]);
  // a bad --jobs is refused with what it takes
  auto bad = octbench("run " + suite.string() + " --jobs many");
  CHECK(bad.rc == 2);
  CHECK_THAT(bad.output, Catch::Contains("--jobs must be auto or a count 1..256"));
}

TEST_CASE("an array task's --cells-only runs its cells in processes of their own with --jobs",
          "[parallelism][suites]") {
  auto d = octb_test::scratch_dir("cells-only-jobs");
  const auto suite = d / "s.toml";
  std::ofstream(suite) << "name = \"co\"\n[training]\nepochs = 1\n[datasets.b]\n"
                          "simulate = { marker = \"B\", count = 40, split = [30, 5, 5], size = 32, "
                          "seed = 4 }\n[[cells]]\ndataset = \"b\"\nrepresentation = [\"md\", "
                          "\"m1\"]\narchitecture_params = { width = 0.25 }\n";
  const std::string out = (d / "run").string();
  auto task = octbench("--threads 2 run " + suite.string() + " --no-cache --cells-only --jobs 2 " +
                       "--out " + out);
  INFO(task.output);
  REQUIRE(task.rc == 0);
  CHECK_THAT(task.output, Catch::Contains("2 at a time, 1 thread each") &&
                              Catch::Contains("run.json is written by `octbench run"));
  CHECK_FALSE(fs::exists(d / "run" / "run.json"));  // the merge job's
  auto merge = octbench("--threads 1 run " + suite.string() + " --gather --out " + out);
  INFO(merge.output);
  REQUIRE(merge.rc == 0);
  const auto rj = nlohmann::json::parse(read(d / "run" / "run.json"));
  REQUIRE(rj["cells"].size() == 2);
  for (const auto& c : rj["cells"]) {
    CHECK(c["status"] == "ok");
    const auto m = nlohmann::json::parse(
        read(d / "run" / "cells" / c["name"].get<std::string>() / "metrics.json"));
    CHECK(m["provenance"]["threads"] == 1);
  }
  CHECK(rj["provenance"]["parallelism"]["jobs"] == 2);
}
