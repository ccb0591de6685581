// Golden-file tests of the paper-layout tables: every suite in suites/paper/
// is expanded, its cells get made-up metrics, and the console, Markdown and
// LaTeX renderings are compared with tests/golden/ after masking the numbers
// (as approval tests mask timings). OCTB_UPDATE_GOLDEN=1 rewrites the files.
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>

#include "octbench/param.h"
#include "octbench/reporter.h"
#include "octbench/representation.h"
#include "octbench/run_results.h"
#include "octbench/suite.h"
#include "test_util.h"

namespace fs = std::filesystem;

namespace {

nlohmann::json stat(double mean, double sd) { return {{"mean", mean}, {"std", sd}}; }

// A run of `suite` whose cells have distinct, made-up metrics: cell i has
// position MAE 40 − 3·((i·7) mod 11) µm, so the best entries are not simply the first.
octb::RunRecord fake_run(const octb::Suite& s) {
  nlohmann::json run{{"schema_version", 1},
                     {"kind", "octbench.run"},
                     {"suite", s.name},
                     {"description", s.description},
                     {"scale", "smoke"},
                     {"tables", s.tables},
                     {"references", s.references},
                     {"cells", nlohmann::json::array()}};
  for (size_t i = 0; i < s.cells.size(); ++i) {
    const double f = static_cast<double>((i * 7) % 11);
    nlohmann::json m;
    m["n"] = 100;
    m["position"] = {{"unit", "um"},
                     {"mae", stat(40 - 3 * f, 10 + f)},
                     {"rmae", stat(0.05 - 0.003 * f, 0.02)},
                     {"acc", stat(0.99 + 0.0005 * f, 0)}};
    m["orientation"] = {{"unit", "deg"},
                        {"mae", stat(0.3 - 0.01 * f, 0.1)},
                        {"rmae", stat(0.04 - 0.001 * f, 0.01)},
                        {"acc", stat(0.98 + 0.001 * f, 0)}};
    m["nmse"] = 0.002 + 0.0001 * f;
    if (s.cells[i].method == "zhang_woern") m["failures"] = 3;
    run["cells"].push_back({{"name", s.cells[i].name},
                            {"key", s.cells[i].key},
                            {"seed", s.cells[i].train.seed},
                            {"status", "ok"},
                            {"metrics", m},
                            {"summary", nlohmann::json::object()}});
  }
  auto rec = octb::run_from_json(run, "fake run");
  octb::aggregate_run(rec);
  return rec;
}

std::string mask(const std::string& s) {
  static const std::regex number(R"([0-9]+(\.[0-9]+)?)");
  return std::regex_replace(s, number, "#");
}

void check_golden(const std::string& name, const std::string& text) {
  const fs::path golden = fs::path(OCTB_TEST_SOURCE_DIR) / "tests" / "golden" / name;
  const std::string masked = mask(text);
  if (std::getenv("OCTB_UPDATE_GOLDEN")) {
    fs::create_directories(golden.parent_path());
    std::ofstream(golden) << masked;
    return;
  }
  const std::string expected = octb_test::read_file(golden);
  if (expected != masked) {
    const fs::path received = fs::path(OCTB_TEST_BUILD_DIR) / "test-scratch" / (name + ".received");
    fs::create_directories(received.parent_path());
    std::ofstream(received) << masked;
    INFO("golden " << golden.string() << " differs; received " << received.string()
                   << " (OCTB_UPDATE_GOLDEN=1 rewrites the goldens)");
    CHECK(expected == masked);
  }
}

}  // namespace

TEST_CASE("every paper suite renders its table in the paper's layout", "[tables]") {
  const fs::path dir = fs::path(OCTB_TEST_SOURCE_DIR) / "suites" / "paper";
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().extension() == ".toml") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  REQUIRE(files.size() == 7);
  for (const auto& f : files) {
    INFO(f.string());
    auto s = octb::load_suite(f.string(), "smoke");
    REQUIRE(s.tables.size() >= 1);
    auto run = fake_run(s);
    auto tables = octb::layout_tables(run);
    REQUIRE(tables.size() == s.tables.size());
    for (const char* fmt : {"console", "markdown", "latex"}) {
      std::ostringstream out;
      octb::reporters().at(fmt).create()->report(run, out);
      const std::string ext = octb::reporters().at(fmt).extension;
      check_golden(f.stem().string() + "." + ext, out.str());
    }
  }
}

