#include <catch2/catch.hpp>

#include "octbench/architecture.h"
#include "octbench/representation.h"

using namespace octb;

// A 16^3 volume with one bright voxel at (z, y, x) = (5, 3, 9).
static torch::Tensor single_voxel() {
  auto v = torch::zeros({16, 16, 16}, torch::kUInt8);
  v[5][3][9] = 255;
  return v;
}

static std::map<std::string, ParamValue> size16() { return {{"size", int64_t{16}}}; }

TEST_CASE("M3 of a single bright voxel lights one pixel per view", "[representations]") {
  auto r = make_representation("m3", size16());
  auto out = r->compute(single_voxel());
  REQUIRE(out.sizes() == torch::IntArrayRef({3, 16, 16}));
  CHECK(out[0][3][9].item<float>() == 1.0f);  // along z: (y, x)
  CHECK(out[1][5][9].item<float>() == 1.0f);  // along y: (z, x)
  CHECK(out[2][5][3].item<float>() == 1.0f);  // along x: (z, y)
  CHECK(out.sum().item<float>() == 3.0f);
}

TEST_CASE("D1 of a tilted plane is the plane's normalised depth", "[representations]") {
  // Plane z = x / 2 (x in 0..15): depth index z, normalised by 15.
  auto v = torch::zeros({16, 16, 16}, torch::kUInt8);
  for (int y = 0; y < 16; ++y)
    for (int x = 0; x < 16; ++x) v[x / 2][y][x] = 200;
  auto d = make_representation("d1", size16())->compute(v);
  REQUIRE(d.sizes() == torch::IntArrayRef({1, 16, 16}));
  for (int x = 0; x < 16; ++x) CHECK(d[0][4][x].item<float>() == Approx((x / 2) / 15.0));
  auto md = make_representation("md", size16())->compute(v);
  CHECK(md[0][7][7].item<float>() == Approx(200 / 255.0));
  CHECK(md[1][7][7].item<float>() == Approx(3 / 15.0));
}

TEST_CASE("D3 uses each view's own axis", "[representations]") {
  auto d = make_representation("d3", size16())->compute(single_voxel());
  CHECK(d[0][3][9].item<float>() == Approx(5 / 15.0));
  CHECK(d[1][5][9].item<float>() == Approx(3 / 15.0));
  CHECK(d[2][5][3].item<float>() == Approx(9 / 15.0));
}

TEST_CASE("Vol area-averages depth to size/4", "[representations]") {
  auto v = torch::full({64, 16, 16}, 100, torch::kUInt8);
  v.slice(0, 0, 16).fill_(200);  // the top 16 raw slices become the first 4 of 16 after /4
  auto r = make_representation("vol", size16());
  auto out = r->compute(v);
  REQUIRE(out.sizes() == torch::IntArrayRef({1, 4, 16, 16}));
  CHECK(out[0][0][0][0].item<float>() == Approx(200 / 255.0));
  CHECK(out[0][3][8][8].item<float>() == Approx(100 / 255.0));
  CHECK(r->output_shape({64, 16, 16}).str() == "1x4x16x16 (volume)");
}

TEST_CASE("vol2d stacks neighbouring slices, replicated at the edges", "[representations]") {
  auto v = torch::zeros({32, 8, 8}, torch::kUInt8);
  for (int z = 0; z < 32; ++z) v[z].fill_(z * 8);
  auto out = make_representation("vol2d", {{"size", int64_t{8}}})->compute(v);  // depth 2
  REQUIRE(out.sizes() == torch::IntArrayRef({3, 2, 8, 8}));
  CHECK(out[0][0][0][0].item<float>() == out[1][0][0][0].item<float>());  // z-1 clamps to 0
  CHECK(out[0][1][0][0].item<float>() == out[1][0][0][0].item<float>());
  CHECK(out[2][0][0][0].item<float>() == out[1][1][0][0].item<float>());
}

TEST_CASE("every representation x architecture pair runs forward and backward",
          "[representations][architectures]") {
  auto v = torch::randint(0, 256, {64, 32, 32}, torch::kUInt8);
  for (const auto& rname : representations().names()) {
    auto r = make_representation(rname, {{"size", int64_t{32}}});
    auto shape = r->output_shape({64, 32, 32});
    auto x = r->compute(v);
    REQUIRE(x.sizes() == torch::IntArrayRef(shape.sizes()));
    for (const auto& aname : architectures().names()) {
      if (!architectures().at(aname).accepts(shape.layout) || architectures().at(aname).from_file)
        continue;
      DYNAMIC_SECTION(aname << " on " << rname) {
        auto net = make_network(aname, shape, 3, {{"width", 0.25}});
        auto y = net->forward(torch::stack({x, x}, 0));
        REQUIRE(y.sizes() == torch::IntArrayRef({2, 3}));
        y.sum().backward();
        for (const auto& p : net->parameters())
          REQUIRE(torch::isfinite(p.grad()).all().item<bool>());
      }
    }
  }
}
