// `octbench peak`: the throughput this CPU reaches through LibTorch (oneDNN /
// MKL) on a large GEMM and on an architecture's own convolutions (forward,
// backward data, backward weights), in fp32 and bf16, so that every speed of
// the project can be stated as a fraction of what the machine can do
// (docs/performance.md).
#include <fmt/format.h>
#include <torch/csrc/jit/frontend/tracer.h>
#include <torch/torch.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <map>

#include "octbench/architecture.h"
#include "octbench/atomic_file.h"
#include "octbench/cli.h"
#include "octbench/error.h"
#include "octbench/frozen_network.h"
#include "octbench/layers.h"
#include "octbench/op_profile.h"
#include "octbench/provenance.h"
#include "octbench/trainer.h"
#include "timing.h"

namespace octb {
namespace {

// One convolution of the network, as the tracer saw it (batch 1).
struct ConvShape {
  std::vector<int64_t> input, weight, stride, padding, dilation;
  int64_t groups = 1;
  bool bias = false;
  bool operator<(const ConvShape& o) const {
    return std::tie(input, weight, stride, padding, dilation, groups, bias) <
           std::tie(o.input, o.weight, o.stride, o.padding, o.dilation, o.groups, o.bias);
  }
  std::string str() const {
    return fmt::format("{} * {} s{} p{}{}", fmt::join(input, "x"), fmt::join(weight, "x"),
                       fmt::join(stride, ""), fmt::join(padding, ""),
                       groups > 1 ? fmt::format(" g{}", groups) : std::string());
  }
};

// Every convolution of `net` on an input of `sizes` (with its count), from a
// trace: works for any registered architecture, plugins' included.
std::map<ConvShape, int> convolutions(Network& net, const std::vector<int64_t>& sizes) {
  std::shared_ptr<torch::jit::Graph> graph;
  try {
    graph = trace_network(net, sizes);  // plain aten convolutions, BatchNorm unfolded
  } catch (const std::exception& e) {
    throw Error(
        fmt::format("peak: cannot trace the network: {}", std::string(e.what()).substr(0, 300)));
  }
  std::map<ConvShape, int> out;
  for (const auto* n : graph->nodes()) {
    const std::string kind = n->kind().toQualString();
    if (kind != "aten::_convolution" && kind != "aten::conv3d" && kind != "aten::conv2d" &&
        kind != "aten::convolution")
      continue;
    auto sizes_of = [](const torch::jit::Value* v) {
      auto t = v->type()->cast<c10::TensorType>();
      auto s = t ? t->sizes().concrete_sizes() : c10::nullopt;
      return s ? *s : std::vector<int64_t>();
    };
    // an int list: a constant, or a prim::ListConstruct of constants
    auto ints = [&](size_t i) {
      const torch::jit::Value* v = n->input(i);
      if (auto iv = torch::jit::toIValue(v)) return iv->toIntVector();
      std::vector<int64_t> out;
      const torch::jit::Node* p = v->node();
      if (p->kind() != c10::prim::ListConstruct)
        throw Error(fmt::format("peak: {} argument {} is not a constant list", kind, i));
      for (const auto* e : p->inputs()) {
        auto iv = torch::jit::toIValue(e);
        if (!iv || !iv->isInt())
          throw Error(fmt::format("peak: {} argument {} is not constant", kind, i));
        out.push_back(iv->toInt());
      }
      return out;
    };
    auto integer = [&](size_t i) {
      auto iv = torch::jit::toIValue(n->input(i));
      if (!iv || !iv->isInt())
        throw Error(fmt::format("peak: {} argument {} is not constant", kind, i));
      return iv->toInt();
    };
    ConvShape c;
    c.input = sizes_of(n->input(0));
    c.weight = sizes_of(n->input(1));
    if (c.input.empty() || c.weight.empty()) continue;
    c.bias = !n->input(2)->type()->cast<c10::NoneType>();
    c.stride = ints(3);
    c.padding = ints(4);
    c.dilation = ints(5);
    c.groups = integer(kind == "aten::_convolution" || kind == "aten::convolution" ? 8 : 6);
    ++out[c];
  }
  return out;
}

using Clock = std::chrono::steady_clock;

// Wall time per phase: `to(p)` ends the current phase and starts p.
struct PhaseClock {
  std::map<std::string, double> wall;
  std::string current;
  Clock::time_point since = Clock::now();
  void to(const std::string& p) {
    const auto now = Clock::now();
    if (!current.empty()) wall[current] += std::chrono::duration<double>(now - since).count();
    current = p;
    since = now;
  }
};

// `steps` whole training steps as the trainer takes them (a random batch drawn
// from a pool, training_step with Adam, the EMA update), after `warmup`
// untimed ones, with every operator's self time by phase and class.
nlohmann::json profile_training(Network& net, std::vector<int64_t> sizes, int64_t batch,
                                int64_t steps, int64_t warmup, bool bf16, double fwd_flops,
                                double first_flops, double gemm_gflops) {
  torch::AutoGradMode grad(true);
  torch::manual_seed(2);
  net.train();
  sizes[0] = 2 * batch;
  const auto pool_x = torch::randn(sizes);
  const auto pool_y = 0.5 * torch::randn({2 * batch, 3});
  torch::optim::Adam opt(net.parameters(), torch::optim::AdamOptions(1e-4));
  WeightState ema = copy_weights(net);
  auto step = [&](const std::function<void(const char*)>& phase) {
    phase("batch");
    const auto idx = torch::randperm(2 * batch, torch::kInt64).slice(0, 0, batch);
    const auto xb = pool_x.index_select(0, idx), yb = pool_y.index_select(0, idx);
    (void)training_step(net, opt, xb, yb, bf16, {}, phase);
    phase("ema");
    ema_update(ema, net, 0.99);
  };
  for (int64_t i = 0; i < warmup; ++i) step([](const char*) {});
  PhaseClock clock;
  std::vector<double> step_s;
  std::vector<OpProfile::Entry> entries;
  {
    OpProfile prof;
    for (int64_t i = 0; i < steps; ++i) {
      const auto t0 = Clock::now();
      step([&](const char* p) {
        clock.to(p);
        prof.set_phase(p);
      });
      clock.to("");
      prof.set_phase("(none)");
      step_s.push_back(std::chrono::duration<double>(Clock::now() - t0).count());
    }
    entries = prof.entries();
  }
  net.eval();
  const double n = static_cast<double>(steps);
  const Spread per_step = spread_of(step_s);
  const double mean = per_step.mean_s, sd = per_step.std_s;
  // columns: the phases that do the work; the rest (batch, zero_grad, loss) together
  const std::vector<std::string> cols{"forward", "backward", "optimizer", "ema", "rest"};
  auto column = [&](const std::string& phase) {
    return std::find(cols.begin(), cols.end(), phase) != cols.end() ? phase : std::string("rest");
  };
  std::map<std::string, std::map<std::string, double>> by_class;
  std::map<std::string, double> self_in;
  for (const auto& e : entries) {
    by_class[operator_class(e.op)][column(e.phase)] += e.self_s / n;
    self_in[column(e.phase)] += e.self_s / n;
  }
  std::map<std::string, double> wall;
  for (const auto& [p, w] : clock.wall) wall[column(p)] += w / n;
  for (const auto& c : cols) by_class["outside operators"][c] = std::max(0.0, wall[c] - self_in[c]);
  std::vector<std::pair<double, std::string>> order;
  for (const auto& [k, v] : by_class) {
    double tot = 0;
    for (const auto& [c, x] : v) tot += x;
    order.emplace_back(tot, k);
  }
  std::sort(order.rbegin(), order.rend());

  const char* type = bf16 ? "bf16" : "fp32";
  fmt::print(
      "  training step, {} (batch {}, {} steps after {} untimed): {:.3f} ± {:.3f} s per step, "
      "{:.2f} samples/s\n",
      type, batch, steps, warmup, mean, sd, static_cast<double>(batch) / mean);
  fmt::print("    {:<22}", "s per step");
  for (const auto& c : cols) fmt::print(" {:>9}", c);
  fmt::print(" {:>9} {:>7}\n", "total", "share");
  nlohmann::json classes;
  for (const auto& [tot, k] : order) {
    fmt::print("    {:<22}", k);
    for (const auto& c : cols) fmt::print(" {:9.4f}", by_class[k][c]);
    fmt::print(" {:9.4f} {:6.1f}%\n", tot, 100 * tot / mean);
    classes[k] = by_class[k];
    classes[k]["total"] = tot;
  }
  fmt::print("    {:<22}", "phase wall time");
  double wall_all = 0;
  for (const auto& c : cols) fmt::print(" {:9.4f}", wall[c]), wall_all += wall[c];
  fmt::print(" {:9.4f}\n", wall_all);
  // convolution throughput inside the step: forward, and backward (data and
  // weights, but no data gradient for the convolutions fed by the input)
  const double conv_f = by_class["convolution"]["forward"],
               conv_b = by_class["convolution"]["backward"];
  const double gf_f = conv_f > 0 ? fwd_flops / conv_f / 1e9 : 0,
               gf_b = conv_b > 0 ? (2 * fwd_flops - first_flops) / conv_b / 1e9 : 0;
  fmt::print(
      "    convolutions in the step: forward {:.1f} GFLOP/s, backward {:.1f} GFLOP/s "
      "({:.0f} % / {:.0f} % of the {} GEMM)\n",
      gf_f, gf_b, 100 * gf_f / gemm_gflops, 100 * gf_b / gemm_gflops, type);
  nlohmann::json ops = nlohmann::json::array();
  for (size_t i = 0; i < entries.size() && i < 40; ++i)
    ops.push_back({{"op", entries[i].op},
                   {"phase", entries[i].phase},
                   {"class", operator_class(entries[i].op)},
                   {"s_per_step", entries[i].self_s / n},
                   {"calls_per_step", static_cast<double>(entries[i].calls) / n}});
  fmt::print("    largest operators (self time per step):");
  for (size_t i = 0; i < entries.size() && i < 6; ++i)
    fmt::print("{} {} in {} {:.3f} s", i ? "," : "", entries[i].op, entries[i].phase,
               entries[i].self_s / n);
  fmt::print("\n");
  return {{"steps", steps},
          {"warmup_steps", warmup},
          {"batch", batch},
          {"step_s", {mean, sd}},
          {"samples_per_s", static_cast<double>(batch) / mean},
          {"phase_wall_s", wall},
          {"classes", classes},
          {"convolution_gflops", {{"forward", gf_f}, {"backward", gf_b}}},
          {"operators", ops}};
}

}  // namespace

OCTB_CLI_COMMAND(peak,
                 "this CPU's fp32 / bf16 throughput through LibTorch: a large GEMM and an "
                 "architecture's own convolutions (forward, backward data, backward weights)")
(CLI::App& sub, const GlobalOptions&) {
  struct Args {
    int64_t gemm = 2048, size = 64, batch = 15, reps = 5, profile_steps = 0, warmup_steps = 2;
    double width = 1.0;
    bool skip_convolutions = false;
    std::string architecture = "inception", json;
  };
  auto a = std::make_shared<Args>();
  sub.add_option("--gemm", a->gemm, "GEMM edge (N x N times N x N)")
      ->check(CLI::Range(int64_t{64}, int64_t{16384}));
  sub.add_option("--architecture", a->architecture, "a registered architecture (volume input)");
  sub.add_option("--size", a->size, "lateral input size (depth is size/4; the paper: 64)")
      ->check(CLI::Range(int64_t{8}, int64_t{512}));
  sub.add_option("--width", a->width, "width multiplier (1 = published widths)")
      ->check(CLI::Range(0.05, 4.0));
  sub.add_option("--batch", a->batch, "batch of the convolutions (the paper's training: 15)")
      ->check(CLI::Range(int64_t{1}, int64_t{1024}));
  sub.add_option("--reps", a->reps, "timed repetitions of each operation (after one untimed)")
      ->check(CLI::Range(int64_t{2}, int64_t{100000}));
  sub.add_option("--profile-steps", a->profile_steps,
                 "then profile this many whole training steps (the trainer's step: Adam, EMA) by "
                 "operator class (0: none)")
      ->check(CLI::Range(int64_t{0}, int64_t{10000}));
  sub.add_option("--warmup-steps", a->warmup_steps, "untimed training steps before the profile")
      ->check(CLI::Range(int64_t{1}, int64_t{10000}));
  sub.add_flag("--skip-convolutions", a->skip_convolutions,
               "do not time the convolutions one by one (only the GEMM and the profile)");
  sub.add_option("--json", a->json, "also write the figures as JSON here");
  return [a] {
    torch::NoGradGuard ng;
    const bool bf16_ok = cpu_has_bf16_convolutions();
    std::vector<torch::ScalarType> types{torch::kFloat32};
    if (bf16_ok) types.push_back(torch::kBFloat16);
    auto name = [](torch::ScalarType t) { return t == torch::kFloat32 ? "fp32" : "bf16"; };
    nlohmann::json out{{"schema_version", 1},
                       {"kind", "octbench.peak"},
                       {"provenance", provenance(at::get_num_threads(), 0, "cpu")},
                       {"reps", a->reps}};
    fmt::print("peak throughput, {} threads, {} timed repetitions each (mean ± std){}\n",
               at::get_num_threads(), a->reps,
               bf16_ok ? "" : "; bf16 not measured: this CPU lacks AVX-512 BW/VL/DQ");
    // GEMM
    std::map<std::string, double> gemm_gflops;
    torch::manual_seed(1);
    for (auto t : types) {
      auto x = torch::randn({a->gemm, a->gemm}).to(t), y = torch::randn({a->gemm, a->gemm}).to(t);
      const Spread s = time_calls([&] { (void)torch::mm(x, y); }, a->reps);
      const double gf = 2.0 * std::pow(static_cast<double>(a->gemm), 3) / s.mean_s / 1e9;
      gemm_gflops[name(t)] = gf;
      fmt::print("  GEMM {}^3 {}: {:8.1f} GFLOP/s ({:.2f} ± {:.2f} ms)\n", a->gemm, name(t), gf,
                 s.mean_s * 1e3, s.std_s * 1e3);
      out["gemm"][name(t)] = {{"n", a->gemm}, {"gflops", gf}, {"seconds", {s.mean_s, s.std_s}}};
    }
    // the architecture's convolutions
    const int64_t d = std::max<int64_t>(1, a->size / 4);
    const InputShape in{Layout::Volume, 1, {d, a->size, a->size}};
    torch::manual_seed(1);
    auto net = make_network(a->architecture, in, 3, {{"width", a->width}});
    auto sizes = in.sizes();
    sizes.insert(sizes.begin(), 1);
    const auto convs = convolutions(*net, sizes);
    if (convs.empty())
      throw InputError(
          fmt::format("peak: architecture '{}' has no convolutions to time", a->architecture));
    int total = 0;
    for (const auto& [c, k] : convs) total += k;
    fmt::print("{} at {} (width {}, batch {}): {} convolutions, {} distinct shapes\n",
               a->architecture, in.str(), a->width, a->batch, total, convs.size());
    out["network"] = {{"architecture", a->architecture},
                      {"input", in.str()},
                      {"width", a->width},
                      {"batch", a->batch},
                      {"convolutions", total},
                      {"shapes", convs.size()}};
    // FLOPs of one forward pass at the batch, and of the first convolutions (fed
    // by the network's input, so without a gradient to their input in training)
    double step_flops = 0, first_flops = 0;
    for (const auto& entry : convs) {
      const auto& c = entry.first;
      double per = 2.0 * static_cast<double>(a->batch);
      const int64_t spatial = static_cast<int64_t>(c.input.size()) - 2;
      for (int64_t i = 0; i < spatial; ++i) {
        const int64_t k = c.weight[static_cast<size_t>(i + 2)],
                      st = c.stride[static_cast<size_t>(i)], p = c.padding[static_cast<size_t>(i)],
                      dl = c.dilation[static_cast<size_t>(i)];
        per *= static_cast<double>(
            (c.input[static_cast<size_t>(i + 2)] + 2 * p - dl * (k - 1) - 1) / st + 1);
      }
      for (size_t i = 0; i < c.weight.size(); ++i) per *= static_cast<double>(c.weight[i]);
      step_flops += entry.second * per;
      if (std::equal(c.input.begin() + 1, c.input.end(), sizes.begin() + 1, sizes.end()))
        first_flops += entry.second * per;
    }
    const std::vector<torch::ScalarType> conv_types =
        a->skip_convolutions ? std::vector<torch::ScalarType>{} : types;
    for (auto t : conv_types) {
      std::map<std::string, double> seconds, var;
      double flops = 0;
      nlohmann::json rows = nlohmann::json::array();
      for (const auto& entry : convs) {
        // Plain references, not a structured binding: C++17 lambdas cannot capture those.
        const auto& c = entry.first;
        const int k = entry.second;
        auto xs = c.input;
        xs[0] = a->batch;
        auto x = torch::randn(xs).to(t), w = (torch::randn(c.weight) * 0.05).to(t);
        auto b = c.bias ? torch::zeros({c.weight[0]}).to(t) : torch::Tensor();
        const std::vector<int64_t> opad(c.stride.size(), 0);
        auto fwd = [&] {
          return at::convolution(x, w, b, c.stride, c.padding, c.dilation, false, opad, c.groups);
        };
        auto y = fwd();
        auto gy = torch::randn_like(y);
        double per = 2.0 * static_cast<double>(y.numel());  // multiply-adds per output, times 2
        for (size_t i = 1; i < c.weight.size(); ++i) per *= static_cast<double>(c.weight[i]);
        c10::optional<at::IntArrayRef> bias_sizes;
        std::vector<int64_t> bs{c.weight[0]};
        if (c.bias) bias_sizes = at::IntArrayRef(bs);
        auto backward = [&](std::array<bool, 3> mask) {
          (void)at::convolution_backward(gy, x, w, bias_sizes, c.stride, c.padding, c.dilation,
                                         false, opad, c.groups, mask);
        };
        const Spread f = time_calls([&] { (void)fwd(); }, a->reps);
        const Spread bd = time_calls([&] { backward({true, false, false}); }, a->reps);
        const Spread bw = time_calls([&] { backward({false, true, false}); }, a->reps);
        for (const auto& [pass, s] : {std::pair<const char*, Spread>{"forward", f},
                                      {"backward_data", bd},
                                      {"backward_weights", bw}}) {
          seconds[pass] += k * s.mean_s;
          var[pass] += k * k * s.std_s * s.std_s;
        }
        flops += k * per;
        rows.push_back({{"shape", c.str()},
                        {"count", k},
                        {"gflop", per / 1e9},
                        {"forward_s", {f.mean_s, f.std_s}},
                        {"backward_data_s", {bd.mean_s, bd.std_s}},
                        {"backward_weights_s", {bw.mean_s, bw.std_s}}});
      }
      fmt::print("  {} ({:.1f} GFLOP per pass):\n", name(t), flops / 1e9);
      nlohmann::json passes;
      double all = 0;
      for (const char* pass : {"forward", "backward_data", "backward_weights"}) {
        const double gf = flops / seconds[pass] / 1e9;
        all += seconds[pass];
        fmt::print("    {:<17} {:8.3f} ± {:.3f} s  {:8.1f} GFLOP/s  {:5.1f} % of the {} GEMM\n",
                   pass, seconds[pass], std::sqrt(var[pass]), gf, 100 * gf / gemm_gflops[name(t)],
                   name(t));
        passes[pass] = {{"seconds", {seconds[pass], std::sqrt(var[pass])}},
                        {"gflops", gf},
                        {"fraction_of_gemm", gf / gemm_gflops[name(t)]}};
      }
      const double gf = 3 * flops / all / 1e9;
      fmt::print("    {:<17} {:8.3f} s          {:8.1f} GFLOP/s  {:5.1f} % of the {} GEMM\n",
                 "all three", all, gf, 100 * gf / gemm_gflops[name(t)], name(t));
      passes["all"] = {
          {"seconds", all}, {"gflops", gf}, {"fraction_of_gemm", gf / gemm_gflops[name(t)]}};
      out["convolutions"][name(t)] = {
          {"gflop_per_pass", flops / 1e9}, {"passes", passes}, {"shapes", rows}};
    }
    if (a->profile_steps > 0)
      for (auto t : types) {
        const bool bf16 = t == torch::kBFloat16;
        out["training_step"][name(t)] =
            profile_training(*net, sizes, a->batch, a->profile_steps, a->warmup_steps, bf16,
                             step_flops, first_flops, gemm_gflops[name(t)]);
      }
    if (!a->json.empty()) write_text_atomic(a->json, out.dump(2) + "\n");
    return 0;
  };
}

}  // namespace octb
