#include <catch2/catch.hpp>

#include "octbench/architecture.h"
#include "octbench/error.h"
#include "octbench/layers.h"

using namespace octb;

static const InputShape kVol{Layout::Volume, 1, {16, 64, 64}};

TEST_CASE("published parameter counts (3D input, 3 outputs)", "[architectures]") {
  torch::NoGradGuard ng;
  CHECK(count_parameters(*make_network("resnet_a", kVol, 3)) == 8161907);
  CHECK(count_parameters(*make_network("resnet_b", kVol, 3)) == 3451507);
  CHECK(count_parameters(*make_network("resnext", kVol, 3)) == 3042931);
  CHECK(count_parameters(
            *make_network("inception", kVol, 3, {{"link", std::string("residual")}})) == 3566851);
  CHECK(count_parameters(*make_network("inception", kVol, 3, {{"link", std::string("concat")}})) ==
        3663059);
  CHECK(count_parameters(*make_network("inception", kVol, 3, {{"link", std::string("none")}})) ==
        3522503);
}

TEST_CASE("parameter count does not depend on the input size", "[architectures]") {
  torch::NoGradGuard ng;
  InputShape small{Layout::Volume, 1, {8, 32, 32}};
  CHECK(count_parameters(*make_network("inception", small, 3)) == 3566851);
}

TEST_CASE("initialisation and BatchNorm as published", "[architectures]") {
  auto net = make_network("inception", kVol, 3);
  for (const auto& p : net->named_parameters()) {
    if (p.key().find("conv.weight") != std::string::npos) {
      CHECK(p.value().abs().max().item<double>() <= 0.02 + 1e-9);  // truncated at 2 std
      CHECK(p.value().std().item<double>() == Approx(0.0088).epsilon(0.15));
    }
    CHECK(p.key().find("conv.bias") == std::string::npos);  // no conv bias
  }
  for (const auto& m : net->modules(false)) {
    if (auto bn = std::dynamic_pointer_cast<torch::nn::BatchNorm3dImpl>(m)) {
      CHECK(bn->options.eps() == Approx(1e-4));
      CHECK(bn->options.momentum().value() == Approx(0.1));
      CHECK(bn->options.affine());
    }
  }
}

TEST_CASE("every architecture trains forward and backward in every layout", "[architectures]") {
  const std::vector<InputShape> shapes{{Layout::Volume, 1, {8, 32, 32}},
                                       {Layout::Image, 3, {32, 32}},
                                       {Layout::Slices, 3, {8, 32, 32}}};
  for (const auto& name : architectures().names()) {
    if (architectures().at(name).from_file) continue;  // test_torchscript.cpp
    for (const auto& s : shapes) {
      DYNAMIC_SECTION(name << " on " << s.str()) {
        torch::manual_seed(1);
        auto net = make_network(name, s, 6, {{"width", 0.25}});
        net->train();
        auto sizes = s.sizes();
        sizes.insert(sizes.begin(), 2);
        auto x = torch::rand(sizes);
        auto y = net->forward(x);
        REQUIRE(y.sizes() == torch::IntArrayRef({2, 6}));
        y.pow(2).sum().backward();
        bool any_grad = false;
        for (const auto& p : net->parameters()) {
          REQUIRE(p.grad().defined());
          REQUIRE(torch::isfinite(p.grad()).all().item<bool>());
          any_grad |= p.grad().abs().sum().item<double>() > 0;
        }
        CHECK(any_grad);
      }
    }
  }
}

TEST_CASE("an input size not divisible by 8 is refused with the shape", "[architectures]") {
  InputShape bad{Layout::Volume, 1, {12, 64, 64}};
  CHECK_THROWS_WITH(
      make_network("inception", bad, 3),
      "architecture 'inception': input 1x12x64x64 (volume) must have spatial sizes divisible by 8");
  CHECK_THROWS_WITH(make_network("inceptoin", kVol, 3),
                    Catch::StartsWith("unknown architecture 'inceptoin' (registered: inception,"));
  CHECK_THROWS_WITH(
      make_network("inception", kVol, 3, {{"link", std::string("resid")}}),
      "architecture 'inception': parameter 'link' = 'resid' is not one of: residual, concat, none");
}

TEST_CASE("FLOPs are counted from the convolutions actually run", "[architectures]") {
  // reference.md: Inception3D at 64x64x16 costs 11.45 GFLOP, 7.0 of them in the initial part.
  auto net = make_network("inception", kVol, 3);
  CHECK(count_flops(*net, kVol) == Approx(11.45e9).epsilon(0.002));
  // One 3x3x3 conv 1->48 at 64x64x16: 2 * 65536 * 48 * 27.
  auto one = ConvBn(ConvBnOptions(Layout::Volume, 1, 48, 3));
  one->forward(torch::zeros({1, 1, 16, 64, 64}));
  CHECK(one->last_flops() == 2LL * 65536 * 48 * 27);
}
