// Nightly runs kept as a history (octbench/history.h, docs/nightly.md): the
// decision measured on synthetic series of pure seed noise and of planted
// steps, and `octbench nightly` / `history` end to end on a small suite.
#include <fmt/format.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>

#include "octbench/error.h"
#include "octbench/history.h"
#include "octbench/run_folder.h"
#include "octbench/suite.h"
#include "test_util.h"

namespace fs = std::filesystem;
using octb_test::octbench;

namespace {

// A series of `nights` runs, `configs` configurations, `seeds` seeds each:
// position MAE ~ N(40, 5) µm and orientation ~ N(1, 0.1)° per seed, plus
// `step` µm on configuration 0's position from night `at` on.
octb::History noise_series(std::mt19937_64& rng, int nights, int configs, int seeds,
                           double step = 0, int at = -1) {
  octb::History h;
  std::normal_distribution<double> pos(40, 5), ori(1, 0.1);
  for (int n = 0; n < nights; ++n) {
    octb::HistoryRun r;
    r.id = fmt::format("2026-01-{:02d}-sha{}", n + 1, n);
    r.date = r.id.substr(0, 10);
    r.git_sha = fmt::format("sha{}", n);
    r.machine = {{"cpu", "test CPU"},
                 {"isa", "avx2"},
                 {"threads", 2},
                 {"libtorch", "1.13.0"},
                 {"device", "cpu"}};
    r.suite_hash = "s";
    r.scale = "smoke";
    for (int c = 0; c < configs; ++c) {
      const std::string label = fmt::format("config{}", c);
      for (int s = 0; s < seeds; ++s) {
        r.values[label]["position.mae"].push_back(pos(rng) +
                                                  (c == 0 && at >= 0 && n >= at ? step : 0));
        r.values[label]["orientation.mae"].push_back(ori(rng));
      }
    }
    h.runs.push_back(r);
  }
  return h;
}

}  // namespace

TEST_CASE(
    "the nightly decision: pure seed noise raises few alarms over 30 nights, a planted "
    "step is found at its night with its last good run",
    "[nightly]") {
  std::mt19937_64 rng(20261220);
  const octb::DecisionOptions o;
  SECTION("30 nights of noise, 3 configurations x 2 metrics, 3 seeds") {
    const int series = 200;
    int alarmed = 0, tests = 0, alarms = 0;
    for (int k = 0; k < series; ++k) {
      const auto h = noise_series(rng, 30, 3, 3);
      bool any = false;
      const auto all = octb::decide_all(h, o);
      for (size_t i = 0; i < h.runs.size(); ++i) {
        const auto& d = all[i];
        CHECK(d.regressions() == octb::decide(h, i, o).regressions());
        for (const auto& s : d.series) {
          tests += s.verdict != "first";
          alarms += s.verdict == "regression";
        }
        any |= d.regressions() > 0;
      }
      alarmed += any;
    }
    const double rate = static_cast<double>(alarmed) / series;
    WARN(
        fmt::format("noise: {} of {} 30-night series raised an alarm ({:.1f} %), {} alarms in {} "
                    "tests",
                    alarmed, series, 100 * rate, alarms, tests));
    CHECK(rate <= 0.05);
  }
  SECTION("a step of 4 seed standard deviations at night 20 of 30") {
    const int series = 100;
    int found = 0, at_night = 0, lasting = 0;
    for (int k = 0; k < series; ++k) {
      const auto h = noise_series(rng, 30, 3, 3, 20.0, 20);
      const auto d20 = octb::decide(h, 20, o);
      const auto last = octb::decide(h, 29, o);
      for (const auto& s : d20.series)
        if (s.label == "config0" && s.metric == "position.mae" && s.verdict == "regression") {
          ++found;
          at_night += s.first_bad == h.runs[20].id && s.last_good == h.runs[19].id;
        }
      for (const auto& s : last.series)
        if (s.label == "config0" && s.metric == "position.mae" && s.verdict == "regression" &&
            s.first_bad == h.runs[20].id)
          ++lasting;
    }
    WARN(
        fmt::format("step 4 sd: found at its night in {} of {} series, named as the step's "
                    "first bad run in {}, still an alarm (with the same step) 9 nights later in "
                    "{}",
                    found, series, at_night, lasting));
    CHECK(found >= 95);
    CHECK(at_night >= 90);
    CHECK(lasting >= 90);
  }
  SECTION("a change of machine starts a new series; an accepted run becomes the baseline") {
    auto h = noise_series(rng, 12, 1, 3, 20.0, 6);
    h.runs[9].machine["cpu"] = "another CPU";
    h.runs[10].machine["cpu"] = "another CPU";
    h.runs[11].machine["cpu"] = "another CPU";
    const auto d9 = octb::decide(h, 9, o);
    CHECK(d9.new_series);
    CHECK_THAT(d9.why_new, Catch::Contains("another CPU"));
    CHECK(d9.regressions() == 0);
    CHECK(octb::decide(h, 11, o).series_start == h.runs[9].id);
    // within the first series: nights 6..8 regressed; accepting 7 makes 8 the same
    CHECK(octb::decide(h, 8, o).regressions() > 0);
    h.accepted.push_back({h.runs[7].id, "the new preprocessing is intended", "2026-01-08"});
    const auto d8 = octb::decide(h, 8, o);
    CHECK(d8.baseline == h.runs[7].id);
    CHECK(d8.regressions() == 0);
  }
}

