// `octbench bench`: the paper's inference table (mean ± std over single-volume
// passes) for Inception3D on Vol, Inception2D on MD and Inception2D on slices,
// with the octbench fast path and plain LibTorch eager measured in the same run.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <cmath>

#include "octbench/architecture.h"
#include "octbench/atomic_file.h"
#include "octbench/cli.h"
#include "octbench/layers.h"
#include "octbench/provenance.h"

namespace octb {
namespace {

struct Timing {
  double mean_ms = 0, std_ms = 0;
};

Timing time_passes(Network& net, const torch::Tensor& x, int64_t passes, bool fast) {
  set_fast_inference(fast);
  torch::NoGradGuard ng;
  for (int i = 0; i < 3; ++i) net.forward(x);  // warm-up: allocations, oneDNN primitive cache
  std::vector<double> ms;
  for (int64_t i = 0; i < passes; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    auto y = net.forward(x);
    (void)y.sum().item<float>();
    ms.push_back(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  Timing t;
  for (double v : ms) t.mean_ms += v / static_cast<double>(ms.size());
  for (double v : ms) t.std_ms += (v - t.mean_ms) * (v - t.mean_ms);
  t.std_ms = ms.size() > 1 ? std::sqrt(t.std_ms / static_cast<double>(ms.size() - 1)) : 0;
  return t;
}

}  // namespace

OCTB_CLI_COMMAND(
    bench,
    "the paper's inference table: single-volume passes, octbench fast path vs LibTorch eager")
(CLI::App& sub, const GlobalOptions&) {
  struct Args {
    int64_t passes = 100, size = 64;
    double width = 1.0;
    std::string json;
  };
  auto a = std::make_shared<Args>();
  sub.add_option("--passes", a->passes,
                 "single-sample passes per network and path (the paper: 100)")
      ->check(CLI::Range(int64_t{2}, int64_t{100000}));
  sub.add_option("--size", a->size, "lateral input size (the paper: 64; depth is size/4)")
      ->check(CLI::Range(int64_t{32}, int64_t{512}));
  sub.add_option("--width", a->width, "width multiplier (1 = published widths)")
      ->check(CLI::Range(0.05, 4.0));
  sub.add_option("--json", a->json, "also write the figures as JSON here");
  return [a] {
    struct Row {
      const char* label;
      InputShape in;
      double paper_ms, paper_std;
    };
    const int64_t s = a->size, d = std::max<int64_t>(1, a->size / 4);
    const std::vector<Row> rows{
        {"Inception3D (Vol.)", {Layout::Volume, 1, {d, s, s}}, 20.95, 1.05},
        {"Inception2D (MD)", {Layout::Image, 2, {s, s}}, 18.89, 1.67},
        {"Inception2D (Vol. slices)", {Layout::Slices, 1, {d, s, s}}, 19.12, 1.59}};
    nlohmann::json out{{"schema_version", 1},
                       {"kind", "octbench.bench"},
                       {"provenance", provenance(at::get_num_threads(), 0, "cpu")},
                       {"passes", a->passes},
                       {"width", a->width},
                       {"rows", nlohmann::json::array()}};
    const bool before = fast_inference();
    fmt::print(
        "single-sample inference, {} passes each, {} threads, width {}, batch 1 (paper: GTX 1080 "
        "Ti, TensorFlow)\n",
        a->passes, at::get_num_threads(), a->width);
    fmt::print("  {:<27} {:<18} {:>22} {:>22} {:>9} {:>18}\n", "network", "input", "octbench (ms)",
               "LibTorch eager (ms)", "speed-up", "paper GPU (ms)");
    for (const auto& r : rows) {
      torch::manual_seed(1);
      auto net = make_network("inception", r.in, 3, {{"width", a->width}});
      net->eval();
      auto sizes = r.in.sizes();
      sizes.insert(sizes.begin(), 1);
      auto x = torch::rand(sizes);
      // both paths give the same outputs
      set_fast_inference(false);
      torch::Tensor ref, fast;
      {
        torch::NoGradGuard ng;
        ref = net->forward(x);
        set_fast_inference(true);
        fast = net->forward(x);
      }
      const double diff = (ref - fast).abs().max().item<double>();
      const Timing eager = time_passes(*net, x, a->passes, false),
                   ours = time_passes(*net, x, a->passes, true);
      fmt::print(
          "  {:<27} {:<18} {:>13.2f} ± {:<6.2f} {:>13.2f} ± {:<6.2f} {:>8.2f}x {:>10.2f} ± "
          "{:.2f}\n",
          r.label, r.in.str().substr(0, r.in.str().find(' ')), ours.mean_ms, ours.std_ms,
          eager.mean_ms, eager.std_ms, eager.mean_ms / ours.mean_ms, r.paper_ms, r.paper_std);
      out["rows"].push_back({{"network", r.label},
                             {"input", r.in.str()},
                             {"octbench_ms", {ours.mean_ms, ours.std_ms}},
                             {"libtorch_eager_ms", {eager.mean_ms, eager.std_ms}},
                             {"speedup", eager.mean_ms / ours.mean_ms},
                             {"max_abs_output_difference", diff},
                             {"paper_gpu_ms", {r.paper_ms, r.paper_std}}});
    }
    set_fast_inference(before);
    fmt::print(
        "  octbench: BatchNorm folded into the convolutions, oneDNN called directly at batch 1 "
        "(outputs agree to {:.1e})\n",
        out["rows"][0]["max_abs_output_difference"].get<double>());
    if (!a->json.empty()) write_text_atomic(a->json, out.dump(2) + "\n");
    return 0;
  };
}

}  // namespace octb
