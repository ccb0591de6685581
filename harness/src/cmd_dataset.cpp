// `octbench simulate` and `octbench show`.
#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include "octbench/cli.h"
#include "octbench/dataset.h"
#include "octbench/error.h"
#include "octbench/png.h"
#include "octbench/progress.h"
#include "octbench/representation.h"
#include "octbench/simulator.h"

namespace octb {

std::array<int64_t, 3> parse_size(const std::string& s, const char* flag) {
  std::array<int64_t, 3> v{0, 0, 0};
  if (std::sscanf(s.c_str(), "%ldx%ldx%ld", &v[0], &v[1], &v[2]) != 3 || v[0] <= 0 || v[1] <= 0 || v[2] <= 0)
    throw InputError(fmt::format("{} '{}' must be written XxYxZ, e.g. 64x64x64", flag, s));
  return {v[2], v[1], v[0]};  // X x Y x Z on the command line, stored as Z, Y, X
}

namespace {

std::array<int64_t, 3> parse_split(const std::string& s, int64_t count) {
  double a, b, c;
  if (std::sscanf(s.c_str(), "%lf,%lf,%lf", &a, &b, &c) != 3 || a < 0 || b < 0 || c < 0)
    throw InputError(fmt::format("--split '{}' must be TRAIN,VAL,TEST (counts or fractions)", s));
  if (a + b + c <= 1.0 + 1e-9) {
    if (std::abs(a + b + c - 1.0) > 1e-6) throw InputError(fmt::format("--split fractions '{}' must sum to 1", s));
    int64_t tr = std::llround(a * count), va = std::llround(b * count);
    return {tr, va, count - tr - va};
  }
  if (a != std::floor(a) || b != std::floor(b) || c != std::floor(c) ||
      static_cast<int64_t>(a + b + c) != count)
    throw InputError(fmt::format("--split counts '{}' must be whole numbers summing to --count {}", s, count));
  return {static_cast<int64_t>(a), static_cast<int64_t>(b), static_cast<int64_t>(c)};
}

// Writes an image tile (float [H, W] in [0, 1]) into an RGB canvas.
void blit(std::vector<uint8_t>& canvas, int64_t cw, int64_t ox, int64_t oy, const torch::Tensor& img, int scale) {
  auto a = img.contiguous();
  const int64_t h = a.size(0), w = a.size(1);
  auto acc = a.accessor<float, 2>();
  for (int64_t y = 0; y < h * scale; ++y)
    for (int64_t x = 0; x < w * scale; ++x) {
      const uint8_t v = static_cast<uint8_t>(std::clamp(acc[y / scale][x / scale], 0.f, 1.f) * 255.f + 0.5f);
      uint8_t* p = &canvas[static_cast<size_t>(((oy + y) * cw + ox + x) * 3)];
      p[0] = p[1] = p[2] = v;
    }
}

// A montage of 2D tiles, left to right.
void write_montage(const std::string& out, const std::vector<torch::Tensor>& tiles) {
  int64_t H = 0, W = 0;
  const int scale = tiles.front().size(0) < 128 ? 4 : 1;
  for (const auto& t : tiles) { H = std::max(H, t.size(0) * scale); W += t.size(1) * scale + 8; }
  std::vector<uint8_t> canvas(static_cast<size_t>(H * W * 3), 40);
  int64_t x = 0;
  for (const auto& t : tiles) { blit(canvas, W, x, 0, t, scale); x += t.size(1) * scale + 8; }
  write_png_rgb(out, W, H, canvas);
}

}  // namespace

OCTB_CLI_COMMAND(simulate, "simulate OCT acquisitions of marker A or B into an HDF5 dataset")
(CLI::App& sub, const GlobalOptions&) {
  struct Args {
    std::string marker = "A", split = "0.8,0.1,0.1", out, size = "64x64x64", preset;
    bool occlusion = false, no_speckle = false;
    int64_t count = 0;
    uint64_t seed = 1;
  };
  auto a = std::make_shared<Args>();
  sub.add_option("--marker", a->marker, "A (POM prism) or B (resin with inner structure)")->check(CLI::IsMember({"A", "B"}));
  sub.add_flag("--occlusion", a->occlusion, "add occluding objects (test split: held-out object types)");
  sub.add_option("--count", a->count, "number of acquisitions")->check(CLI::Range(int64_t{1}, int64_t{1} << 24));
  sub.add_option("--split", a->split, "TRAIN,VAL,TEST as counts or fractions");
  sub.add_option("--preset", a->preset, "paper set sizes: markerA, markerB (5850/900/900), occlusion (15000/0/2875)")
      ->check(CLI::IsMember({"markerA", "markerB", "occlusion"}));
  sub.add_option("--seed", a->seed, "random seed");
  sub.add_option("--size", a->size, "stored size XxYxZ (divides 128x128x512)");
  sub.add_option("--out", a->out, "output .h5 file")->required();
  sub.add_flag("--no-speckle", a->no_speckle, "noise-free mean intensity (for tests)");
  return [a] {
    SimulatorOptions o(a->marker);
    int64_t count = a->count;
    std::array<int64_t, 3> split{0, 0, 0};
    if (!a->preset.empty()) {
      if (a->preset == "occlusion") { o.marker = "B"; o.occlusion = true; split = {15000, 0, 2875}; }
      else { o.marker = a->preset == "markerA" ? "A" : "B"; split = {5850, 900, 900}; }
      const int64_t paper = split[0] + split[1] + split[2];
      if (count == 0) count = paper;
      const int64_t tr = split[0] * count / paper, va = split[1] * count / paper;
      split = {tr, va, count - tr - va};
    } else {
      if (count == 0) throw InputError("simulate: give --count N or --preset");
      split = parse_split(a->split, count);
    }
    o.occlusion = o.occlusion || a->occlusion;
    o.seed = a->seed;
    o.stored = parse_size(a->size, "--size");
    o.speckle = !a->no_speckle;
    Progress bar("simulate", count);
    const auto t0 = std::chrono::steady_clock::now();
    simulate_dataset(o, count, split, a->out, [&](int64_t d, int64_t) { bar.update(d); });
    bar.finish();
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    fmt::print("wrote {} ({} volumes, marker {}{}, split {}/{}/{}) in {:.1f}s: {:.1f} acquisitions/s\n", a->out,
               count, o.marker, o.occlusion ? " with occlusion" : "", split[0], split[1], split[2], s, count / s);
    return 0;
  };
}

OCTB_CLI_COMMAND(show, "write a PNG of one volume (MIPs and central B-scans) or of a representation")
(CLI::App& sub, const GlobalOptions&) {
  struct Args {
    std::string dataset, out, representation;
    int64_t index = 0;
    std::vector<std::string> params;
  };
  auto a = std::make_shared<Args>();
  sub.add_option("dataset", a->dataset, "dataset .h5")->required();
  sub.add_option("--index", a->index, "volume index");
  sub.add_option("--representation", a->representation, "render this representation instead");
  sub.add_option("--param", a->params, "representation parameter key=value (repeatable)");
  sub.add_option("--out", a->out, "output .png")->required();
  return [a] {
    auto d = Dataset::open(a->dataset);
    auto v = d->volume(a->index);
    std::vector<torch::Tensor> tiles;
    if (a->representation.empty()) {
      auto f = v.to(torch::kFloat32).div(255.0);
      // MIPs along z (x-y view), y (x-z) and x (y-z), then central B-scans.
      tiles = {std::get<0>(f.max(0)), std::get<0>(f.max(1)), std::get<0>(f.max(2)),
               f.select(1, f.size(1) / 2), f.select(2, f.size(2) / 2)};
    } else {
      const auto& e = representations().at(a->representation);
      auto r = e.create(resolve_params_or_throw(e.params, parse_param_assignments(e.params, a->params),
                                                "representation '" + a->representation + "'"));
      auto x = r->compute(v);
      if (x.dim() == 3) {
        for (int64_t c = 0; c < x.size(0); ++c) tiles.push_back(x[c]);
      } else {  // [C, D, H, W]: max over depth per channel, then central slice
        for (int64_t c = 0; c < x.size(0); ++c) tiles.push_back(std::get<0>(x[c].max(0)));
        tiles.push_back(x[0].select(1, x.size(2) / 2));
      }
    }
    write_montage(a->out, tiles);
    auto p = d->poses().row(a->index);
    fmt::print("wrote {}: volume {} of {} (marker {}), pose t = ({:.3f}, {:.3f}, {:.3f}) mm, θ = ({:.2f}, {:.2f}, {:.2f})°\n",
               a->out, a->index, a->dataset, d->meta().marker, p(0), p(1), p(2), p(3), p(4), p(5));
    return 0;
  };
}

}  // namespace octb