TEST_CASE("a damaged history.json is refused with its path and field", "[nightly]") {
  const auto dir = octb_test::scratch_dir("history-damaged");
  std::mt19937_64 rng(1);
  auto h = noise_series(rng, 2, 1, 2);
  const auto file = (dir / "history.json").string();
  octb::write_history(file, h);
  CHECK(octb::read_history(file).runs.size() == 2);
  auto j = nlohmann::json::parse(octb_test::read_file(file));
  j["runs"][1]["values"]["config0"]["position.mae"][1] = "forty";
  std::ofstream(file) << j.dump();
  CHECK_THROWS_WITH(octb::read_history(file),
                    Catch::Contains(file + ": runs[1].values.config0.position.mae[1]: must be a "
                                           "finite number"));
  j = nlohmann::json::parse(octb_test::read_file(dir / "history.json"));
  std::ofstream(file) << "{\"kind\": \"octbench.history\"";
  CHECK_THROWS_WITH(octb::read_history(file), Catch::Contains("is not valid JSON"));
}

TEST_CASE(
    "octbench nightly and history end to end: nights of seed noise pass, a planted "
    "regression is named with its commits, the page is written",
    "[nightly]") {
  const auto dir = octb_test::scratch_dir("nightly");
  const auto suite = dir / "nightly.toml";
  std::ofstream(suite) << R"(name = "nightly-test"
[training]
epochs = 1
[datasets.b]
simulate = { marker = "B", count = 40, split = [24, 8, 8], size = 32, seed = 1 }
[[cells]]
dataset = "b"
architecture = "inception"
representation = "vol"
split = "6d"
architecture_params = { width = 0.25 }
)";
  const auto hist = dir / "history";
  auto night = [&](int n, const std::string& env = "") {
    return octb_test::run(
        env + " OCTBENCH_CELL_CACHE=off env -u OCTBENCH_PLUGIN_PATH " + std::string(OCTB_BINARY) +
        " --threads 1 nightly " + suite.string() + " --history " + hist.string() +
        fmt::format(" --scale paper --rotate-seeds 2 --jobs 1 --date 2026-01-{:02d} "
                    "--sha c0ffee{}",
                    n, n));
  };
  for (int n = 1; n <= 4; ++n) {
    const auto r = night(n);
    INFO(r.output);
    REQUIRE(r.rc == 0);
  }
  auto h = octb::read_history((hist / "history.json").string());
  REQUIRE(h.runs.size() == 4);
  CHECK(h.runs[3].seeds == std::vector<int64_t>{7, 8});
  CHECK(h.runs[3].values.begin()->second.at("position.mae").size() == 2);
  CHECK(fs::exists(hist / "runs" / "2026-01-04-c0ffee4" / "run.json"));

  // the same night again: judged, not run
  auto again = night(4);
  CHECK(again.rc == 0);
  CHECK_THAT(again.output, Catch::Contains("already in the history"));

  // a planted regression: every prediction error times 1.6
  auto bad = night(5, "OCTBENCH_FAULT_ERROR_SCALE=1.6");
  INFO(bad.output);
  CHECK(bad.rc == 1);
  CHECK_THAT(bad.output, Catch::Contains("REGRESSION, began at 2026-01-05-c0ffee5 (last good "
                                         "2026-01-04-c0ffee4)"));
  CHECK_THAT(bad.output, Catch::Contains("git log --oneline c0ffee4..c0ffee5"));
  CHECK_THAT(bad.output, Catch::Contains("--cells"));
  auto bis = octbench("history bisect " + hist.string());
  CHECK(bis.rc == 0);
  CHECK_THAT(bis.output, Catch::Contains("last good 2026-01-04-c0ffee4 (c0ffee4), first bad "
                                         "2026-01-05-c0ffee5 (c0ffee5)"));
  const std::string page = octb_test::read_file(hist / "history.html");
  CHECK_THAT(page, Catch::Contains("REGRESSION") && Catch::Contains("<svg"));
  // in a real browser, as report.html is: every chart inside its box, the table within the page
  auto br = octb_test::run("PAGE=history.html bash " + std::string(OCTB_TEST_SOURCE_DIR) +
                           "/scripts/browser-check.sh " + hist.string() + " " +
                           (dir / "history.png").string());
  INFO(br.output);
  CHECK(br.rc == 0);
  CHECK_THAT(br.output, Catch::Contains("layout-check: ok, 2 charts, 1 tables"));
  CHECK(fs::file_size(dir / "history.png") > 10000);
  auto js = octbench("history " + hist.string() + " --json");
  REQUIRE(js.rc == 0);
  const auto j = nlohmann::json::parse(js.output);
  CHECK(j["runs"].size() == 5);
  CHECK(j["runs"][4]["regressions"].get<int>() >= 1);

  SECTION("accepting the regressed run makes it the baseline") {
    auto acc = octbench("history accept " + (hist / "runs" / "2026-01-05-c0ffee5").string() +
                        " --reason 'a planted change, accepted for the test'");
    INFO(acc.output);
    CHECK(acc.rc == 0);
    auto table = octbench("history " + hist.string());
    CHECK_THAT(table.output, Catch::Contains("accepted: a planted change"));
  }
  SECTION("a second nightly into a held history is refused") {
    octb::CellLock held(hist.string());
    REQUIRE(held.try_lock());
    auto r = night(6);
    CHECK(r.rc == 2);
    CHECK_THAT(r.output, Catch::Contains("is held by another `octbench nightly`"));
  }
  SECTION("a damaged history is refused before anything runs") {
    auto hj = nlohmann::json::parse(octb_test::read_file(hist / "history.json"));
    hj["runs"][0]["dirty"] = "no";
    std::ofstream(hist / "history.json") << hj.dump();
    auto r = night(6);
    CHECK(r.rc == 2);
    CHECK_THAT(r.output, Catch::Contains("runs[0].dirty: must be true or false"));
    CHECK_FALSE(fs::exists(hist / "runs" / "2026-01-06-c0ffee6"));
  }
  SECTION("another machine class starts a new series: exit 3") {
    auto hj = nlohmann::json::parse(octb_test::read_file(hist / "history.json"));
    for (auto& r : hj["runs"]) r["machine"]["cpu"] = "a CPU of another night";
    std::ofstream(hist / "history.json") << hj.dump();
    auto r = night(6);
    INFO(r.output);
    CHECK(r.rc == 3);
    CHECK_THAT(r.output, Catch::Contains("a new series starts here"));
  }
}

