// `octbench run --decide`: seeds added only where a claim is undecided, the
// rounds recorded, resumable after kill -9 to the same verdicts (decide.h).
#include <fmt/format.h>
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <thread>

#include "octbench/decide.h"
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
                          " --decide --decide-all --max-seeds 4 --jobs 1 --no-cache --out ";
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
  {  // the added cells' hours are their training's process CPU time (cell_seconds.h)
    double cpu = 0;
    for (const auto& c : runj["cells"]) {
      REQUIRE(c["summary"]["cpu_seconds"].is_number());
      CHECK(c["summary"]["cpu_seconds"].get<double>() > 0);
      for (const auto& n : c["summary"]["networks"]) CHECK(n["cpu_seconds"].get<double>() > 0);
      if (c["seed"].get<int64_t>() != 1) cpu += c["summary"]["cpu_seconds"].get<double>();
    }
    CHECK(dj["hours_measured"]["cpu_time_cells"] == 2 * (seeds.size() - 1));
    CHECK(dj["hours_measured"]["active_time_cells"] == 0);
    CHECK(dj["cpu_hours"].get<double>() == Approx(cpu / 3600).epsilon(1e-9));
  }
  CHECK(claim["before"].get<std::string>() != "");
  CHECK_THAT(r.output, Catch::Contains("--decide: ") && Catch::Contains("MD beats M1"));
  // the closing line counts every cell of the run, the added seeds' too
  CHECK_THAT(r.output, Catch::Contains("run.json (" + std::to_string(2 * seeds.size()) + " cells"));

  // the run's own reports carry the before -> after table of the last look
  CHECK_THAT(octb_test::read_file(d / "a" / "table.md"),
             Catch::Contains("Claims decided with more seeds (run --decide)") &&
                 Catch::Contains("| MD beats M1 | " + claim["before"].get<std::string>()));
  CHECK_THAT(octb_test::read_file(d / "a" / "report.html"),
             Catch::Contains("Claims decided with more seeds (run --decide)"));
  CHECK(runj["decide"]["claims"] == dj["claims"]);
  {  // `octbench findings` adds the before -> after table of the folder's decide.json
    auto f = octbench("findings " + (d / "a").string() + " --reporter markdown");
    INFO(f.output);
    REQUIRE(f.rc == 0);
    CHECK_THAT(f.output,
               Catch::Contains("Claims decided with more seeds (run --decide)") &&
                   Catch::Contains("| MD beats M1 | " + claim["before"].get<std::string>()) &&
                   Catch::Contains("1 claims: before ") && Catch::Contains(": cells ") &&
                   Catch::Contains(" thread"));  // CPU, threads
    // and OpenBLAS's own threads, which --threads sets (0 recorded: no OpenBLAS)
    const auto first =
        read_json(d / "a" / "cells" / runj["cells"][0]["name"].get<std::string>() / "metrics.json");
    const int blas = first["provenance"].value("blas_threads", 0);
    if (blas > 0) CHECK_THAT(f.output, Catch::Contains("1 thread (OpenBLAS 1)"));
  }
  {  // without --decide-all only a claim inconclusive at the suite's seeds is targeted
    auto t = octbench("--threads 1 run " + (d / "s.toml").string() +
                      " --decide --max-seeds 4 --jobs 1 --no-cache --out " + (d / "t").string());
    INFO(t.output);
    REQUIRE(t.rc == 0);
    const auto tj = read_json(d / "t" / "decide.json");
    const auto& tc = tj["claims"][0];
    CHECK(tc["before"] == claim["before"]);
    if (claim["before"] == "inconclusive") {
      CHECK(tc["targeted"] == true);
      CHECK(tj["rounds"] == dj["rounds"]);
    } else {
      CHECK(tc["targeted"] == false);
      CHECK(tc["verdict"] == claim["before"]);
      CHECK(tj["rounds"].empty());
      CHECK_THAT(tc["why"].get<std::string>(), Catch::StartsWith("not targeted"));
      CHECK_THAT(t.output, Catch::Contains("(the suite's seeds; not targeted): MD beats M1"));
    }
  }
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
                      " --decide --decide-all --max-seeds 4 --jobs 2 --no-cache --out " +
                      (d / "j").string());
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
    auto b = octbench(
        "--threads 1 run " + (d / "s.toml").string() +
        " --decide --decide-all --max-seeds 4 --budget-hours 0.0000001 --jobs 1 --no-cache --out " +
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

TEST_CASE(
    "the before -> after table of --decide runs names each claim's course, its cells still "
    "learning and the power of a claim not decided",
    "[decide][findings]") {
  using octb::Finding;
  auto finding = [](const std::string& text, const std::string& metric, int seeds) {
    Finding f;
    f.text = text;
    f.metric = metric;
    for (int s = 1; s <= seeds; ++s) {
      octb::SeedDifference d;
      d.seed = s;
      d.better_cell = fmt::format("{}-better-s{}", text, s);
      d.worse_cell = fmt::format("{}-worse-s{}", text, s);
      f.seeds.push_back(d);
    }
    return f;
  };
  octb::DecidedRun r;
  r.suite = "paper-x";
  // decided at 5 of 6 seeds; seed 2's better cell and seed 6's worse cell still learn
  Finding a = finding("A", "position.mae", 6);
  a.still_learning.push_back({2, "A-better-s2", "position", 18, 18, 0, 0, 0});
  a.still_learning.push_back({6, "A-worse-s6", "position", 18, 18, 0, 0, 0});
  // stopped for futility, no effect at this scale
  Finding b = finding("B", "orientation.mae", 4);
  b.power = Finding::Power{};
  b.power->seeds = 0;
  b.power->effect = 0.012;
  b.power->sd = 0.2;
  // out of budget, 9 seeds for power
  Finding c = finding("C", "position.mae", 4);
  c.power = Finding::Power{};
  c.power->seeds = 9;
  c.power->effect = 5;
  c.power->sd = 6;
  c.power->cpu_hours = 1.25;
  r.findings.findings = {a, b, c};
  r.decide = nlohmann::json::parse(R"({"cpu_hours": 2.5, "claims": [
    {"text": "A", "before": "inconclusive", "verdict": "reproduced", "seeds": [1,2,3,4,5,6],
     "verdict_seeds": 5, "mean": 20.5, "p": 0.001, "level": 0.003, "cpu_hours": 1.5, "why": ""},
    {"text": "B", "before": "inconclusive", "verdict": "inconclusive", "seeds": [1,2,3,4],
     "verdict_seeds": 4, "mean": -0.012, "p": 0.9, "level": 0.0019, "cpu_hours": 0.5,
     "conditional_power": 0.002, "why": "futile: conditional power 0.2 % at 4 seeds, below 10 %"},
    {"text": "C", "before": "inconclusive", "verdict": "continue", "seeds": [1,2,3,4],
     "verdict_seeds": 4, "mean": 5, "p": 0.2, "level": 0.0019, "cpu_hours": 0.5,
     "conditional_power": 0.4, "why": "budget"},
    {"text": "D", "before": "reproduced", "verdict": "continue", "seeds": [1,2],
     "mean": 0, "p": 1, "level": 0, "cpu_hours": 0, "why": ""},
    {"text": "E", "before": "reproduced", "targeted": false, "verdict": "reproduced",
     "seeds": [1,2,3], "verdict_seeds": 3, "mean": 9, "p": 0.01, "level": 0.00135,
     "cpu_hours": 0, "why": "not targeted: the suite's seeds decided it"}]})");
  const auto t = octb::decided_table({r});
  REQUIRE(t.rows.size() == 5);
  CHECK(t.rows[0] == std::vector<std::string>{"paper-x", "A", "inconclusive", "reproduced", "5",
                                              "20.50 µm", "0.001 (0.003)", "1.50", "1 of 10", ""});
  CHECK(t.rows[1][3] == "inconclusive (futility stop)");
  CHECK(t.rows[1][5] == "-0.012 °");
  CHECK(t.rows[1][8] == "0 of 8");
  CHECK_THAT(t.rows[1][9], Catch::StartsWith("no effect at this scale: 0.012 ° against a seed "
                                             "spread of 0.200 °") &&
                               Catch::EndsWith("; conditional power 0.2 %"));
  CHECK(t.rows[2][3] == "undecided (budget)");
  CHECK(t.rows[2][9] ==
        "9 seeds for 80 % power at 5.00 µm (seed spread 6.00 µm), 1.2 CPU h more; conditional "
        "power 40.0 %");
  CHECK(t.rows[3][3] == "undecided (run not finished)");
  CHECK(t.rows[3][4] == "2");  // no verdict_seeds: all its seeds
  CHECK(t.rows[3][6] == "no look yet");
  CHECK(t.rows[3][8] == "");  // no finding of that text
  CHECK(t.rows[4][3] == "reproduced (the suite's seeds; not targeted)");
  CHECK(t.rows[4][5] == "");
  CHECK(t.rows[4][6] == "");
  REQUIRE(t.notes.size() == 3);
  CHECK_THAT(t.notes[0], Catch::StartsWith("5 claims: before 2 reproduced, 0 reversed, 3 "
                                           "inconclusive; after 2 reproduced, 0 reversed, 1 "
                                           "inconclusive, 2 undecided; 2.50 CPU hours"));
  CHECK_THAT(t.notes[1], Catch::StartsWith("paper-x: A: decided on cells still learning (1 of 10"));
  // a decide.json from before CPU time was kept: its hours are active seconds, and say so
  CHECK_THAT(t.notes[2], Catch::StartsWith("paper-x: CPU h: active seconds of the added cells"));
  // some cells with CPU time, some without: the note counts them
  r.decide["hours_measured"] = {{"cpu_time_cells", 3}, {"active_time_cells", 2}};
  const auto mixed = octb::decided_table({r});
  REQUIRE(mixed.notes.size() == 3);
  CHECK_THAT(mixed.notes[2], Catch::StartsWith("paper-x: CPU h: the training's process CPU time "
                                               "for 3 of the 5 added cells trained; for the "
                                               "other 2 "));
  // every cell with CPU time: nothing to say
  r.decide["hours_measured"] = {{"cpu_time_cells", 5}, {"active_time_cells", 0}};
  CHECK(octb::decided_table({r}).notes.size() == 2);
}
