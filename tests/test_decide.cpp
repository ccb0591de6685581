// `octbench run --decide`: seeds added only where a claim is undecided, the
// rounds recorded, resumable after kill -9 to the same verdicts (decide.h).
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <thread>

#include "test_util.h"

namespace fs = std::filesystem;
using octb_test::octbench;

namespace {

// two configurations on one dataset, one seed to start with, and a claim
// between them (MD beats M1 at one epoch of a quarter-width network: either way)
std::string decide_suite() {
  std::string head = octb_test::tiny_suite_head("dec");
  head.replace(head.find("epochs = 1"), 10, "epochs = 4");  // long enough to be killed in a cell
  return head +
         "[[cells]]\ndataset = \"b\"\narchitecture = \"inception\"\n"
         "architecture_params = { width = 0.25 }\nrepresentation = [\"md\", \"m1\"]\n"
         "split = \"6d\"\n"
         "[[claims]]\ntext = \"MD beats M1\"\nbetter = { representation = \"md\" }\n"
         "worse = { representation = \"m1\" }\nmetric = \"position.mae\"\n";
}

nlohmann::json read_json(const fs::path& p) {
  return nlohmann::json::parse(octb_test::read_file(p));
}

}  // namespace

TEST_CASE("run --decide adds seeds to undecided claims, records its rounds and resumes",
          "[decide][suites]") {
  auto d = octb_test::scratch_dir("decide");
  std::ofstream(d / "s.toml") << decide_suite();
  const std::string run = "--threads 1 run " + (d / "s.toml").string() +
                          " --decide --max-seeds 4 --jobs 1 --no-cache --out ";
  auto r = octbench(run + (d / "a").string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  const auto dj = read_json(d / "a" / "decide.json");
  CHECK(dj["kind"] == "octbench.decide");
  CHECK(dj["design"]["max_seeds"] == 4);
  CHECK(dj["design"]["futility"] == 0.1);  // no futility look before K here: 4 seeds at least
  CHECK(dj["design"]["futility_from"] == 4);
  REQUIRE(dj["claims"].size() == 1);
  const auto& claim = dj["claims"][0];
  const std::string verdict = claim["verdict"];
  const auto seeds = claim["seeds"].get<std::vector<int64_t>>();
  CHECK(claim.contains("conditional_power"));
  // the first look is at 3 seeds: the suite's seed 1 and at least two rounds
  REQUIRE(seeds.size() >= 3);
  CHECK(seeds.size() <= 4);
  CHECK(seeds.front() == 1);
  CHECK((verdict == "reproduced" || verdict == "reversed" || verdict == "inconclusive"));
  if (verdict == "inconclusive") CHECK(seeds.size() == 4);
  CHECK(dj["rounds"].size() == seeds.size() - 1);
  // each round added the next seed to both configurations, nothing else
  for (size_t k = 0; k < dj["rounds"].size(); ++k) {
    const auto& cells = dj["rounds"][k]["cells"];
    REQUIRE(cells.size() == 2);
    for (const auto& c : cells) {
      CHECK(c["seed"] == static_cast<int64_t>(k + 2));
      CHECK_THAT(c["name"].get<std::string>(), Catch::EndsWith("-s" + std::to_string(k + 2)));
      CHECK(c["claims"] == nlohmann::json({"MD beats M1"}));
    }
  }
  const auto runj = read_json(d / "a" / "run.json");
  CHECK(runj["cells"].size() == 2 * seeds.size());
  CHECK(claim["before"].get<std::string>() != "");
  CHECK_THAT(r.output, Catch::Contains("--decide: ") && Catch::Contains("MD beats M1"));

  // again: nothing trained, the same course
  auto again = octbench(run + (d / "a").string());
  INFO(again.output);
  REQUIRE(again.rc == 0);
  const auto dj2 = read_json(d / "a" / "decide.json");
  CHECK(dj2["claims"] == dj["claims"]);
  CHECK(dj2["rounds"] == dj["rounds"]);
  // a plain run of the folder runs the seeds --decide added too
  auto plain = octbench("--threads 1 run " + (d / "s.toml").string() +
                        " --jobs 1 --no-cache --resume --out " + (d / "a").string());
  REQUIRE(plain.rc == 0);
  CHECK(read_json(d / "a" / "run.json")["cells"].size() == 2 * seeds.size());

  {  // with --jobs 2 (each cell a process that finds the added seeds in decide.json): the same
    auto j = octbench("--threads 2 run " + (d / "s.toml").string() +
                      " --decide --max-seeds 4 --jobs 2 --no-cache --out " + (d / "j").string());
    INFO(j.output);
    REQUIRE(j.rc == 0);
    const auto jj = read_json(d / "j" / "decide.json");
    CHECK(jj["rounds"] == dj["rounds"]);
    CHECK(jj["claims"][0]["seeds"] == claim["seeds"]);
  }
  {  // killed with SIGKILL in a round, it resumes to the same verdict
    const fs::path b = d / "b";
    const std::string cmd = std::string("env -u OCTBENCH_PLUGIN_PATH ") + OCTB_BINARY + " " + run +
                            b.string() + " > " + (d / "b.log").string() + " 2>&1";
    const pid_t pid = fork();
    REQUIRE(pid >= 0);
    if (pid == 0) {
      setpgid(0, 0);
      execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
      _exit(127);
    }
    // kill it in a round: a cell --decide added has a checkpoint and no metrics.json yet
    bool recorded = false;
    for (int i = 0; i < 6000 && !recorded; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
      const auto j = nlohmann::json::parse(octb_test::read_file(b / "decide.json"), nullptr, false);
      if (!j.is_object() || !j.contains("rounds")) continue;
      for (const auto& round : j["rounds"])
        for (const auto& c : round["cells"]) {
          const fs::path cell = b / "cells" / c["name"].get<std::string>();
          recorded = recorded ||
                     (fs::exists(cell / "checkpoint-0.pt") && !fs::exists(cell / "metrics.json"));
        }
    }
    ::kill(-pid, SIGKILL);
    int status = 0;
    waitpid(pid, &status, 0);
    REQUIRE(recorded);
    auto resumed = octbench(run + b.string());
    INFO(resumed.output);
    REQUIRE(resumed.rc == 0);
    const auto bj = read_json(b / "decide.json");
    CHECK(bj["rounds"] == dj["rounds"]);
    CHECK(bj["claims"][0]["verdict"] == claim["verdict"]);
    CHECK(bj["claims"][0]["seeds"] == claim["seeds"]);
    CHECK(bj["claims"][0]["mean"].get<double>() == Approx(claim["mean"].get<double>()));
  }
}

TEST_CASE("run --decide stops at its budget and refuses a selection of cells", "[decide][suites]") {
  auto d = octb_test::scratch_dir("decide-budget");
  std::ofstream(d / "s.toml") << decide_suite();
  {  // a budget too small for one more seed stops it, and says so
    auto b =
        octbench("--threads 1 run " + (d / "s.toml").string() +
                 " --decide --max-seeds 4 --budget-hours 0.0000001 --jobs 1 --no-cache --out " +
                 (d / "c").string());
    INFO(b.output);
    REQUIRE(b.rc == 0);
    const auto cj = read_json(d / "c" / "decide.json");
    CHECK(cj["rounds"].empty());
    CHECK(cj["claims"][0]["verdict"] == "continue");
    CHECK(cj["claims"][0]["why"] == "budget");
    CHECK_THAT(b.output, Catch::Contains("undecided") && Catch::Contains("(budget)"));
  }
  {  // --decide with --cells is refused
    auto b = octbench("run " + (d / "s.toml").string() + " --decide --cells 'b-*' --out " +
                      (d / "e").string());
    CHECK(b.rc == 2);
    CHECK_THAT(b.output, Catch::Contains("--decide runs every cell"));
  }
}
