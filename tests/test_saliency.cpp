// Guided backpropagation and `octbench saliency`.
#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "octbench/architecture.h"
#include "octbench/error.h"
#include "octbench/frozen_network.h"
#include "octbench/layers.h"
#include "octbench/trainer.h"
#include "test_util.h"

namespace fs = std::filesystem;

TEST_CASE("without ReLUs the guided map equals the plain gradient", "[saliency]") {
  torch::manual_seed(1);
  auto w = torch::randn({5, 8});
  auto x = torch::randn({8});
  auto grad = [&](bool guided) {
    auto xi = x.clone().requires_grad_(true);
    std::unique_ptr<octb::GuidedBackprop> g;
    if (guided) g = std::make_unique<octb::GuidedBackprop>();
    torch::matmul(w, xi).sum().backward();  // no ReLU anywhere
    return xi.grad().clone();
  };
  REQUIRE(torch::equal(grad(true), grad(false)));
}

TEST_CASE("guided ReLU passes only positive gradients to positive inputs", "[saliency]") {
  torch::manual_seed(2);
  auto x = torch::randn({64});
  auto w = torch::randn({64});  // mixed signs: plain gradients are negative in places
  auto run = [&](bool guided) {
    auto xi = x.clone().requires_grad_(true);
    std::unique_ptr<octb::GuidedBackprop> g;
    if (guided) g = std::make_unique<octb::GuidedBackprop>();
    REQUIRE(octb::GuidedBackprop::active() == guided);
    (octb::relu(xi) * w).sum().backward();
    return xi.grad().clone();
  };
  auto plain = run(false), guided = run(true);
  REQUIRE(!octb::GuidedBackprop::active());  // the scope ended
  REQUIRE((plain < 0).any().item<bool>());
  REQUIRE((guided >= 0).all().item<bool>());
  // the rule: positive input and positive gradient keep the gradient, all else is zero
  auto expect = torch::where((x > 0) & (w > 0), w, torch::zeros_like(w));
  REQUIRE(torch::allclose(guided, expect));
  // forward values are unchanged
  std::unique_ptr<octb::GuidedBackprop> g = std::make_unique<octb::GuidedBackprop>();
  REQUIRE(torch::equal(octb::relu(x), torch::relu(x)));
}