TEST_CASE("layout tables bold the best entry of each row", "[tables]") {
  auto s = octb::load_suite(
      (fs::path(OCTB_TEST_SOURCE_DIR) / "suites" / "paper" / "label_split.toml").string(), "smoke");
  auto run = fake_run(s);
  auto t = octb::layout_tables(run).at(0);
  // columns: 6d, 3d, 1d; cells in suite order 6d (f=0), 3d (f=7), 1d (f=3): 3d has the lowest MAE
  REQUIRE(t.header == std::vector<std::string>{"", "6D Label", "3D Label", "1D Label", "6D Label",
                                               "3D Label", "1D Label"});
  REQUIRE(t.rows.size() == 3);
  REQUIRE(t.rows[0][0] == "MAE");
  REQUIRE(t.bold[0] == std::vector<bool>{false, false, true, false, false, true, false});
  // aCC: the highest is best
  REQUIRE(t.rows[2][0] == "aCC");
  REQUIRE(t.bold[2] == std::vector<bool>{false, false, true, false, false, true, false});
  REQUIRE(t.rows[0][2].find("19.00 ± 17.00 µm") != std::string::npos);
}

TEST_CASE("table specs are validated with line and column", "[tables]") {
  auto d = octb_test::scratch_dir("tables-invalid");
  std::ofstream(d / "s.toml") << R"(name = "t"
[datasets.b]
simulate = { marker = "B", count = 20, split = [10, 0, 10], size = 32 }
[[cells]]
dataset = "b"
[[tables]]
columns = "colour"
[[tables]]
columns = "split"
order = ["3d"]
labels = ["a", "b"]
parts = ["speed"]
)";
  auto r = octb_test::octbench("run " + (d / "s.toml").string());
  REQUIRE(r.rc == 2);
  REQUIRE(r.output.find("s.toml:7:11: unknown column key 'colour'") != std::string::npos);
  REQUIRE(r.output.find("s.toml:11:10: 'labels' has 2 entries but 'order' has 1") !=
          std::string::npos);
  REQUIRE(r.output.find("s.toml:12:10: unknown part 'speed'") != std::string::npos);
}

