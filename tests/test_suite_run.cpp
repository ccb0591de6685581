// The suite runner in-process (octbench/suite_run.h): what a run, a second
// run on the cell cache, a resume and a gather do, counted through the sink
// and the runner's counters, without starting octbench.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <thread>

#include "octbench/active_clock.h"
#include "octbench/error.h"
#include "octbench/method.h"
#include "octbench/reporter.h"
#include "octbench/run_results.h"
#include "octbench/suite.h"
#include "octbench/suite_run.h"
#include "test_util.h"

namespace fs = std::filesystem;

namespace {

// Counts what the runner said.
struct CountingSink : octb::RunSink {
  int started = 0, epochs = 0, left = 0, runs_started = 0, runs_finished = 0;
  std::map<octb::CellEnd, int> ended;
  std::vector<std::string> order;  // cell names as they ended
  size_t last_run_cells = 0;       // cells in the record handed with the last cell_finished
  void run_started(const octb::RunRequest&, size_t) override { ++runs_started; }
  void cell_started(const octb::CellEvent&) override { ++started; }
  void epoch(const octb::CellEvent&, const octb::EpochRecord&) override { ++epochs; }
  void cell_left(const octb::CellEvent&) override { ++left; }
  void cell_finished(const octb::CellEvent& e, octb::CellEnd how, const octb::CellResult& r,
                     const octb::RunRecord& run) override {
    ++ended[how];
    order.push_back(e.cell.name);
    CHECK(r.name == e.cell.name);
    last_run_cells = run.cells.size();
  }
  void run_finished(const octb::RunRecord&) override { ++runs_finished; }
};

// Two simulated marker-B datasets; two cells on the first, one on the second.
const std::string kSuite = octb_test::tiny_suite_head("inproc") + R"([datasets.c]
simulate = { marker = "B", count = 30, split = [20, 5, 5], size = 32, seed = 5 }
[[cells]]
dataset = "b"
representation = ["vol", "md"]
architecture_params = { width = 0.25 }
[[cells]]
dataset = "c"
representation = "m1"
architecture_params = { width = 0.25 }
)";

octb::RunRequest request(const octb::Suite& s, const fs::path& suite_file, const fs::path& out,
                         const fs::path& cache) {
  octb::RunRequest r;
  r.suite = &s;
  r.suite_file = suite_file.string();
  r.out = out.string();
  r.cache = cache.string();
  r.dataset_cache = (suite_file.parent_path() / "datasets").string();
  r.threads = 1;
  return r;
}

double position_mae(const octb::CellResult& c) {
  REQUIRE(c.metrics);
  const auto* m = c.metrics->find("position", "mae");
  REQUIRE(m);
  return m->mean;
}

}  // namespace

