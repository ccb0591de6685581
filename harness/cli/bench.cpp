// `octbench bench`: the paper's inference table (mean ± std over single-volume
// passes) for Inception3D on Vol, Inception2D on MD and Inception2D on slices,
// with the octbench fast path and plain LibTorch eager measured in the same run;
// then the PyTorch reference (bench/reference_inception3d.py) with the same
// weights and threads, and a training-throughput comparison at batch 15.
#include <fmt/format.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>

#include "octbench/architecture.h"
#include "octbench/atomic_file.h"
#include "octbench/cli.h"
#include "octbench/frozen_network.h"
#include "octbench/layers.h"
#include "octbench/provenance.h"
#include "octbench/quantile.h"
#include "octbench/subprocess.h"
#include "octbench/trainer.h"
#include "timing.h"

namespace octb {
namespace {

struct Timing {
  double mean_ms = 0, std_ms = 0;
};

// Single-sample passes after 3 untimed ones, in milliseconds; each pass waits
// for its output.
Timing time_passes(const std::function<torch::Tensor(const torch::Tensor&)>& forward,
                   const torch::Tensor& x, int64_t passes) {
  torch::NoGradGuard ng;
  const Spread s = time_calls(
      [&] {
        auto y = forward(x);
        (void)y.sum().item<float>();
      },
      passes, /*warmup=*/3);
  return {s.mean_s * 1e3, s.std_s * 1e3};
}

namespace fs = std::filesystem;

// BatchNorm statistics and affine parameters away from their initial values,
// so that output comparisons between paths mean something.
void trained_like_batchnorm(torch::nn::Module& net) {
  torch::NoGradGuard ng;
  for (const auto& p : net.named_buffers(true)) {
    if (p.key().find("running_mean") != std::string::npos) p.value().uniform_(-0.1, 0.1);
    if (p.key().find("running_var") != std::string::npos) p.value().uniform_(0.5, 2.0);
  }
  for (const auto& p : net.named_parameters(true)) {
    if (p.key().find(".bn.weight") != std::string::npos) p.value().uniform_(0.5, 1.5);
    if (p.key().find(".bn.bias") != std::string::npos) p.value().uniform_(-0.1, 0.1);
  }
}

void write_floats(const fs::path& file, const std::vector<torch::Tensor>& ts) {
  std::ofstream f(file, std::ios::binary);
  for (const auto& t : ts) {
    const auto c = t.detach().to(torch::kFloat32).contiguous();
    f.write(reinterpret_cast<const char*>(c.data_ptr<float>()),
            static_cast<std::streamsize>(c.numel() * sizeof(float)));
  }
  if (!f) throw std::runtime_error("bench: cannot write " + file.string());
}

// The network's floating-point parameters and buffers, input and output, in the
// raw float32 form bench/reference_inception3d.py --weights reads.
void export_for_reference(torch::nn::Module& net, const torch::Tensor& x, const torch::Tensor& y,
                          const fs::path& dir) {
  fs::create_directories(dir);
  nlohmann::json manifest{{"input_shape", x.sizes().vec()}, {"tensors", nlohmann::json::array()}};
  std::vector<torch::Tensor> blob;
  int64_t offset = 0;
  auto add = [&](const std::string& name, const torch::Tensor& t) {
    if (!t.is_floating_point()) return;  // num_batches_tracked
    manifest["tensors"].push_back({{"name", name}, {"shape", t.sizes().vec()}, {"offset", offset}});
    offset += t.numel();
    blob.push_back(t);
  };
  for (const auto& p : net.named_parameters(true)) add(p.key(), p.value());
  for (const auto& b : net.named_buffers(true)) add(b.key(), b.value());
  write_floats(dir / "weights.bin", blob);
  write_floats(dir / "input.bin", {x});
  write_floats(dir / "output.bin", {y});
  write_text_atomic((dir / "manifest.json").string(), manifest.dump() + "\n");
}

std::string quote(const std::string& s) {
  std::string q = "'";
  for (char ch : s) q += ch == '\'' ? std::string("'\\''") : std::string(1, ch);
  return q + "'";
}

// Adam training steps at the given batch, as the trainer takes them: each
// timed step's seconds, after `warmup` untimed ones (allocations, oneDNN
// primitives for the backward passes).
std::vector<double> train_step_seconds(Network& net, const torch::Tensor& x, const torch::Tensor& y,
                                       int64_t steps, int64_t warmup, bool bf16) {
  net.train();
  torch::optim::Adam opt(net.parameters(), torch::optim::AdamOptions(1e-4));
  // as the trainer takes it
  auto s = call_seconds([&] { training_step(net, opt, x, y, bf16); }, steps, warmup);
  net.eval();
  return s;
}

// Samples per second from the median step, and the spread of the steps as
// [fastest, slowest] in samples per second.
struct Throughput {
  double median = 0, low = 0, high = 0;
};
Throughput throughput(const std::vector<double>& step_s, int64_t batch) {
  const double b = static_cast<double>(batch);
  const auto [fastest, slowest] = std::minmax_element(step_s.begin(), step_s.end());
  return {b / median(step_s), b / *slowest, b / *fastest};
}

// 95 % percentile-bootstrap interval of median(theirs) / median(ours), the
// throughput ratio, from each side's step times resampled independently
// (fixed seed: the same step times give the same interval).
std::pair<double, double> ratio_interval(const std::vector<double>& ours,
                                         const std::vector<double>& theirs) {
  if (ours.size() < 2 || theirs.size() < 2) return {NAN, NAN};
  std::mt19937_64 rng(12345);
  auto resample = [&](const std::vector<double>& v) {
    std::uniform_int_distribution<size_t> pick(0, v.size() - 1);
    std::vector<double> r(v.size());
    for (auto& x : r) x = v[pick(rng)];
    return median(r);
  };
  std::vector<double> ratios(2000);
  for (auto& r : ratios) r = resample(theirs) / resample(ours);
  std::sort(ratios.begin(), ratios.end());
  return {ratios[50], ratios[1949]};
}

}  // namespace

OCTB_CLI_COMMAND(bench,
                 "the paper's inference table: single-volume passes of octbench's frozen path, its "
                 "folded-BN path, "
                 "LibTorch eager and the PyTorch reference; training throughput")
(CLI::App& sub, const GlobalOptions&) {
  struct Args {
    int64_t passes = 100, size = 64, train_steps = 10, train_warmup = 3, batch = 15;
    double width = 1.0;
    std::string json, reference = "auto", python = "/usr/bin/python3", script;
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
  sub.add_option("--reference", a->reference,
                 "PyTorch reference: auto (run it when the Python has torch), require (fail "
                 "without it), none")
      ->check(CLI::IsMember({"auto", "require", "none"}));
  sub.add_option("--python", a->python,
                 "the Python with torch (Debian's python3-torch lives in /usr/bin/python3)");
  sub.add_option("--reference-script", a->script,
                 "reference_inception3d.py (default: next to the octbench executable)");
  sub.add_option("--train-steps", a->train_steps,
                 "timed Adam training steps of Inception3D, octbench and reference (0: none); "
                 "samples/s from the median step")
      ->check(CLI::Range(int64_t{0}, int64_t{100000}));
  sub.add_option("--train-warmup", a->train_warmup,
                 "untimed training steps before the timed ones, each side")
      ->check(CLI::Range(int64_t{1}, int64_t{100000}));
  sub.add_option("--batch", a->batch, "training batch (the paper: 15)")
      ->check(CLI::Range(int64_t{1}, int64_t{1024}));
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
    std::shared_ptr<Network> vol_net;
    torch::Tensor vol_x, vol_y;
    double vol_ours_ms = 0;
    fmt::print(
        "single-sample inference, {} passes each, {} threads, width {}, batch 1 (paper: GTX 1080 "
        "Ti, TensorFlow)\n",
        a->passes, at::get_num_threads(), a->width);
    fmt::print("  {:<27} {:<11} {:>17} {:>17} {:>17} {:>20} {:>9} {:>16}\n", "network", "input",
               "octbench (ms)", "bf16 frozen (ms)", "folded BN (ms)", "LibTorch eager (ms)",
               "speed-up", "paper GPU (ms)");
    double worst_rel = 0, worst_bf16 = 0;
    std::string bf16_not_measured;
    for (const auto& r : rows) {
      torch::manual_seed(1);
      auto net = make_network("inception", r.in, 3, {{"width", a->width}});
      trained_like_batchnorm(*net);
      net->eval();
      auto sizes = r.in.sizes();
      sizes.insert(sizes.begin(), 1);
      auto x = torch::rand(sizes);
      FrozenNetwork frozen(*net, sizes);
      // every path gives the same outputs
      set_fast_inference(false);
      torch::Tensor ref, fast, fro;
      {
        torch::NoGradGuard ng;
        ref = net->forward(x);
        set_fast_inference(true);
        fast = net->forward(x);
        fro = frozen.forward(x);
      }
      const double scale = std::max(1e-30, ref.abs().max().item<double>());
      const double rel = std::max((ref - fast).abs().max().item<double>(),
                                  (ref - fro).abs().max().item<double>()) /
                         scale;
      worst_rel = std::max(worst_rel, rel);
      auto eager_fn = [&](const torch::Tensor& v) { return net->forward(v); };
      auto frozen_fn = [&](const torch::Tensor& v) { return frozen.forward(v); };
      set_fast_inference(false);
      const Timing eager = time_passes(eager_fn, x, a->passes);
      set_fast_inference(true);
      const Timing folded = time_passes(eager_fn, x, a->passes);
      const Timing ours = time_passes(frozen_fn, x, a->passes);
      // the bf16 frozen path, where the CPU has oneDNN's bf16 kernels: its own
      // output difference (not in worst_rel, which is about fp32 rounding)
      Timing ours_bf16;
      double rel_bf16 = -1;
      std::string bf16_why;
      if (cpu_has_bf16_convolutions()) {
        try {
          FrozenNetwork fb(*net, sizes, /*bf16=*/true);
          torch::NoGradGuard ng;
          rel_bf16 = (ref - fb.forward(x)).abs().max().item<double>() /
                     std::max(1e-30, ref.abs().max().item<double>());
          ours_bf16 =
              time_passes([&](const torch::Tensor& v) { return fb.forward(v); }, x, a->passes);
        } catch (const std::exception& e) {
          bf16_why = std::string(e.what()).substr(0, 300);
        }
      } else {
        bf16_why = "this CPU lacks AVX-512 BW/VL/DQ for oneDNN's bf16 convolutions";
      }
      worst_bf16 = std::max(worst_bf16, rel_bf16);
      if (!bf16_why.empty()) bf16_not_measured = bf16_why;
      if (r.in.layout == Layout::Volume)
        vol_net = net, vol_x = x, vol_y = ref, vol_ours_ms = ours.mean_ms;
      const std::string bf16_cell =
          bf16_why.empty() ? fmt::format("{:>8.2f} ± {:<6.2f}", ours_bf16.mean_ms, ours_bf16.std_ms)
                           : fmt::format("{:>17}", "not measured");
      fmt::print(
          "  {:<27} {:<11} {:>8.2f} ± {:<6.2f} {} {:>8.2f} ± {:<6.2f} {:>11.2f} ± "
          "{:<6.2f} {:>8.2f}x {:>8.2f} ± {:.2f}\n",
          r.label, r.in.str().substr(0, r.in.str().find(' ')), ours.mean_ms, ours.std_ms, bf16_cell,
          folded.mean_ms, folded.std_ms, eager.mean_ms, eager.std_ms, eager.mean_ms / ours.mean_ms,
          r.paper_ms, r.paper_std);
      out["rows"].push_back({{"network", r.label},
                             {"input", r.in.str()},
                             {"octbench_ms", {ours.mean_ms, ours.std_ms}},
                             {"folded_batchnorm_ms", {folded.mean_ms, folded.std_ms}},
                             {"libtorch_eager_ms", {eager.mean_ms, eager.std_ms}},
                             {"speedup", eager.mean_ms / ours.mean_ms},
                             {"frozen_prepare_s", frozen.prepare_seconds()},
                             {"prepacked_convolutions", frozen.prepacked_convolutions()},
                             {"max_relative_output_difference", rel},
                             {"octbench_bf16_ms",
                              bf16_why.empty() ? nlohmann::json{ours_bf16.mean_ms, ours_bf16.std_ms}
                                               : nlohmann::json(nullptr)},
                             {"bf16_max_relative_output_difference",
                              rel_bf16 >= 0 ? nlohmann::json(rel_bf16) : nlohmann::json(nullptr)},
                             {"paper_gpu_ms", {r.paper_ms, r.paper_std}}});
    }
    set_fast_inference(before);
    fmt::print(
        "  octbench: traced and frozen (TorchScript), oneDNN with prepacked weights; folded BN: "
        "BatchNorm folded, oneDNN per call.\n  Outputs of all three agree to {:.1e} of their "
        "largest value (BatchNorm statistics set trained-like).\n",
        worst_rel);
    if (bf16_not_measured.empty())
      fmt::print(
          "  bf16 frozen: the same trace with bf16 weights (BatchNorm folded) and activations; "
          "outputs within {:.1e} of the largest fp32 value (the error on trained models: "
          "`evaluate --inference frozen-bf16`).\n",
          worst_bf16);
    else
      fmt::print("  bf16 frozen not measured: {}\n", bf16_not_measured);

    // octbench's fp32 training steps come in two halves, one before the
    // reference runs and one after, so that a slow drift of the shared
    // machine weighs on both sides of the ratio alike.
    const int64_t td = std::max<int64_t>(1, a->size / 4);
    torch::manual_seed(2);
    const auto xb = torch::rand({a->batch, 1, td, a->size, a->size}),
               yb = torch::rand({a->batch, 3});
    std::vector<double> ours_s;
    bool first_half_done = false;
    auto first_half = [&] {  // after the weights are exported: training changes them
      if (first_half_done || a->train_steps == 0) return;
      ours_s = train_step_seconds(*vol_net, xb, yb, a->train_steps / 2, a->train_warmup, false);
      first_half_done = true;
    };

    // The PyTorch reference: the same Inception3D, weights and threads.
    nlohmann::json ref_json;
    std::string ref_why;
    if (a->reference != "none") {
      const fs::path script = a->script.empty() ? fs::read_symlink("/proc/self/exe").parent_path() /
                                                      "reference_inception3d.py"
                                                : fs::path(a->script);
      const fs::path dir =
          fs::temp_directory_path() / fmt::format("octbench-bench-{}", static_cast<long>(getpid()));
      if (!fs::exists(script)) {
        ref_why = "reference script " + script.string() + " not found (pass --reference-script)";
      } else if (run_command(quote(a->python) + " -c 'import torch'").rc != 0) {
        ref_why = a->python +
                  " cannot import torch: install python3-torch (scripts/install-deps.sh) or pass "
                  "--python";
      } else {
        export_for_reference(*vol_net, vol_x, vol_y, dir);
        first_half();
        const auto c = run_command(fmt::format(
            "{} {} --threads {} --size {} --width {} --passes {} --train-steps {} --train-warmup "
            "{} "
            "--batch {} --weights {}",
            quote(a->python), quote(script.string()), at::get_num_threads(), a->size, a->width,
            a->passes, a->train_steps, a->train_warmup, a->batch, quote(dir.string())));
        const auto brace = c.output.rfind("\n{");
        const std::string last = brace == std::string::npos ? c.output : c.output.substr(brace + 1);
        if (c.rc == 0) ref_json = nlohmann::json::parse(last, nullptr, false);
        if (c.rc != 0 || ref_json.is_discarded() || !ref_json.is_object()) {
          ref_why = fmt::format("reference exited with {}: {}", c.rc, c.output.substr(0, 2000));
          ref_json = nullptr;
        }
        std::error_code ec;
        fs::remove_all(dir, ec);
      }
      if (a->reference == "require" && !ref_why.empty())
        throw std::runtime_error("bench --reference require: " + ref_why);
    }
    if (ref_json.is_object()) {
      const double eager_ms = ref_json["eager_ms"][0].get<double>();
      ref_json["octbench_speedup_vs_eager"] = eager_ms / vol_ours_ms;
      ref_json["octbench_parameters"] = count_parameters(*vol_net);
      fmt::print(
          "PyTorch reference (bench/reference_inception3d.py, torch {}, {} threads, same weights: "
          "{} parameters, outputs agree to {:.1e} of their largest value), Inception3D (Vol.):\n",
          ref_json["torch_version"].get<std::string>(), ref_json["threads"].get<int>(),
          ref_json["parameters"].get<int64_t>(),
          ref_json["max_abs_output_difference"].get<double>() /
              std::max(1e-30, vol_y.abs().max().item<double>()));
      fmt::print("  PyTorch eager              {:>10.2f} ± {:<6.2f} ms   octbench {:.2f}x faster\n",
                 eager_ms, ref_json["eager_ms"][1].get<double>(), eager_ms / vol_ours_ms);
      if (ref_json["frozen_ms"].is_array()) {
        const double frozen_ms = ref_json["frozen_ms"][0].get<double>();
        ref_json["octbench_speedup_vs_frozen"] = frozen_ms / vol_ours_ms;
        fmt::print(
            "  TorchScript frozen         {:>10.2f} ± {:<6.2f} ms   octbench {:.2f}x faster\n",
            frozen_ms, ref_json["frozen_ms"][1].get<double>(), frozen_ms / vol_ours_ms);
      } else {
        fmt::print("  TorchScript frozen         not measured: {}\n",
                   ref_json.value("frozen_error", std::string("unknown")));
      }
      out["reference"] = ref_json;
    } else if (a->reference != "none") {
      fmt::print("PyTorch reference: not run: {}\n", ref_why);
      out["reference"] = {{"error", ref_why}};
    }

    first_half();
    if (a->train_steps > 0) {
      for (double t : train_step_seconds(*vol_net, xb, yb, a->train_steps - a->train_steps / 2,
                                         a->train_warmup, false))
        ours_s.push_back(t);
      const Throughput ours = throughput(ours_s, a->batch);
      std::vector<double> bf16_s;
      std::string bf16_error;
      if (!cpu_has_bf16_convolutions()) {
        bf16_error = "this CPU lacks AVX-512 BW/VL/DQ for oneDNN's bf16 convolutions";
      } else {
        try {
          bf16_s = train_step_seconds(*vol_net, xb, yb, a->train_steps, a->train_warmup, true);
        } catch (const std::exception& e) {
          bf16_error = std::string(e.what()).substr(0, 300);
        }
      }
      const Throughput bf16 = bf16_s.empty() ? Throughput{} : throughput(bf16_s, a->batch);
      nlohmann::json tr{{"network", "Inception3D (Vol.)"},
                        {"batch", a->batch},
                        {"steps", a->train_steps},
                        {"warmup_steps", a->train_warmup},
                        {"octbench_samples_per_s", ours.median},
                        {"octbench_step_s", ours_s}};
      if (bf16_error.empty()) {
        tr["octbench_bf16_samples_per_s"] = bf16.median;
        tr["octbench_bf16_step_s"] = bf16_s;
      } else {
        tr["bf16_error"] = bf16_error;
      }
      const bool have_ref = ref_json.is_object() && ref_json.contains("train_samples_per_s");
      Throughput theirs;
      if (have_ref) {
        theirs.median = theirs.low = theirs.high = ref_json["train_samples_per_s"].get<double>();
        if (ref_json.contains("train_step_s"))
          theirs = throughput(ref_json["train_step_s"].get<std::vector<double>>(), a->batch);
      }
      std::vector<double> theirs_s;
      if (have_ref && ref_json.contains("train_step_s"))
        theirs_s = ref_json["train_step_s"].get<std::vector<double>>();
      auto vs = [&](double v, const std::vector<double>& steps) {
        if (!have_ref) return std::string();
        const auto [lo, hi] = ratio_interval(steps, theirs_s);
        return fmt::format(" ({:.2f}x the reference{})", v / theirs.median,
                           std::isnan(lo)
                               ? std::string()
                               : fmt::format(", 95 % bootstrap interval {:.2f} to {:.2f}", lo, hi));
      };
      auto spread = [](const Throughput& t) {
        return fmt::format("{:.3f} samples/s (steps {:.3f} to {:.3f})", t.median, t.low, t.high);
      };
      if (have_ref) {
        tr["reference_samples_per_s"] = theirs.median;
        tr["ratio"] = ours.median / theirs.median;
        const auto [lo, hi] = ratio_interval(ours_s, theirs_s);
        if (!std::isnan(lo)) tr["ratio_ci95"] = {lo, hi};
        if (bf16_error.empty()) tr["bf16_ratio"] = bf16.median / theirs.median;
      }
      fmt::print(
          "training, Inception3D (Vol.), Adam, batch {}, median of {} steps after {} untimed:\n",
          a->batch, a->train_steps, a->train_warmup);
      if (have_ref) fmt::print("  PyTorch eager fp32 {}\n", spread(theirs));
      fmt::print("  octbench fp32 {}{}\n", spread(ours), vs(ours.median, ours_s));
      if (bf16_error.empty())
        fmt::print("  octbench bf16 {}{} (train --precision bf16; see README for accuracy)\n",
                   spread(bf16), vs(bf16.median, bf16_s));
      else
        fmt::print("  octbench bf16 not measured: {}\n", bf16_error);
      out["training"] = tr;
    }
    if (!a->json.empty()) write_text_atomic(a->json, out.dump(2) + "\n");
    return 0;
  };
}

}  // namespace octb