TEST_CASE("octbench saliency writes HDF5 and PNG overlays", "[saliency]") {
  const std::string data = octb_test::small_dataset("saliency-b32", 40, "30,5,5", 8);
  auto dir = octb_test::scratch_dir("saliency");
  auto r = octb_test::octbench("--threads 2 train --dataset " + data +
                               " --repr-param size=32 --arch-param width=0.25 --epochs 1 --out " +
                               (dir / "cnn").string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  auto s = octb_test::octbench("saliency --model " + (dir / "cnn").string() + " --dataset " + data +
                               " --index 2 --out " + (dir / "guided").string());
  INFO(s.output);
  REQUIRE(s.rc == 0);
  for (const char* f : {"saliency.h5", "mip.png", "slice-y006.png"})
    REQUIRE(fs::exists(dir / "guided" / f));
  REQUIRE(octb_test::read_file(dir / "guided" / "mip.png").substr(1, 3) == "PNG");
  REQUIRE(octb_test::read_file(dir / "guided" / "saliency.h5").substr(1, 3) == "HDF");
  auto p =
      octb_test::octbench("saliency --plain --network 0 --model " + (dir / "cnn").string() +
                          " --dataset " + data + " --index 2 --out " + (dir / "plain").string());
  REQUIRE(p.rc == 0);
  REQUIRE(octb_test::read_file(dir / "plain" / "saliency.h5") !=
          octb_test::read_file(dir / "guided" / "saliency.h5"));
  auto bad = octb_test::octbench("saliency --network 5 --model " + (dir / "cnn").string() +
                                 " --dataset " + data + " --index 2 --out " + (dir / "x").string());
  REQUIRE(bad.rc == 2);
  REQUIRE_THAT(bad.output, Catch::Contains("--network 5: this model has 2 networks (0..1)"));
}

TEST_CASE("the inference fast path (folded BatchNorm, oneDNN) matches the plain path", "[bench]") {
  for (auto layout : {octb::Layout::Volume, octb::Layout::Image, octb::Layout::Slices}) {
    torch::manual_seed(3);
    octb::InputShape in{layout, 2,
                        layout == octb::Layout::Image ? std::vector<int64_t>{32, 32}
                                                      : std::vector<int64_t>{8, 32, 32}};
    auto net = octb::make_network("inception", in, 3, {{"width", 0.25}});
    // non-trivial BatchNorm statistics and affine parameters, as after training
    for (auto& b : net->named_buffers()) {
      if (b.key().find("running_mean") != std::string::npos) b.value().uniform_(-0.5, 0.5);
      if (b.key().find("running_var") != std::string::npos) b.value().uniform_(0.5, 2.0);
    }
    {
      torch::NoGradGuard ng;
      for (auto& p : net->named_parameters())
        if (p.key().find("bn") != std::string::npos) p.value().uniform_(0.5, 1.5);
    }
    net->eval();
    auto sizes = in.sizes();
    sizes.insert(sizes.begin(), 2);
    auto x = torch::rand(sizes);
    torch::NoGradGuard ng;
    const bool before = octb::fast_inference();
    octb::set_fast_inference(false);
    auto plain = net->forward(x);
    octb::set_fast_inference(true);
    auto fast = net->forward(x);
    octb::set_fast_inference(before);
    INFO(octb::to_string(layout));
    REQUIRE(plain.abs().max().item<double>() > 1e-3);  // a meaningful comparison
    REQUIRE(torch::allclose(plain, fast, 1e-3, 1e-4));
  }
}

TEST_CASE("a frozen network computes what the network computes, at its traced shape only",
          "[bench]") {
  for (const char* arch : {"inception", "resnet_b"})
    for (auto layout : {octb::Layout::Volume, octb::Layout::Image, octb::Layout::Slices}) {
      torch::manual_seed(4);
      octb::InputShape in{layout, 1,
                          layout == octb::Layout::Image ? std::vector<int64_t>{32, 32}
                                                        : std::vector<int64_t>{8, 32, 32}};
      auto net = octb::make_network(arch, in, 3, {{"width", 0.25}});
      {
        torch::NoGradGuard ng;
        for (auto& b : net->named_buffers()) {
          if (b.key().find("running_mean") != std::string::npos) b.value().uniform_(-0.5, 0.5);
          if (b.key().find("running_var") != std::string::npos) b.value().uniform_(0.5, 2.0);
        }
        for (auto& p : net->named_parameters())
          if (p.key().find("bn") != std::string::npos) p.value().uniform_(0.5, 1.5);
      }
      net->eval();
      auto sizes = in.sizes();
      sizes.insert(sizes.begin(), 1);
      octb::FrozenNetwork frozen(*net, sizes);
      INFO(arch << " on " << octb::to_string(layout));
      CHECK(frozen.prepacked_convolutions() >
            10);  // oneDNN with prepacked weights, not a plain copy
      auto x = torch::rand(sizes);
      torch::NoGradGuard ng;
      octb::set_fast_inference(false);
      auto plain = net->forward(x);
      octb::set_fast_inference(true);
      auto fro = frozen.forward(x);
      REQUIRE(plain.abs().max().item<double>() > 1e-3);
      CHECK(torch::allclose(plain, fro, 1e-3, 1e-4));
      // the network keeps training: parameters still require gradients after the trace
      for (const auto& p : net->parameters()) REQUIRE(p.requires_grad());
      if (octb::cpu_has_bf16_convolutions() && layout == octb::Layout::Volume) {
        // bf16: its own trace; the network keeps its fp32 weights bit for bit
        std::vector<torch::Tensor> before;
        for (const auto& p : net->parameters()) before.push_back(p.detach().clone());
        octb::FrozenNetwork fb(*net, sizes, /*bf16=*/true);
        size_t i = 0;
        for (const auto& p : net->parameters()) {
          REQUIRE(p.scalar_type() == torch::kFloat32);
          REQUIRE(p.requires_grad());
          REQUIRE(torch::equal(p.detach(), before[i++]));
        }
        auto yb = fb.forward(x);
        CHECK(yb.scalar_type() == torch::kFloat32);
        const double rel =
            (yb - plain).abs().max().item<double>() / plain.abs().max().item<double>();
        CHECK(rel > 0);     // rounded to bf16 ...
        CHECK(rel < 0.05);  // ... but the same function
      }
      sizes[0] = 2;
      CHECK_THROWS_AS(frozen.forward(torch::rand(sizes)), octb::InputError);
    }
}

TEST_CASE("octbench bench prints the inference table and writes JSON", "[bench]") {
  auto dir = octb_test::scratch_dir("bench");
  auto r = octb_test::octbench(
      "--threads 1 bench --passes 3 --size 32 --width 0.25 --reference none --train-steps 2 "
      "--train-warmup 1 --json " +
      (dir / "b.json").string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  REQUIRE_THAT(r.output, Catch::Contains("Inception3D (Vol.)"));
  REQUIRE_THAT(r.output, Catch::Contains("Inception2D (MD)"));
  REQUIRE_THAT(r.output, Catch::Contains("folded BN (ms)"));
  REQUIRE_THAT(r.output, Catch::Contains("20.95 ± 1.05"));
  REQUIRE_THAT(
      r.output,
      Catch::Contains("training, Inception3D (Vol.), Adam, batch 15, median of 2 steps after "
                      "1 untimed:"));
  REQUIRE_THAT(r.output, Catch::Contains("octbench fp32"));
  auto j = nlohmann::json::parse(octb_test::read_file(dir / "b.json"));
  REQUIRE(j["rows"].size() == 3);
  for (const auto& row : j["rows"]) {
    REQUIRE(row["octbench_ms"][0].get<double>() > 0);
    REQUIRE(row["folded_batchnorm_ms"][0].get<double>() > 0);
    REQUIRE(row["max_relative_output_difference"].get<double>() < 1e-4);
    REQUIRE(row["prepacked_convolutions"].get<int64_t>() > 10);
  }
  REQUIRE(j["training"]["octbench_samples_per_s"].get<double>() > 0);
  REQUIRE(j["training"]["octbench_step_s"].size() == 2);
  REQUIRE((j["training"].contains("octbench_bf16_samples_per_s") ||
           j["training"].contains("bf16_error")));
  REQUIRE_FALSE(j.contains("reference"));
}

TEST_CASE("octbench bench runs the PyTorch reference with the same weights", "[bench]") {
  // python3-torch comes from scripts/install-deps.sh; the bench must not hide its absence
  auto dir = octb_test::scratch_dir("bench_reference");
  auto r = octb_test::octbench(
      "--threads 1 bench --passes 2 --size 32 --width 0.25 --reference require "
      "--train-steps 2 --train-warmup 1 --json " +
      (dir / "b.json").string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  REQUIRE_THAT(r.output, Catch::Contains("PyTorch eager"));
  auto j = nlohmann::json::parse(octb_test::read_file(dir / "b.json"));
  const auto& ref = j["reference"];
  // the Python network is the same function: same parameter count, same outputs
  CHECK(ref["parameters"].get<int64_t>() > 10000);
  CHECK(ref["parameters"] == ref["octbench_parameters"]);
  CHECK(ref["max_abs_output_difference"].get<double>() < 1e-4);
  CHECK(ref["eager_ms"][0].get<double>() > 0);
  CHECK(ref["train_samples_per_s"].get<double>() > 0);
  CHECK(ref["train_step_s"].size() == 2);
  CHECK(j["training"]["ratio"].get<double>() > 0);
  // octbench's steps: half before the reference, half after; the ratio's interval holds it
  CHECK(j["training"]["octbench_step_s"].size() == 2);
  const auto ci = j["training"]["ratio_ci95"];
  REQUIRE(ci.size() == 2);
  CHECK(ci[0].get<double>() <= j["training"]["ratio"].get<double>() * (1 + 1e-9));
  CHECK(ci[1].get<double>() >= j["training"]["ratio"].get<double>() * (1 - 1e-9));
  CHECK_THAT(r.output, Catch::Contains("95 % bootstrap interval"));

  SECTION("a Python without torch is refused with the fix") {
    auto bad = octb_test::octbench(
        "bench --passes 2 --size 32 --width 0.25 --reference require --train-steps 0 "
        "--python /bin/false");
    CHECK(bad.rc != 0);
    CHECK_THAT(bad.output, Catch::Contains("install python3-torch"));
  }
}
