// What a user sees: train's defaults follow the dataset as suites do, what is
// trained is said at the start, a dataset without a test split trains, and
// the training curves name their networks (issue: what a user sees).
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "octbench/architecture.h"
#include "octbench/op_profile.h"
#include "test_util.h"

namespace fs = std::filesystem;

TEST_CASE("train follows the dataset's size, as suites do, and says what it trains", "[cli]") {
  const auto data = octb_test::small_dataset("b32-user", 24, "16,4,4");
  auto d = octb_test::scratch_dir("user-train-size");
  auto r =
      octb_test::octbench("--threads 2 train --dataset " + data + " --out " + (d / "t").string() +
                          " --architecture resnet_a --arch-param width=0.25 --epochs 1");
  INFO(r.output);
  REQUIRE(r.rc == 0);
  auto m = nlohmann::json::parse(octb_test::read_file(d / "t" / "model" / "method.json"));
  CHECK(
      m["input_shape"] ==
      nlohmann::json::array({1, 8, 32, 32}));  // the dataset's 32, not the Vol default 64 x 64 x 16
  CHECK_THAT(
      r.output,
      Catch::Contains("network 0 (position): resnet_a on vol input 1 x 8 x 32 x 32 (volume)") &&
          Catch::Contains("parameters, 16 training / 4 validation volumes") &&
          Catch::Contains("network 1 (orientation)"));
  const auto curves = octb_test::read_file(d / "t" / "curves.svg");
  CHECK_THAT(curves, Catch::Contains("viewBox=\"0 0 720 420\"") &&
                         Catch::Contains(">position train<") &&
                         Catch::Contains(">orientation val<"));
  CHECK(curves.find("net 0") == std::string::npos);
}

TEST_CASE(
    "train on a dataset without a test split trains, saves the model and says nothing was "
    "evaluated",
    "[cli]") {
  auto d = octb_test::scratch_dir("user-no-test");
  auto r = octb_test::octbench(
      "--threads 2 simulate --marker B --size 32x32x32 --count 20 --split 16,4,0 --seed 5 --out " +
      (d / "notest.h5").string());
  REQUIRE(r.rc == 0);
  r = octb_test::octbench("--threads 2 train --dataset " + (d / "notest.h5").string() + " --out " +
                          (d / "t").string() +
                          " --architecture resnet_a --arch-param width=0.25 --epochs 1");
  INFO(r.output);
  CHECK(r.rc == 0);
  CHECK_THAT(r.output, Catch::Contains("has no test split, so nothing was evaluated"));
  CHECK(fs::exists(d / "t" / "model" / "method.json"));
  auto m = nlohmann::json::parse(octb_test::read_file(d / "t" / "metrics.json"));
  CHECK(m["evaluated"] == false);
  // a suite cell needs a test split: refused before training
  std::ofstream(d / "s.toml")
      << "[datasets.n]\nfile = \"" << (d / "notest.h5").string()
      << "\"\n[[cells]]\ndataset = \"n\"\narchitecture = \"resnet_a\"\ntraining = {epochs = 1}\n";
  r = octb_test::octbench("--threads 2 run " + (d / "s.toml").string() + " --out " +
                          (d / "run").string());
  CHECK(r.rc == 1);
  CHECK_THAT(r.output, Catch::Contains("has an empty test split"));
  CHECK_FALSE(fs::exists(d / "run" / "cells" / "n-resnet_a-vol-3d-s1" / "checkpoint-0.pt"));
}