TEST_CASE("report writes report.html with tables, curves and provenance", "[tables]") {
  auto d = octb_test::scratch_dir("tables-html");
  auto s = octb::load_suite(
      (fs::path(OCTB_TEST_SOURCE_DIR) / "suites" / "paper" / "baseline.toml").string(), "smoke");
  auto run = fake_run(s);
  run.provenance = {{"git_sha", "abc123"}};
  // a cell card gives the training time (the trainer's clock), not the cell's last resumed part
  run.cells[0].seconds = 12;
  run.cells[0].summary = {{"seconds", 4321.4}};
  fs::create_directories(d / "cells" / s.cells[0].name);
  std::ofstream(d / "cells" / s.cells[0].name / "curves.svg")
      << "<?xml version=\"1.0\"?>\n<svg id=\"curve-probe\"></svg>\n";
  std::ofstream(d / "run.json") << octb::to_json(run).dump();
  auto r = octb_test::octbench("report " + d.string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  const std::string html = octb_test::read_file(d / "report.html");
  REQUIRE(html.find("<!DOCTYPE html>") == 0);
  REQUIRE(html.find("Ours (Inception3D) vs Zhang &amp; Wörn") != std::string::npos);
  REQUIRE(html.find("<svg id=\"curve-probe\">") != std::string::npos);  // inlined, no <?xml
  REQUIRE(html.find("<?xml") == std::string::npos);
  REQUIRE(html.find("abc123") != std::string::npos);
  REQUIRE(html.find("3 volumes failed to register") != std::string::npos);
  CHECK(html.find("4321 s of training") != std::string::npos);
  // the scale as run (smoke here); "paper" would say it is the suite's settings as written
  CHECK(html.find("scale <b>" + run.scale + "</b>") != std::string::npos);
  CHECK(html.find("the suite's settings as written") == std::string::npos);
  {
    auto paper = run;
    paper.scale = "paper";
    const auto p = d / "paper";
    fs::create_directories(p);
    std::ofstream(p / "run.json") << octb::to_json(paper).dump();
    REQUIRE(octb_test::octbench("report " + p.string()).rc == 0);
    CHECK(octb_test::read_file(p / "report.html")
              .find("scale <b>paper</b> (the suite's settings as written)") != std::string::npos);
  }
  REQUIRE(html.find("class=\"best\"") != std::string::npos);
  // the paper's comparison figure: position and orientation MAE bars with their spread
  REQUIRE(html.find("<svg xmlns=\"http://www.w3.org/2000/svg\" class=\"bars\"") !=
          std::string::npos);
  const std::string fig = octb_test::read_file(d / "figure-1.svg");
  REQUIRE(fig.find("Position MAE (µm)") != std::string::npos);
  REQUIRE(fig.find("Orientation MAE (°)") != std::string::npos);
  REQUIRE(fig.find("Zhang &amp; Wörn") != std::string::npos);
  size_t bars = 0;
  for (size_t at = fig.find("<rect x="); at != std::string::npos; at = fig.find("<rect x=", at + 1))
    ++bars;
  REQUIRE(bars == 4);  // two methods × two parts
  // a run none of whose cells has ended: the table says so, and no figure of empty axes
  {
    auto none = run;
    for (auto& c : none.cells) {
      c.status = "missing";
      c.error = "not run";
      c.metrics.reset();
    }
    const auto p = d / "none";
    fs::create_directories(p);
    std::ofstream(p / "run.json") << octb::to_json(none).dump();
    auto rn = octb_test::octbench("report " + p.string());
    INFO(rn.output);
    REQUIRE(fs::exists(p / "report.html"));
    CHECK(octb_test::read_file(p / "report.html").find("class=\"bars\"") == std::string::npos);
    CHECK_FALSE(fs::exists(p / "figure-1.svg"));
  }
}

TEST_CASE("the run record's JSON mapping round-trips and keeps fields it does not model",
          "[tables]") {
  auto s = octb::load_suite(
      (fs::path(OCTB_TEST_SOURCE_DIR) / "suites" / "paper" / "label_split.toml").string(), "smoke");
  auto rec = fake_run(s);
  auto j = octb::to_json(rec);
  j["merged_from"] = {"/a", "/b"};  // a field of a later version, at every level
  j["cells"][0]["note"] = "kept";
  j["cells"][0]["metrics"]["extra_figure"] = 3;
  const auto back = octb::run_from_json(j, "run.json");
  CHECK(octb::to_json(back) == j);
  REQUIRE(back.groups.size() == rec.groups.size());
  const auto* mae = back.groups[0].find("position", "mae");
  REQUIRE(mae);
  CHECK(mae->n == 1);
  CHECK(mae->sample_std.has_value());
  CHECK(back.cells[0].metrics->find("orientation", "acc"));
  // a wrong type is an error naming the file and the field
  j["groups"][1]["best"] = "yes";
  CHECK_THROWS_WITH(octb::run_from_json(j, "run.json"),
                    Catch::Contains("run.json: groups[1].best must be true or false"));
}

TEST_CASE("the per-configuration table names the parameters that tell its rows apart", "[tables]") {
  // two Inception3D configurations that differ only in their long-range link
  const auto group = [](const std::string& link) {
    octb::GroupResult g;
    g.key = {
        {"dataset", "markerA"},
        {"architecture", "inception"},
        {"representation", "vol"},
        {"split", "3d"},
        {"params",
         {{"architecture", {{"name", "inception"}, {"params", {{"link", link}, {"width", 0.25}}}}},
          {"representation", {{"name", "vol"}, {"params", {{"size", 32}}}}}}}};
    return g;
  };
  octb::RunRecord run;
  run.groups = {group("residual"), group("none")};
  auto t = octb::result_table(run);
  REQUIRE(t.header.size() > 4);
  CHECK(t.header[4] == "params");
  CHECK(t.rows[0][4] == "link=residual");  // width and size are the same in both: not shown
  CHECK(t.rows[1][4] == "link=none");
  CHECK(t.rows[0].size() == t.header.size());
  run.groups = {group("residual"), group("residual")};
  t = octb::result_table(run);
  CHECK(std::find(t.header.begin(), t.header.end(), "params") == t.header.end());
}

TEST_CASE("the NLL and UCE get a table of their own, the lowest of each column bold",
          "[tables][uncertainty]") {
  // a plain configuration (no variances), a Gaussian one over 3 seeds and an ensemble
  const auto group = [](const std::string& unc, double nmse, double nll, double uce) {
    octb::GroupResult g;
    g.key = {{"dataset", "needle"},     {"method", "cnn"}, {"architecture", "densenet3d"},
             {"representation", "vol"}, {"split", "6d"},   {"params", {{"split", "6d"}}}};
    if (!unc.empty()) g.key["params"]["uncertainty"] = g.key["uncertainty"] = unc;  // as run.json
    octb::Statistic n;
    n.mean = nmse;
    n.n = 3;
    g.nmse = n;
    if (nll != 0) {
      octb::Statistic a, b;
      a.mean = nll, a.std = 0.041, a.n = 3;
      b.mean = uce, b.n = 1;
      g.uncertainty["nll"] = a;
      g.uncertainty["uce"] = b;
    }
    return g;
  };
  octb::RunRecord run;
  run.suite = "u";
  run.groups = {group("", 0.0005, 0, 0), group("gaussian", 0.000548, -5.661, 0.03205),
                group("ensemble", 0.000439, -5.666, 0.03542)};
  // the per-configuration table as the reporters show it has no NLL column; the CSV's has
  const auto plain = octb::result_table(run, false);
  CHECK(std::find(plain.header.begin(), plain.header.end(), "NLL") == plain.header.end());
  const auto full = octb::result_table(run);
  CHECK(std::find(full.header.begin(), full.header.end(), "NLL") != full.header.end());
  const auto u = octb::uncertainty_table(run);
  REQUIRE(u);
  CHECK(u->title == "u: predictive uncertainty per configuration");
  const auto col = [&](const std::string& name) {
    return static_cast<size_t>(std::find(u->header.begin(), u->header.end(), name) -
                               u->header.begin());
  };
  REQUIRE(col("UCE ×100") < u->header.size());
  REQUIRE(col("params") < u->header.size());
  REQUIRE(u->rows.size() == 2);  // the plain configuration predicts no variances
  CHECK(u->rows[0][col("params")] == "uncertainty=gaussian");
  CHECK(u->rows[0][col("NLL")] == "-5.661 ± 0.041");
  CHECK(u->rows[0][col("UCE ×100")] == "3.205");  // × 100, as Laves et al.'s logs
  // lower is better in every column: the ensemble's nMSE and NLL, the Gaussian's UCE
  CHECK(u->bold[1][col("nMSE")]);
  CHECK_FALSE(u->bold[0][col("nMSE")]);
  CHECK(u->bold[1][col("NLL")]);
  CHECK(u->bold[0][col("UCE ×100")]);
  CHECK_FALSE(u->bold[1][col("UCE ×100")]);
  // every reporter's tables: the per-configuration one, then this one
  const auto all = octb::all_tables(run);
  REQUIRE(all.size() >= 2);
  CHECK(all[1].title == u->title);
  // a run without variances has no such table
  run.groups = {group("", 0.0005, 0, 0)};
  CHECK_FALSE(octb::uncertainty_table(run));
}

TEST_CASE("the params column shows a 0 that stands for a derived value by its meaning",
          "[tables]") {
  // vol's depth 0 is size/4 (ParamSpec::zero_means): "depth=0" would read as no depth at all
  const auto group = [](int64_t depth) {
    octb::GroupResult g;
    g.key = {{"dataset", "needle"},
             {"method", "cnn"},
             {"architecture", "inception"},
             {"representation", "vol"},
             {"split", "6d"},
             {"params",
              {{"architecture", {{"name", "inception"}, {"params", {{"width", 0.25}}}}},
               {"representation", {{"name", "vol"}, {"params", {{"size", 64}, {"depth", depth}}}}},
               {"split", "6d"}}}};
    return g;
  };
  octb::RunRecord run;
  run.groups = {group(0), group(32)};
  const auto t = octb::result_table(run);
  REQUIRE(t.header.size() > 4);
  CHECK(t.header[4] == "params");
  CHECK(t.rows[0][4] == "depth=size/4");
  CHECK(t.rows[1][4] == "depth=32");
  // the registry says so too (`octbench list --json`)
  const auto* vol = octb::representations().find("vol");
  REQUIRE(vol);
  bool found = false;
  for (const auto& p : vol->params)
    if (p.name == "depth") {
      found = true;
      CHECK(octb::to_json(p).at("zero_means") == "size/4");
    }
  CHECK(found);
}

TEST_CASE("the per-configuration table gives each configuration's hours of training", "[tables]") {
  octb::RunRecord run;
  run.provenance = {{"cpu", "Test CPU"}};
  const auto cell = [](std::string name, double cell_s, nlohmann::json summary) {
    octb::CellResult c;
    c.name = std::move(name);
    c.status = "ok";
    c.seconds = cell_s;
    c.summary = std::move(summary);
    return c;
  };
  // the trainer's clock (3,600 s + 1,800 s) over the cell's wall time of its last resumed part
  run.cells = {cell("a-s1", 100, {{"seconds", 3600}}), cell("a-s2", 1800, {{"seconds", 1800}}),
               cell("ens", 36, nlohmann::json::object())};
  run.cells.push_back(cell("a-s3", 7200, {{"seconds", 7200}}));
  run.cells.back().status = "failed";  // a failed seed costs nothing in the table
  octb::GroupResult a, e;
  a.key = {{"dataset", "d"}, {"architecture", "inception"}};
  a.cells = {"a-s1", "a-s2", "a-s3"};
  e.key = {{"dataset", "d"}, {"architecture", "inception"}, {"ensemble", {"a-s1", "a-s2"}}};
  e.cells = {"ens"};
  run.groups = {a, e};
  const auto t = octb::result_table(run);
  REQUIRE(t.header.back() == "hours");
  CHECK(t.rows[0].back() == "1.50");
  CHECK(t.rows[1].back() == "0.01");  // an ensemble: its evaluation
  CHECK(std::any_of(t.notes.begin(), t.notes.end(), [](const std::string& n) {
    return n.find("hours:") == 0 && n.find("Test CPU") != std::string::npos;
  }));
}