TEST_CASE("run_suite opens each dataset once and builds each cell's method once", "[suites]") {
  const auto d = octb_test::scratch_dir("suite-run-inproc");
  const fs::path file = d / "s.toml";
  std::ofstream(file) << kSuite;
  const octb::Suite s = octb::load_suite(file.string(), "paper");
  REQUIRE(s.cells.size() == 3);
  const fs::path cache = d / "cache";

  // a first run: every cell trained, each dataset opened once, each method built once
  CountingSink first;
  auto before = octb::run_counters();
  const auto one = octb::run_suite(request(s, file, d / "one", cache), first);
  auto after = octb::run_counters();
  CHECK(after.datasets_opened - before.datasets_opened == 2);
  CHECK(after.methods_built - before.methods_built == 3);
  CHECK(one.trained == 3);
  CHECK(one.failed == 0);
  CHECK(first.started == 3);
  CHECK(first.ended[octb::CellEnd::trained] == 3);
  CHECK(first.epochs == 6);  // one epoch of each of the 3d split's two networks per cell
  CHECK(first.runs_started == 1);
  CHECK(first.runs_finished == 1);
  CHECK(first.last_run_cells == 3);
  CHECK(first.order == std::vector<std::string>{s.cells[0].name, s.cells[1].name, s.cells[2].name});
  REQUIRE(one.run.cells.size() == 3);
  CHECK(one.run.groups.size() == 3);  // aggregated
  CHECK(fs::exists(d / "one" / "run.json"));
  CHECK(fs::exists(d / "one" / "report.html"));
  CHECK(fs::exists(d / "one" / "plan.json"));
  // every reporter's table beside run.json, but the one whose output run.json is
  CHECK(fs::exists(d / "one" / "table.md"));
  CHECK_FALSE(fs::exists(d / "one" / "table.json"));
  CHECK_FALSE(octb::reporters().at("json").table_file);
  // the core names no method: a cell without one gets the method registered as the default
  CHECK(octb::default_method_name() == "cnn");
  CHECK(s.cells[0].method == "cnn");

  // a second run on the same cell cache: nothing trained, the same numbers
  CountingSink second;
  before = octb::run_counters();
  const auto two = octb::run_suite(request(s, file, d / "two", cache), second);
  after = octb::run_counters();
  CHECK(two.trained == 0);
  CHECK(two.reused == 3);
  CHECK(second.started == 0);
  CHECK(second.ended[octb::CellEnd::restored] == 3);
  CHECK(after.datasets_opened - before.datasets_opened == 2);  // for their content hashes
  CHECK(after.methods_built - before.methods_built == 3);      // for the cells' keys
  for (size_t i = 0; i < 3; ++i) {
    CHECK(position_mae(two.run.cells[i]) == position_mae(one.run.cells[i]));
    CHECK_FALSE(two.run.cells[i].cached_from.empty());
  }

  // a resume of the first: every cell kept, no dataset opened, no method built
  CountingSink third;
  auto again = request(s, file, d / "one", cache);
  again.resume = true;
  before = octb::run_counters();
  const auto kept = octb::run_suite(again, third);
  after = octb::run_counters();
  CHECK(kept.kept == 3);
  CHECK(third.ended[octb::CellEnd::kept] == 3);
  CHECK(after.datasets_opened - before.datasets_opened == 0);
  CHECK(after.methods_built - before.methods_built == 0);
  for (size_t i = 0; i < 3; ++i) {
    CHECK(kept.run.cells[i].skipped);
    CHECK(kept.run.cells[i].seconds == one.run.cells[i].seconds);
  }

  // a gather reads the folders: the same records, nothing opened
  CountingSink fourth;
  auto g = request(s, file, d / "one", cache);
  g.mode = octb::RunMode::gather;
  before = octb::run_counters();
  const auto gathered = octb::run_suite(g, fourth);
  after = octb::run_counters();
  CHECK(fourth.ended[octb::CellEnd::gathered] == 3);
  CHECK(after.datasets_opened - before.datasets_opened == 0);
  const auto read = octb::read_run((d / "one").string());
  REQUIRE(read.cells.size() == 3);
  for (size_t i = 0; i < 3; ++i) {
    CHECK(position_mae(read.cells[i]) == position_mae(one.run.cells[i]));
    CHECK(position_mae(gathered.run.cells[i]) == position_mae(one.run.cells[i]));
  }

  // cells_only writes cell folders and no run.json
  CountingSink fifth;
  auto co = request(s, file, d / "cells-only", cache);
  co.mode = octb::RunMode::cells_only;
  co.cells = "*-md-*";
  const auto part = octb::run_suite(co, fifth);
  CHECK(part.cells == 1);
  CHECK(part.reused == 1);
  CHECK(fs::exists(d / "cells-only" / "cells" / s.cells[1].name / "metrics.json"));
  CHECK_FALSE(fs::exists(d / "cells-only" / "run.json"));
}

TEST_CASE("run_suite: a failing cell is recorded and the others go on, a bad selection is refused",
          "[suites]") {
  const auto d = octb_test::scratch_dir("suite-run-inproc-fail");
  const fs::path file = d / "s.toml";
  std::ofstream(file) << octb_test::tiny_suite_head("t") + R"([[cells]]
dataset = "b"
representation = "md"
architecture_params = { width = 0.25 }
[[cells]]
dataset = "b"
representation = "m1"
architecture_params = { width = 0.25 }
training = { lr = 1000.0 }
)";
  const octb::Suite s = octb::load_suite(file.string(), "paper");
  CountingSink sink;
  const auto o = octb::run_suite(request(s, file, d / "run", "off"), sink);
  CHECK(o.failed == 1);
  REQUIRE(o.run.cells.size() == 2);
  CHECK(o.run.cells[0].ok());
  CHECK(o.run.cells[1].status == "failed");
  CHECK_THAT(o.run.cells[1].error, Catch::Contains("non-finite"));
  CHECK(sink.ended[octb::CellEnd::trained] == 2);
  // run.json was written after each cell, the failed one included
  CHECK(octb::read_run((d / "run").string()).cells.size() == 2);

  // a selection that matches nothing names the suite's cells and writes nothing
  auto none = request(s, file, d / "none", "off");
  none.cells = "b-resnet*";
  CHECK_THROWS_WITH(octb::run_suite(none, sink),
                    Catch::Contains("matches --cells 'b-resnet*'; its 2 cells: b-inception-md"));
  CHECK_FALSE(fs::exists(d / "none"));
  auto shard = request(s, file, d / "none", "off");
  shard.shard = "3/2";
  CHECK_THROWS_AS(octb::run_suite(shard, sink), octb::InputError);
  // shards split the cells deterministically
  CHECK(octb::select_cells(s, file.string(), "paper", "", "1/2").size() == 1);
  CHECK(octb::select_cells(s, file.string(), "paper", "", "2/2").front().name == s.cells[1].name);
}