TEST_CASE(
    "run --seeds and $OCTBENCH_SEEDS replace the suite's seeds, and a malformed list is refused",
    "[nightly][suites]") {
  const auto dir = octb_test::scratch_dir("seeds-override");
  std::ofstream(dir / "s.toml") << "name = \"s\"\nseeds = [1, 2]\n[datasets.b]\nsimulate = { "
                                   "marker = \"B\", count = 20, split = [12, 4, 4], size = 32 "
                                   "}\n[[cells]]\ndataset = \"b\"\narchitecture = \"inception\"\n";
  setenv("OCTBENCH_SEEDS", "7,9", 1);
  auto s = octb::load_suite((dir / "s.toml").string(), "paper");
  unsetenv("OCTBENCH_SEEDS");
  REQUIRE(s.cells.size() == 2);
  CHECK(s.cells[0].train.seed == 7);
  CHECK(s.cells[1].name.substr(s.cells[1].name.size() - 3) == "-s9");
  auto r = octb_test::run("OCTBENCH_SEEDS=4,x " + std::string(OCTB_BINARY) + " run " +
                          (dir / "s.toml").string() + " --out " + (dir / "run").string());
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("OCTBENCH_SEEDS='4,x': 'x' is not a seed"));
  CHECK_FALSE(fs::exists(dir / "run"));
}

