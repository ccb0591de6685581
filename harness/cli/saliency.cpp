// `octbench saliency`: guided-backpropagation saliency maps of a trained CNN
// for one volume, as HDF5 (input and saliency) and PNG overlays like the
// paper's figures.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <filesystem>

#include "octbench/atomic_file.h"
#include "octbench/cli.h"
#include "octbench/dataset.h"
#include "octbench/error.h"
#include "octbench/method.h"
#include "octbench/png.h"
#include "octbench/saliency_file.h"

namespace fs = std::filesystem;

namespace octb {
namespace {

// Grey image (values mapped min..max to 0..255) with `heat` (≥ 0, max-normalised)
// blended in red, each pixel scaled up `zoom` times.
void write_overlay(const std::string& path, const torch::Tensor& image, const torch::Tensor& heat,
                   int64_t zoom) {
  auto g = image.to(torch::kFloat32).contiguous();
  auto h = heat.to(torch::kFloat32).contiguous();
  const float lo = g.min().item<float>(), hi = g.max().item<float>();
  // scale the heat to its 99th percentile, not its maximum: a few hot voxels
  // would otherwise leave the rest of the map invisible
  const auto flat = std::get<0>(h.flatten().sort());
  const float hmax = std::max(
      flat[static_cast<int64_t>(0.99 * static_cast<double>(flat.numel() - 1))].item<float>(),
      1e-20f);
  const int64_t H = g.size(0), W = g.size(1);
  std::vector<uint8_t> rgb(static_cast<size_t>(H * zoom * W * zoom * 3));
  auto ga = g.accessor<float, 2>();
  auto ha = h.accessor<float, 2>();
  for (int64_t y = 0; y < H * zoom; ++y)
    for (int64_t x = 0; x < W * zoom; ++x) {
      const float v = hi > lo ? (ga[y / zoom][x / zoom] - lo) / (hi - lo) : 0.f;
      const float a = std::clamp(ha[y / zoom][x / zoom] / hmax, 0.f, 1.f);
      uint8_t* p = &rgb[static_cast<size_t>((y * W * zoom + x) * 3)];
      p[0] = static_cast<uint8_t>(255 * std::min(1.f, v * (1 - a) + a));
      p[1] = static_cast<uint8_t>(255 * v * (1 - a));
      p[2] = static_cast<uint8_t>(255 * v * (1 - a));
    }
  write_png_rgb(path, W * zoom, H * zoom, rgb);
}

}  // namespace

OCTB_CLI_COMMAND(
    saliency,
    "guided-backpropagation saliency of a trained CNN for one volume (HDF5 + PNG overlays)")
(CLI::App& sub, const GlobalOptions&) {
  struct Args {
    std::string model, dataset, out;
    int64_t index = 0, network = -1, zoom = 8;
    bool plain = false;
  };
  auto a = std::make_shared<Args>();
  sub.add_option("--model", a->model, "run folder with a trained cnn model")->required();
  sub.add_option("--dataset", a->dataset, "dataset .h5")->required();
  sub.add_option("--index", a->index, "volume index")->required();
  sub.add_option("--out", a->out, "folder for saliency.h5 and the PNGs")->required();
  sub.add_option("--network", a->network,
                 "only this network (3d split: 0 position, 1 orientation); default all");
  sub.add_option("--zoom", a->zoom, "PNG pixels per input pixel")
      ->check(CLI::Range(int64_t{1}, int64_t{64}));
  sub.add_flag("--plain", a->plain, "plain gradients instead of guided backpropagation");
  return [a] {
    auto method = load_trained_method(a->model);
    auto data = Dataset::open(a->dataset);
    if (a->index < 0 || a->index >= data->size())
      throw InputError(fmt::format("--index {}: '{}' has volumes 0..{}", a->index, a->dataset,
                                   data->size() - 1));
    const bool plain = a->plain || !method->guided_saliency();
    if (!a->plain && plain)
      fmt::print(stderr,
                 "saliency: this model's networks run inside TorchScript, where guided "
                 "backpropagation cannot reach their ReLUs: plain gradients (as --plain)\n");
    auto [input, sal] = method->saliency(*data, a->index, a->network, !plain);
    fs::create_directories(a->out);
    const nlohmann::json attrs{{"model", fs::absolute(a->model).string()},
                               {"dataset", fs::absolute(a->dataset).string()},
                               {"index", a->index},
                               {"network", a->network},
                               {"guided", !plain},
                               {"method", method->config()}};
    write_saliency_h5((fs::path(a->out) / "saliency.h5").string(), input, sal, attrs);
    std::vector<std::string> written{"saliency.h5"};
    const auto heat = plain ? sal.abs() : sal.clamp_min(0);
    if (input.dim() == 4) {  // [C, Z, Y, X] volume (or slices): MIP along depth, and lateral slices
      const auto in = input[0], ht = heat.sum(0);
      write_overlay((fs::path(a->out) / "mip.png").string(), std::get<0>(in.max(0)),
                    std::get<0>(ht.max(0)), a->zoom);
      written.push_back("mip.png");
      const int64_t Y = in.size(1);
      for (int k = 1; k <= 4; ++k) {
        const int64_t y = k * Y / 5;
        const std::string name = fmt::format("slice-y{:03d}.png", y);
        write_overlay((fs::path(a->out) / name).string(), in.select(1, y), ht.select(1, y),
                      a->zoom);
        written.push_back(name);
      }
    } else if (input.dim() == 3) {  // [C, H, W] image: one overlay per channel
      for (int64_t c = 0; c < input.size(0); ++c) {
        const std::string name = fmt::format("channel-{}.png", c);
        write_overlay((fs::path(a->out) / name).string(), input[c], heat[c], a->zoom);
        written.push_back(name);
      }
    }
    const double pos = sal.clamp_min(0).sum().item<double>(),
                 neg = -sal.clamp_max(0).sum().item<double>();
    fmt::print(
        "{} saliency of volume {} ({}): positive mass {:.4g}, negative mass {:.4g}\nwrote {} in "
        "{}\n",
        plain ? "plain-gradient" : "guided", a->index, a->dataset, pos, neg,
        fmt::join(written, ", "), a->out);
    return 0;
  };
}

}  // namespace octb