// A finished cell's folder is kept by --resume (and read by a gather) only
// when its metrics.json records the suite's configuration of that cell: a
// folder copied from another cell, or left from before the suite changed, was
// once taken silently under the suite's key.
TEST_CASE("resume refuses a cell folder that holds another configuration", "[suites]") {
  const auto d = octb_test::scratch_dir("suite-run-inproc-stale");
  const fs::path file = d / "s.toml";
  std::ofstream(file) << kSuite;
  const octb::Suite s = octb::load_suite(file.string(), "paper");
  REQUIRE(s.cells.size() == 3);
  CountingSink first;
  const auto one = octb::run_suite(request(s, file, d / "run", d / "cache"), first);
  REQUIRE(one.trained == 3);
  const fs::path cells = d / "run" / "cells";
  const auto metrics_of = [&](size_t i) { return cells / s.cells[i].name / "metrics.json"; };
  const std::string vol = octb_test::read_file(metrics_of(0)),
                    md = octb_test::read_file(metrics_of(1));
  auto resume = request(s, file, d / "run", "off");
  resume.resume = true;
  const auto refused = [&](const std::string& what) {
    CountingSink sink;
    try {
      octb::run_suite(resume, sink);
      FAIL("resumed");
    } catch (const octb::InputError& e) {
      const std::string m = e.what();
      INFO(m);
      CHECK_THAT(m, Catch::Contains(metrics_of(1).string()) &&
                        Catch::Contains("another configuration") && Catch::Contains(what) &&
                        Catch::Contains("Remove the folder"));
    }
    CHECK(sink.started == 0);  // refused before anything trains
  };

  // the vol cell's folder under the md cell's name
  std::ofstream(metrics_of(1)) << vol;
  refused("params.representation.name: \"vol\" in the folder, \"md\" in the suite");
  // a gather marks it failed with the same reason and reads the others
  {
    CountingSink sink;
    auto g = resume;
    g.mode = octb::RunMode::gather;
    const auto gathered = octb::run_suite(g, sink);
    REQUIRE(gathered.run.cells.size() == 3);
    CHECK(gathered.run.cells[0].ok());
    CHECK_FALSE(gathered.run.cells[1].ok());
    CHECK_THAT(gathered.run.cells[1].error, Catch::Contains("another configuration"));
    CHECK(gathered.run.cells[2].ok());
  }

  // the suite's training settings changed since the cell ran (here: the folder's)
  auto j = nlohmann::json::parse(md);
  j["training"]["max_epochs"] = 7;
  std::ofstream(metrics_of(1)) << j.dump();
  refused("training.max_epochs: 7 in the folder");
  // another seed's folder
  j = nlohmann::json::parse(md);
  j["training"]["seed"] = 2;
  std::ofstream(metrics_of(1)) << j.dump();
  refused("training.seed: 2 in the folder");
  // a setting the folder predates (added since, at its default) and where it ran agree
  j = nlohmann::json::parse(md);
  j["training"].erase("beta2");
  j["training"]["device"] = "cuda";
  std::ofstream(metrics_of(1)) << j.dump();
  CountingSink sink;
  const auto kept = octb::run_suite(resume, sink);
  CHECK(kept.kept == 3);
  CHECK(sink.started == 0);
}

// The times a run reports leave out the seconds its process was stopped
// (SIGSTOP ... SIGCONT, as when a background run is paused while something
// else is timed on its cores).
TEST_CASE("the clock of epochs and cells leaves out a stop of the process", "[suites]") {
  const double a0 = octb::active_seconds(), s0 = octb::stopped_seconds(),
               c0 = octb::process_cpu_seconds();
  const auto w0 = std::chrono::steady_clock::now();
  const pid_t parent = getpid();
  const pid_t child = fork();
  REQUIRE(child >= 0);
  if (child == 0) {  // continue the parent 3 s after it stops itself
    sleep(3);
    kill(parent, SIGCONT);
    _exit(0);
  }
  raise(SIGSTOP);
  const double active = octb::active_seconds() - a0;    // before the ticker has seen the gap
  const double cpu = octb::process_cpu_seconds() - c0;  // a stopped process spends none
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count();
  int status = 0;
  waitpid(child, &status, 0);
  INFO("wall " << wall << " s, active " << active << " s");
  CHECK(wall >= 2.9);
  CHECK(active < 0.5);
  CHECK(cpu < 0.5);
  // and once it has
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  CHECK(octb::stopped_seconds() - s0 > 2.4);
  CHECK(octb::active_seconds() - a0 < 1.2);
  // CPU time grows with work done, not with time waited
  const double c1 = octb::process_cpu_seconds();
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const double waited = octb::process_cpu_seconds() - c1;
  volatile double x = 0;
  const auto b0 = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() - b0 < std::chrono::milliseconds(300)) x = x + 1;
  const double worked = octb::process_cpu_seconds() - c1 - waited;
  INFO("waited " << waited << " s, worked " << worked << " s of CPU");
  CHECK(waited < 0.1);
  CHECK(worked > 0.01);  // at least a little of 300 ms busy, however starved
}