TEST_CASE(
    "history bisect --run builds and runs every commit between the last good and the first "
    "bad run and names the first bad commit",
    "[nightly]") {
  const auto dir = octb_test::scratch_dir("bisect");
  const auto repo = dir / "repo";
  fs::create_directories(repo);
  std::ofstream(repo / "nightly.toml") << R"(name = "bisect-test"
[training]
epochs = 1
[datasets.b]
simulate = { marker = "B", count = 40, split = [24, 8, 8], size = 32, seed = 1 }
[[cells]]
dataset = "b"
architecture = "inception"
representation = "vol"
split = "6d"
architecture_params = { width = 0.25 }
)";
  // "building" a commit: a build/octbench that runs this octbench with the commit's fault.txt
  // as its error scale (the planted regression lives in the commits)
  std::ofstream(repo / "make-octbench.sh")
      << "mkdir -p build\nprintf '#!/bin/sh\\nOCTBENCH_FAULT_ERROR_SCALE=%s exec %s \"$@\"\\n' "
         "\"$(cat fault.txt)\" '"
      << OCTB_BINARY << "' > build/octbench\nchmod +x build/octbench\n";
  const std::string git = "git -C " + repo.string() + " -c user.name=t -c user.email=t@t ";
  REQUIRE(octb_test::run("git init -q " + repo.string()).rc == 0);
  std::vector<std::string> commits;
  for (const char* fault : {"1.0", "1.0", "1.6", "1.6"}) {
    std::ofstream(repo / "fault.txt") << fault << "\n";
    std::ofstream(repo / "log.txt", std::ios::app) << commits.size() << "\n";
    REQUIRE(octb_test::run(git + "add -A && " + git + "commit -qm step").rc == 0);
    const auto sha = octb_test::run(git + "rev-parse HEAD");
    commits.push_back(sha.output.substr(0, 40));
  }
  const auto hist = dir / "history";
  auto night = [&](const std::string& sha, const std::string& date, const std::string& env) {
    return octb_test::run(env + " OCTBENCH_CELL_CACHE=off " + std::string(OCTB_BINARY) +
                          " --threads 1 nightly " + (repo / "nightly.toml").string() +
                          " --history " + hist.string() +
                          " --scale paper --rotate-seeds 2 --jobs 1 "
                          "--date " +
                          date + " --sha " + sha);
  };
  REQUIRE(night(commits[0], "2026-02-01", "").rc == 0);
  REQUIRE(night(commits[0], "2026-02-02", "").rc == 0);
  auto bad = night(commits[3], "2026-02-03", "OCTBENCH_FAULT_ERROR_SCALE=1.6");
  INFO(bad.output);
  REQUIRE(bad.rc == 1);
  auto r = octbench("history bisect " + hist.string() + " --run --repo " + repo.string() +
                    " --build 'sh make-octbench.sh'");
  INFO(r.output);
  CHECK(r.rc == 0);
  CHECK_THAT(r.output, Catch::Contains("3 commits after"));
  CHECK_THAT(r.output, Catch::Contains(commits[1].substr(0, 12) + ": ") &&
                           Catch::Contains("(like the good run)"));
  CHECK_THAT(r.output, Catch::Contains("first commit like the bad run: " + commits[2]));
  // resumable: the commits already run are not built or run again
  auto again = octbench("history bisect " + hist.string() + " --run --repo " + repo.string() +
                        " --build 'sh make-octbench.sh'");
  CHECK(again.rc == 0);
  CHECK_THAT(again.output, !Catch::Contains("building"));
  CHECK_THAT(again.output, Catch::Contains("first commit like the bad run: " + commits[2]));
}
