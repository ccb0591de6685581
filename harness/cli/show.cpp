// `octbench show`: a PNG of one volume (MIPs and central B-scans) or of a representation.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <algorithm>

#include "octbench/cli.h"
#include "octbench/dataset.h"
#include "octbench/error.h"
#include "octbench/png.h"
#include "octbench/representation.h"

namespace octb {
namespace {

// Writes an image tile (float [H, W] in [0, 1]) into an RGB canvas.
void blit(std::vector<uint8_t>& canvas, int64_t cw, int64_t ox, int64_t oy,
          const torch::Tensor& img, int scale) {
  auto a = img.contiguous();
  const int64_t h = a.size(0), w = a.size(1);
  auto acc = a.accessor<float, 2>();
  for (int64_t y = 0; y < h * scale; ++y)
    for (int64_t x = 0; x < w * scale; ++x) {
      const uint8_t v =
          static_cast<uint8_t>(std::clamp(acc[y / scale][x / scale], 0.f, 1.f) * 255.f + 0.5f);
      uint8_t* p = &canvas[static_cast<size_t>(((oy + y) * cw + ox + x) * 3)];
      p[0] = p[1] = p[2] = v;
    }
}

// A montage of 2D tiles, left to right.
void write_montage(const std::string& out, const std::vector<torch::Tensor>& tiles) {
  int64_t H = 0, W = 0;
  const int scale = tiles.front().size(0) < 128 ? 4 : 1;
  for (const auto& t : tiles) {
    H = std::max(H, t.size(0) * scale);
    W += t.size(1) * scale + 8;
  }
  std::vector<uint8_t> canvas(static_cast<size_t>(H * W * 3), 40);
  int64_t x = 0;
  for (const auto& t : tiles) {
    blit(canvas, W, x, 0, t, scale);
    x += t.size(1) * scale + 8;
  }
  write_png_rgb(out, W, H, canvas);
}

}  // namespace

OCTB_CLI_COMMAND(show,
                 "write a PNG of one volume (MIPs and central B-scans) or of a representation")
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
      auto r =
          e.create(resolve_params_or_throw(e.params, parse_param_assignments(e.params, a->params),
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
    fmt::print(
        "wrote {}: volume {} of {} (marker {}), pose t = ({:.3f}, {:.3f}, {:.3f}) mm, θ = ({:.2f}, "
        "{:.2f}, {:.2f})°\n",
        a->out, a->index, a->dataset, d->meta().marker, p(0), p(1), p(2), p(3), p(4), p(5));
    return 0;
  };
}

}  // namespace octb