TEST_CASE(
    "report.html in a real browser: every chart inside its card, tables present, a screenshot",
    "[browser]") {
  const auto data = octb_test::small_dataset("b32-user", 24, "16,4,4");
  auto d = octb_test::scratch_dir("user-browser");
  std::ofstream(d / "s.toml") << "name = \"browser\"\n[datasets.b]\nfile = \"" << data
                              << "\"\n[[cells]]\ndataset = \"b\"\narchitecture = \"resnet_a\"\n"
                                 "architecture_params = {width = 0.25}\ntraining = {epochs = 3}\n"
                                 "[[cells]]\ndataset = \"b\"\nmethod = "
                                 "\"zhang_woern\"\nmethod_params = {reference = \"scan\"}\n"
                                 // a title too long for the chart at 14 px (108 characters
                                 // over two 380 px panels): the chart shrinks its font
                                 "[[tables]]\ntitle = \"CNN vs baseline on marker B: position "
                                 "and orientation MAE, rMAE and aCC by method, at a quarter of "
                                 "the width\"\ncolumns = \"method\"\n";
  auto r = octb_test::octbench("--threads 2 run " + (d / "s.toml").string() + " --out " +
                               (d / "run").string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  r = octb_test::run("bash " + std::string(OCTB_TEST_SOURCE_DIR) + "/scripts/browser-check.sh " +
                     (d / "run").string() + " " + (d / "report.png").string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  // the [[tables]] figure (position and orientation panels in one chart) and the CNN's curves
  CHECK_THAT(r.output, Catch::Contains("layout-check: ok, 2 charts, 2 tables"));
  CHECK(fs::file_size(d / "report.png") > 10000);
}

TEST_CASE("provenance names the kernels' instruction sets: CPU flags and oneDNN's ISA", "[cli]") {
  auto d = octb_test::scratch_dir("user-provenance");
  auto r = octb_test::octbench("list --json");
  REQUIRE(r.rc == 0);
  const auto data = octb_test::small_dataset("b32-user", 24, "16,4,4");
  r = octb_test::octbench("--threads 2 train --dataset " + data + " --out " + (d / "t").string() +
                          " --method zhang_woern --method-param reference=scan");
  INFO(r.output);
  REQUIRE(r.rc == 0);
  auto m = nlohmann::json::parse(octb_test::read_file(d / "t" / "metrics.json"));
  const auto& p = m["provenance"];
  REQUIRE(p["cpu_flags"].is_array());
  CHECK(p["cpu_flags"].size() > 0);  // every x86-64 CPU that runs LibTorch has sse4_2 at least
  CHECK(p["onednn_isa"].is_string());
  CHECK(p["onednn_isa"] != "");
}

// The per-configuration table of a 3-seed run (mean ± std [±ci] in seven
// columns, a params column, the hours) was wider than a 1,400 px page; the
// page's check now says so.
TEST_CASE("report.html keeps a 3-seed per-configuration table within a 1400 px page", "[browser]") {
  auto d = octb_test::scratch_dir("user-browser-wide");
  nlohmann::json run{{"schema_version", 2}, {"suite", "wide"}, {"scale", "lite"}};
  run["cells"] = nlohmann::json::array();
  int k = 0;
  for (const char* ds : {"markerA", "markerB"})
    for (const char* arch : {"inception", "resnet_a", "resnet_b", "resnext"})
      for (int seed = 1; seed <= 3; ++seed, ++k) {
        nlohmann::json m;
        for (const char* part : {"position", "orientation"})
          for (const char* x : {"mae", "rmae", "acc"})
            m[part][x] = {{"mean", 100.0 + 37.0 * ((k * 7 + seed) % 9)}, {"std", 123.45}};
        m["nmse"] = 0.01 * (1 + k % 5);
        // a params column: vol's depth differs, and one architecture has MC dropout
        nlohmann::json key{
            {"dataset", ds},
            {"method", "cnn"},
            {"architecture", arch},
            {"representation", "vol"},
            {"split", "3d"},
            {"params",
             {{"representation",
               {{"name", "vol"},
                {"params", {{"size", 32}, {"depth", std::string(arch) == "inception" ? 16 : 0}}}}},
              {"split", "3d"}}}};
        if (std::string(arch) == "resnext")
          key["params"]["uncertainty"] = key["uncertainty"] = "mc_dropout";
        run["cells"].push_back(
            {{"name", std::string(ds) + "-" + arch + "-vol-3d-s" + std::to_string(seed)},
             {"key", key},
             {"seed", seed},
             {"status", "ok"},
             {"metrics", m}});
      }
  fs::create_directories(d / "run");
  std::ofstream(d / "run" / "run.json") << run.dump();
  auto r = octb_test::octbench("report " + (d / "run").string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  CHECK_THAT(r.output, Catch::Contains("[±"));  // several seeds: the CI is printed
  // a params cell may wrap between its parameters and after a name's "="
  CHECK_THAT(octb_test::read_file(d / "run" / "report.html"),
             Catch::Contains("uncertainty=<wbr>mc_dropout, depth=<wbr>size/4"));
  r = octb_test::run("bash " + std::string(OCTB_TEST_SOURCE_DIR) + "/scripts/browser-check.sh " +
                     (d / "run").string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  CHECK_THAT(r.output, Catch::Contains("layout-check: ok, 0 charts, 1 tables"));
}

// The demo's findings table (a claim's text is 76 characters) was wider than
// a 1,366 px window (a common laptop screen); a long text now wraps.
TEST_CASE(
    "the demo at its smoke scale: three cells, the findings, a report within a 1366 px window",
    "[browser]") {
  auto d = octb_test::scratch_dir("user-demo");
  auto r = octb_test::octbench("--threads 2 run " + std::string(OCTB_TEST_SOURCE_DIR) +
                               "/suites/quick.toml --scale smoke --out " + (d / "run").string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  CHECK_THAT(r.output, Catch::Contains("suite quick (3 cells)") &&
                           Catch::Contains("markerB  zhang_woern") &&
                           Catch::Contains("findings: ") && Catch::Contains(" of 3 reproduced"));
  r = octb_test::run("BROWSER_WIDTH=1366 bash " + std::string(OCTB_TEST_SOURCE_DIR) +
                     "/scripts/browser-check.sh " + (d / "run").string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  // the [[tables]] figure (position and orientation panels in one chart) and the CNN's curves
  CHECK_THAT(r.output, Catch::Contains("layout-check: ok, 2 charts, 2 tables"));
}

TEST_CASE("peak times every convolution of the architecture and a GEMM, in fp32 (and bf16)",
          "[cli]") {
  auto d = octb_test::scratch_dir("peak");
  auto r = octb_test::octbench(
      "--threads 2 peak --gemm 64 --size 32 --width 0.1 --batch 2 "
      "--reps 2 --json " +
      (d / "peak.json").string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  auto j = nlohmann::json::parse(octb_test::read_file(d / "peak.json"));
  CHECK(j["kind"] == "octbench.peak");
  CHECK(j["gemm"]["fp32"]["gflops"].get<double>() > 0);
  // the trace found every Conv3d module the network holds
  auto net =
      octb::make_network("inception", {octb::Layout::Volume, 1, {8, 32, 32}}, 3, {{"width", 0.1}});
  int convs = 0;
  for (const auto& m : net->modules(/*include_self=*/false))
    if (dynamic_cast<torch::nn::Conv3dImpl*>(m.get())) ++convs;
  REQUIRE(convs > 10);
  CHECK(j["network"]["convolutions"] == convs);
  const auto& fp32 = j["convolutions"]["fp32"];
  int counted = 0;
  for (const auto& s : fp32["shapes"]) counted += s["count"].get<int>();
  CHECK(counted == convs);
  CHECK(fp32["gflop_per_pass"].get<double>() > 0);
  for (const char* pass : {"forward", "backward_data", "backward_weights"})
    CHECK(fp32["passes"][pass]["gflops"].get<double>() > 0);
  r = octb_test::octbench("peak --architecture nope");
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("nope"));
}

TEST_CASE("the operator profile attributes self time to the phase it ran in", "[cli]") {
  using octb::operator_class;
  CHECK(operator_class("aten::cat") == "concatenation");
  CHECK(operator_class("aten::mkldnn_convolution") == "convolution");
  CHECK(operator_class("aten::convolution_backward") == "convolution");
  CHECK(operator_class("aten::native_batch_norm_backward") == "batch norm");
  CHECK(operator_class("aten::max_pool3d_with_indices") == "pooling");
  CHECK(operator_class("aten::constant_pad_nd") == "padding");
  CHECK(operator_class("ConvolutionBackward0") == "autograd nodes");
  auto a = torch::randn({256, 256}), b = torch::randn({256, 256});
  std::vector<octb::OpProfile::Entry> e;
  {
    octb::OpProfile prof;
    CHECK_THROWS_WITH(octb::OpProfile(), Catch::Contains("already active"));
    prof.set_phase("joining");
    for (int i = 0; i < 3; ++i) (void)torch::cat({a, b});
    prof.set_phase("multiplying");
    (void)torch::mm(a, b);
    e = prof.entries();
  }
  auto find = [&](const std::string& phase, const std::string& op) {
    for (const auto& x : e)
      if (x.phase == phase && x.op == op) return x;
    return octb::OpProfile::Entry{};
  };
  CHECK(find("joining", "aten::cat").calls == 3);
  CHECK(find("joining", "aten::cat").self_s > 0);
  CHECK(find("multiplying", "aten::mm").calls == 1);
  CHECK(find("joining", "aten::mm").calls == 0);
  {
    octb::OpProfile again;  // the first one is gone: a new one may start, and starts empty
    CHECK(again.entries().empty());
  }
}

TEST_CASE("peak --profile-steps splits a whole training step by phase and operator class",
          "[cli]") {
  auto d = octb_test::scratch_dir("peak-profile");
  auto r = octb_test::octbench(
      "--threads 2 peak --gemm 64 --size 32 --width 0.1 --batch 2 --skip-convolutions "
      "--profile-steps 3 --warmup-steps 1 --json " +
      (d / "peak.json").string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  CHECK_THAT(r.output, Catch::Contains("training step, fp32 (batch 2, 3 steps after 1 untimed)"));
  auto j = nlohmann::json::parse(octb_test::read_file(d / "peak.json"));
  CHECK_FALSE(j.contains("convolutions"));
  const auto& p = j["training_step"]["fp32"];
  const auto& c = p["classes"];
  CHECK(c["convolution"]["forward"].get<double>() > 0);
  CHECK(c["convolution"]["backward"].get<double>() > 0);
  CHECK(c["batch norm"]["forward"].get<double>() > 0);
  CHECK(c["concatenation"]["forward"].get<double>() > 0);   // Inception's branches
  CHECK(c["element-wise"]["optimizer"].get<double>() > 0);  // Adam's updates
  CHECK(c["element-wise"]["ema"].get<double>() > 0);
  // the classes, the part outside any operator included, add up to the step
  double total = 0;
  for (const auto& [k, v] : c.items()) total += v["total"].get<double>();
  const double step = p["step_s"][0].get<double>();
  CHECK(total == Approx(step).epsilon(0.05));
  CHECK(p["convolution_gflops"]["forward"].get<double>() > 0);
}

TEST_CASE("a bad option or option value is bad input: exit 2, the option named", "[cli]") {
  auto r = octb_test::octbench("evaluate --model m --dataset d.h5 --inference fast");
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("--inference") && Catch::Contains("fast"));
  r = octb_test::octbench("peak --reps many");
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("--reps"));
  r = octb_test::octbench("peak --no-such-option");
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("--no-such-option"));
  CHECK(octb_test::octbench("peak --help").rc == 0);
}
