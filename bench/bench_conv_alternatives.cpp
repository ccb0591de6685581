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

using torch::indexing::None;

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

// The polyphase form of a 3x3x3 stride-2 convolution with padding 1 on even
// sizes. Along one axis, y[o] = w0 x[2o-1] + w1 x[2o] + w2 x[2o+1]: the even
// inputs meet tap 1 alone and the odd ones taps 0 and 2. So the convolution is
// the sum of 8 stride-1 convolutions, one per parity of (d, h, w), with 1- or
// 2-tap kernels (27 taps in all, the FLOPs of the original), and its gradient
// to the data is 8 stride-1 convolutions whose outputs interleave.
// Per parity p of one axis: the kernel taps, and the padding before / after.
struct Phase {
  std::vector<int64_t> taps;
  int64_t before, after;
};
Phase forward_phase(int p) { return p ? Phase{{0, 2}, 1, 0} : Phase{{1}, 0, 0}; }
Phase backward_phase(int p) { return p ? Phase{{2, 0}, 0, 1} : Phase{{1}, 0, 0}; }

torch::Tensor sub_kernel(torch::Tensor w, const Phase (&ph)[3]) {
  for (int a = 0; a < 3; ++a) w = w.index_select(2 + a, torch::tensor(ph[a].taps));
  return w;
}

std::vector<int64_t> pads(const Phase (&ph)[3]) {  // constant_pad_nd: last axis first
  return {ph[2].before, ph[2].after, ph[1].before, ph[1].after, ph[0].before, ph[0].after};
}

torch::Tensor stride_two_forward_polyphase(const torch::Tensor& x, const torch::Tensor& w) {
  torch::Tensor y;
  for (int pd = 0; pd < 2; ++pd)
    for (int ph = 0; ph < 2; ++ph)
      for (int pw = 0; pw < 2; ++pw) {
        const Phase p[3] = {forward_phase(pd), forward_phase(ph), forward_phase(pw)};
        using torch::indexing::Slice;
        auto xs =
            x.index({Slice(), Slice(), Slice(pd, None, 2), Slice(ph, None, 2), Slice(pw, None, 2)});
        auto part = at::convolution(torch::constant_pad_nd(xs, pads(p)), sub_kernel(w, p), {}, k1,
                                    k0, k1, false, k0, 1);
        y = y.defined() ? y.add_(part) : part;
      }
  return y;
}

torch::Tensor stride_two_backward_data_polyphase(const torch::Tensor& gy, const torch::Tensor& w) {
  const auto wt = w.transpose(0, 1);  // the gradient to the data correlates with w^T
  const auto s = gy.sizes();
  auto gx = torch::empty({s[0], wt.size(0), s[2], 2, s[3], 2, s[4], 2}, gy.options());
  for (int pd = 0; pd < 2; ++pd)
    for (int ph = 0; ph < 2; ++ph)
      for (int pw = 0; pw < 2; ++pw) {
        const Phase p[3] = {backward_phase(pd), backward_phase(ph), backward_phase(pw)};
        gx.select(7, pw).select(5, ph).select(3, pd).copy_(at::convolution(
            torch::constant_pad_nd(gy, pads(p)), sub_kernel(wt, p), {}, k1, k0, k1, false, k0, 1));
      }
  return gx.view({s[0], wt.size(0), 2 * s[2], 2 * s[3], 2 * s[4]});
}

// Backward to the data of the stride-2 convolution 48 -> 64 on 15x48x16x64x64:
// convolution_backward (0), the same gradient as a transposed convolution (1),
// or in the polyphase form (2).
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
  auto via_phases = [&] { return stride_two_backward_data_polyphase(gy, w); };
  if (!same(state, via_backward(), via_transpose())) return;
  if (!same(state, via_backward(), via_phases())) return;
  const int64_t form = state.range(0);
  for (auto _ : state)
    benchmark::DoNotOptimize(form == 2 ? via_phases() : form ? via_transpose() : via_backward());
  state.SetLabel(form == 2 ? "polyphase" : form ? "conv_transpose3d" : "convolution_backward");
}
BENCHMARK(BM_StrideTwoBackwardData)
    ->Arg(0)
    ->Arg(1)
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinTime(3);

// The stride-2 convolution forward, NCDHW (0) or channels-last (1)
// activations, or NCDHW in the polyphase form (2).
void BM_StrideTwoLayout(benchmark::State& state) {
  threads();
  torch::NoGradGuard ng;
  torch::manual_seed(1);
  auto x = torch::randn({15, 48, 16, 64, 64}), w = torch::randn({64, 48, 3, 3, 3}) * 0.05;
  const int64_t form = state.range(0);
  auto direct = [&] { return at::convolution(x, w, {}, k2, k1, k1, false, k0, 1); };
  if (form == 2 && !same(state, direct(), stride_two_forward_polyphase(x, w))) return;
  if (form == 1) x = x.contiguous(at::MemoryFormat::ChannelsLast3d);
  for (auto _ : state)
    benchmark::DoNotOptimize(form == 2 ? stride_two_forward_polyphase(x, w) : direct());
  state.SetLabel(form == 2 ? "polyphase" : form ? "channels-last" : "NCDHW");
}
BENCHMARK(BM_StrideTwoLayout)
    ->Arg(0)
    ->Arg(1)
    ->Arg(2)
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
