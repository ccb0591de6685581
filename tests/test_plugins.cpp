#include <fmt/format.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "octbench/plugin_api.h"
#include "test_util.h"

using octb_test::octbench;

TEST_CASE("loader refuses a missing file", "[plugins]") {
  auto r = octbench("--plugin /nonexistent/x.so list");
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("cannot load plugin '/nonexistent/x.so': no such file"));
}

TEST_CASE("loader refuses a file that is not a shared library", "[plugins]") {
  auto d = octb_test::scratch_dir("plugin-not-elf");
  auto f = d / "fake.so";
  {
    FILE* fp = fopen(f.c_str(), "w");
    fputs("not an ELF file", fp);
    fclose(fp);
  }
  auto r = octbench("--plugin " + f.string() + " list");
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("cannot load plugin '" + f.string() + "'"));
}

TEST_CASE("loader refuses a library without the entry point", "[plugins]") {
  auto r = octbench(std::string("--plugin ") + OCTB_BAD_NO_ENTRY_SO + " list");
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("plugin entry point 'octbench_plugin_info' not found in"));
}

TEST_CASE("loader refuses a wrong API version", "[plugins]") {
  auto r = octbench(std::string("--plugin ") + OCTB_BAD_API_SO + " list");
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("wrong API version on plugin 'from_the_future'"));
  CHECK_THAT(r.output,
             Catch::Contains(fmt::format("got {}, supported {}", OCTB_PLUGIN_API_VERSION + 98,
                                         OCTB_PLUGIN_API_VERSION)));
}

TEST_CASE("loader refuses a name collision and names both registrants", "[plugins]") {
  auto r = octbench(std::string("--plugin ") + OCTB_BAD_COLLISION_SO + " list");
  CHECK(r.rc == 2);
  CHECK_THAT(r.output,
             Catch::Contains("plugin 'collider' refused: duplicate architecture 'inception': "
                             "registered by built-in (plugins/architectures/inception.cpp) and "
                             "again by plugin 'collider'"));
}

TEST_CASE("OCTBENCH_PLUGIN_PATH names a missing directory", "[plugins]") {
  auto r =
      octb_test::run(std::string("OCTBENCH_PLUGIN_PATH=/nonexistent/dir ") + OCTB_BINARY + " list");
  CHECK(r.rc == 2);
  CHECK_THAT(r.output,
             Catch::Contains("OCTBENCH_PLUGIN_PATH: '/nonexistent/dir' is not a directory"));
}

// Needs the example plugin built by the example_plugin_build test (fixture).
TEST_CASE("the example plugin builds out of tree, loads and is listed", "[example]") {
  const std::string so = OCTB_EXAMPLE_PLUGIN_SO;
  REQUIRE(std::filesystem::exists(so));
  auto r = octbench("--plugin " + so + " list architectures --json --params");
  REQUIRE(r.rc == 0);
  auto j = nlohmann::json::parse(r.output);
  bool found = false;
  for (const auto& a : j.at("architectures"))
    if (a.at("name") == "plain_cnn") {
      found = true;
      CHECK_THAT(a.at("origin").get<std::string>(), Catch::Contains("plugin 'plain_cnn'"));
      CHECK(a.at("parameter_count").get<int64_t>() > 0);
    }
  CHECK(found);
  CHECK(j.at("plugins").at(0).at("name") == "plain_cnn");

  SECTION("the same file twice is refused") {
    auto r2 = octbench("--plugin " + so + " --plugin " + so + " list");
    CHECK(r2.rc == 2);
    CHECK_THAT(r2.output, Catch::Contains("is already loaded (as 'plain_cnn'): give it once"));
  }
  SECTION("a copy under another path is refused by plugin name") {
    auto d = octb_test::scratch_dir("plugin-copy");
    std::filesystem::copy_file(so, d / "copy.so");
    auto r2 = octbench("--plugin " + so + " --plugin " + (d / "copy.so").string() + " list");
    CHECK(r2.rc == 2);
    CHECK_THAT(r2.output, Catch::Contains("plugin name 'plain_cnn' from"));
  }
  SECTION("the plugin architecture trains through the same path as the built-ins") {
    auto data = octb_test::small_dataset("resume", 72, "48,12,12", 2);
    auto d = octb_test::scratch_dir("plugin-train");
    auto r2 = octbench("--plugin " + so + " --threads 2 train --dataset " + data +
                       " --architecture plain_cnn --arch-param base_width=8 --representation m3 "
                       "--repr-param size=32"
                       " --split 6d --epochs 2 --out " +
                       d.string());
    INFO(r2.output);
    CHECK(r2.rc == 0);
    CHECK(std::filesystem::exists(d / "metrics.json"));
    auto e = octbench("--plugin " + so + " evaluate --model " + d.string() + " --dataset " + data);
    CHECK(e.rc == 0);
  }
  SECTION("OCTBENCH_PLUGIN_PATH loads every .so in a directory") {
    auto d = octb_test::scratch_dir("plugin-dir");
    std::filesystem::copy_file(so, d / "plain_cnn.so");
    auto r2 = octb_test::run("OCTBENCH_PLUGIN_PATH=" + d.string() + " " + OCTB_BINARY +
                             " list architectures");
    CHECK(r2.rc == 0);
    CHECK_THAT(r2.output, Catch::Contains("plain_cnn"));
  }
}

