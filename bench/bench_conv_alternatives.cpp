// Other ways to compute Inception3D's slowest training convolutions (at the
// paper's input, batch 15; `octbench peak` names them), each against the
// convolution LibTorch runs now. docs/performance.md keeps the figures: on the
// CPUs measured, none of the alternatives is faster, which is why the training
// step keeps LibTorch's own convolutions.
#include <benchmark/benchmark.h>
#include <fmt/format.h>
#include <torch/torch.h>

#include <algorithm>
#include <cstdlib>
#include <thread>

namespace {

void threads() {
  const char* e = std::getenv("OCTB_BENCH_THREADS");
  torch::set_num_threads(e ? std::atoi(e) : static_cast<int>(std::thread::hardware_concurrency()));
}

// Both formulations must agree before one is timed.
bool same(benchmark::State& state, const torch::Tensor& a, const torch::Tensor& b) {
  const double scale = std::max(1e-30, a.abs().max().item<double>());
  if (a.sizes() == b.sizes() && (a - b).abs().max().item<double>() <= 1e-4 * scale) return true;
  state.SkipWithError("the two formulations disagree");
  return false;
}

const std::vector<int64_t> k1{1, 1, 1}, k2{2, 2, 2}, k0{0, 0, 0};

// Backward to the data of the stride-2 convolution 48 -> 64 on 15x48x16x64x64:
// convolution_backward (0), or the same gradient as a transposed convolution (1).
void BM_StrideTwoBackwardData(benchmark::State& state) {
  threads();
  torch::NoGradGuard ng;
  torch::manual_seed(1);
  auto x = torch::randn({15, 48, 16, 64, 64}), w = torch::randn({64, 48, 3, 3, 3}) * 0.05;
  auto gy = torch::randn({15, 64, 8, 32, 32});
  auto via_backward = [&] {
    return std::get<0>(at::convolution_backward(gy, x, w, c10::nullopt, k2, k1, k1, false, k0, 1,
                                                {true, false, false}));
  };
  auto via_transpose = [&] { return at::conv_transpose3d(gy, w, {}, k2, k1, k1, 1, k1); };
  if (!same(state, via_backward(), via_transpose())) return;
  for (auto _ : state) benchmark::DoNotOptimize(state.range(0) ? via_transpose() : via_backward());
  state.SetLabel(state.range(0) ? "conv_transpose3d" : "convolution_backward");
}
BENCHMARK(BM_StrideTwoBackwardData)
    ->Arg(0)
    ->Arg(1)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinTime(3);

// The stride-2 convolution forward, NCDHW (0) or channels-last (1) activations.
void BM_StrideTwoLayout(benchmark::State& state) {
  threads();
  torch::NoGradGuard ng;
  torch::manual_seed(1);
  auto x = torch::randn({15, 48, 16, 64, 64}), w = torch::randn({64, 48, 3, 3, 3}) * 0.05;
  if (state.range(0)) x = x.contiguous(at::MemoryFormat::ChannelsLast3d);
  for (auto _ : state)
    benchmark::DoNotOptimize(at::convolution(x, w, {}, k2, k1, k1, false, k0, 1));
  state.SetLabel(state.range(0) ? "channels-last" : "NCDHW");
}
BENCHMARK(BM_StrideTwoLayout)
    ->Arg(0)
    ->Arg(1)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinTime(3);

// A 1x1x1 convolution 64 -> 64 on 15x64x8x32x32, forward and backward: as a
// convolution (0) or as a batched matrix product (1).
void BM_PointwiseTrain(benchmark::State& state) {
  threads();
  torch::manual_seed(1);
  auto x = torch::randn({15, 64, 8, 32, 32}).requires_grad_(true);
  auto w = (torch::randn({64, 64, 1, 1, 1}) * 0.1).requires_grad_(true);
  auto gy = torch::randn({15, 64, 8, 32, 32});
  auto conv = [&] { return at::convolution(x, w, {}, k1, k0, k1, false, k0, 1); };
  auto mm = [&] {
    return torch::matmul(w.view({64, 64}), x.view({15, 64, -1})).view({15, 64, 8, 32, 32});
  };
  {
    torch::NoGradGuard ng;
    if (!same(state, conv(), mm())) return;
  }
  for (auto _ : state) (state.range(0) ? mm() : conv()).backward(gy);
  state.SetLabel(state.range(0) ? "matmul" : "convolution");
}
BENCHMARK(BM_PointwiseTrain)
    ->Arg(0)
    ->Arg(1)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinTime(3);

// The one-channel stem 1 -> 48 (3x3x3) on 15x1x16x64x64, forward: convolution (0)
// or an explicit im2col and one matrix product (1).
void BM_StemForward(benchmark::State& state) {
  threads();
  torch::NoGradGuard ng;
  torch::manual_seed(1);
  auto x = torch::randn({15, 1, 16, 64, 64}), w = torch::randn({48, 1, 3, 3, 3}) * 0.1;
  auto conv = [&] { return at::convolution(x, w, {}, k1, k1, k1, false, k0, 1); };
  auto im2col = [&] {
    auto p = torch::constant_pad_nd(x, {1, 1, 1, 1, 1, 1});
    auto cols = p.unfold(2, 3, 1).unfold(3, 3, 1).unfold(4, 3, 1).reshape({15, 16 * 64 * 64, 27});
    return torch::matmul(cols, w.view({48, 27}).t())
        .permute({0, 2, 1})
        .reshape({15, 48, 16, 64, 64});
  };
  if (!same(state, conv(), im2col())) return;
  for (auto _ : state) benchmark::DoNotOptimize(state.range(0) ? im2col() : conv());
  state.SetLabel(state.range(0) ? "im2col + matmul" : "convolution");
}
BENCHMARK(BM_StemForward)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(3);

}  // namespace
