// Guided backpropagation and `octbench saliency`.
#include <catch2/catch.hpp>

#include "octbench/layers.h"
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
                               " --repr-param size=32 --arch-param width=0.25 --epochs 1 --out " + (dir / "cnn").string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  auto s = octb_test::octbench("saliency --model " + (dir / "cnn").string() + " --dataset " + data + " --index 2 --out " +
                               (dir / "guided").string());
  INFO(s.output);
  REQUIRE(s.rc == 0);
  for (const char* f : {"saliency.h5", "mip.png", "slice-y006.png"}) REQUIRE(fs::exists(dir / "guided" / f));
  REQUIRE(octb_test::read_file(dir / "guided" / "mip.png").substr(1, 3) == "PNG");
  REQUIRE(octb_test::read_file(dir / "guided" / "saliency.h5").substr(1, 3) == "HDF");
  auto p = octb_test::octbench("saliency --plain --network 0 --model " + (dir / "cnn").string() + " --dataset " + data +
                               " --index 2 --out " + (dir / "plain").string());
  REQUIRE(p.rc == 0);
  REQUIRE(octb_test::read_file(dir / "plain" / "saliency.h5") != octb_test::read_file(dir / "guided" / "saliency.h5"));
  auto bad = octb_test::octbench("saliency --network 5 --model " + (dir / "cnn").string() + " --dataset " + data +
                                 " --index 2 --out " + (dir / "x").string());
  REQUIRE(bad.rc == 2);
  REQUIRE_THAT(bad.output, Catch::Contains("--network 5: this model has 2 networks (0..1)"));
}