TEST_CASE("a metric registered by a plugin is a column of the tables", "[example]") {
  const std::string so = OCTB_EXAMPLE_PLUGIN_SO;
  REQUIRE(std::filesystem::exists(so));
  auto d = octb_test::scratch_dir("plugin-metric-column");
  std::ofstream(d / "s.toml") << octb_test::tiny_suite_head("metric_column",
                                                            "metrics = [\"mae\", \"max_ae\"]\n") +
                                     R"([[cells]]
dataset = "b"
architecture = ["plain_cnn", "inception"]
representation = "md"
architecture_params = { width = 0.25 }
[[tables]]
title = "by architecture"
columns = "architecture"
[[tables]]
title = "the plugin's metric alone"
columns = "architecture"
metrics = ["max_ae"]
)";
  const auto out = d / "run";
  auto r = octbench("--plugin " + so + " --threads 2 run " + (d / "s.toml").string() +
                    " --jobs 1 --no-cache --reporter markdown --out " + out.string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  // the one-row-per-configuration table: MAE and the plugin's column, per part
  CHECK_THAT(r.output, Catch::Contains("pos. MAE (µm) | pos. max AE (µm) | orient. MAE (°) | "
                                       "orient. max AE (°) | nMSE"));
  CHECK_THAT(r.output, !Catch::Contains("pos. rMAE"));
  // the layout tables: one row per metric, the second table the plugin's alone
  const std::string md = octb_test::read_file(out / "table.md");
  CHECK_THAT(md, Catch::Contains("| max AE |"));
  const auto run = nlohmann::json::parse(octb_test::read_file(out / "run.json"));
  CHECK(run.at("table_metrics") == nlohmann::json({"mae", "max_ae"}));
  CHECK(run.at("groups").at(0).at("position").contains("max_ae"));
  // read back without the plugin: the column stays, labelled with the metric's name
  auto rep = octbench("report " + out.string() + " --reporter markdown");
  INFO(rep.output);
  CHECK(rep.rc == 0);
  CHECK_THAT(rep.output, Catch::Contains("pos. max_ae"));
  // a suite naming a metric nobody registered: refused at its line and column
  std::ofstream(d / "bad.toml") << "name = \"bad\"\nmetrics = [\"mae\", \"maxx\"]\n"
                                   "[datasets.b]\nsimulate = { marker = \"B\" }\n[[cells]]\n"
                                   "dataset = \"b\"\n";
  auto bad = octbench("run " + (d / "bad.toml").string() + " --out " + (d / "bad").string());
  CHECK(bad.rc == 2);
  CHECK_THAT(bad.output, Catch::Contains("bad.toml:2:") && Catch::Contains("maxx"));
  CHECK_FALSE(std::filesystem::exists(d / "bad"));
}

// Needs the DenseNet3D plugin built by the densenet3d_plugin_build test (fixture).
TEST_CASE("the DenseNet3D plugin conforms and runs in a suite cell", "[example]") {
  const std::string so = OCTB_DENSENET3D_SO;
  REQUIRE(std::filesystem::exists(so));
  auto r = octbench("check-plugin " + so);
  INFO(r.output);
  CHECK(r.rc == 0);
  CHECK_THAT(r.output, Catch::Contains("conforms"));
  r = octbench("--plugin " + so + " list architectures --json --params");
  REQUIRE(r.rc == 0);
  auto j = nlohmann::json::parse(r.output);
  int64_t params = 0;
  for (const auto& a : j.at("architectures"))
    if (a.at("name") == "densenet3d") params = a.at("parameter_count").get<int64_t>();
  CHECK(params == 1325739);  // defaults: growth 24, 4 layers per block, width 1
  const auto d = octb_test::scratch_dir("densenet3d-suite");
  const auto data = octb_test::small_dataset("resume", 72, "48,12,12", 2);
  std::ofstream(d / "s.toml") << "name = \"d\"\n[training]\nepochs = 1\n[datasets.b]\nfile = \""
                              << data
                              << "\"\n[[cells]]\ndataset = \"b\"\narchitecture = { name = "
                                 "\"densenet3d\", width = 0.25, block_layers = 2 }\n"
                                 "representation = \"vol\"\nsplit = \"6d\"\n";
  r = octbench("--plugin " + so + " --threads 2 run " + (d / "s.toml").string() + " --out " +
               (d / "run").string());
  INFO(r.output);
  CHECK(r.rc == 0);
  CHECK_THAT(r.output, Catch::Contains("densenet3d"));
  // without the plugin the suite names the problem
  r = octbench("run " + (d / "s.toml").string() + " --out " + (d / "run2").string());
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("unknown architecture 'densenet3d'"));
}
