// Training-step and inference benchmarks: Inception3D at the paper's input
// (batch 15, 1x16x64x64) and at a CPU-sized preset (size 32, width 0.5).
// items/s = training samples/s.
#include <benchmark/benchmark.h>
#include <fmt/format.h>

#include <cstdlib>
#include <thread>

#include "octbench/architecture.h"
#include "octbench/frozen_network.h"
#include "octbench/trainer.h"

using namespace octb;

// Compute threads: OCTB_BENCH_THREADS, default all cores.
static void set_threads() {
  const char* e = std::getenv("OCTB_BENCH_THREADS");
  torch::set_num_threads(e ? std::atoi(e) : static_cast<int>(std::thread::hardware_concurrency()));
}

static void BM_TrainStep(benchmark::State& state) {
  set_threads();
  const int64_t size = state.range(0);
  const double width = state.range(1) / 100.0;
  const int64_t batch = 15;
  InputShape in{Layout::Volume, 1, {size / 4, size, size}};
  torch::manual_seed(1);
  auto net = make_network("inception", in, 3, {{"width", width}});
  net->train();
  torch::optim::Adam opt(net->parameters(), torch::optim::AdamOptions(1e-4));
  auto x = torch::rand({batch, 1, size / 4, size, size}), y = torch::rand({batch, 3});
  for (auto _ : state) {
    training_step(*net, opt, x, y, /*bf16=*/false);
  }
  state.SetItemsProcessed(state.iterations() * batch);
  state.SetLabel(fmt::format("inception width {} at {}x{}x{}, batch 15, {} threads", width, size,
                             size, size / 4, at::get_num_threads()));
}
BENCHMARK(BM_TrainStep)
    ->Args({64, 100})
    ->Args({32, 50})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinTime(5);

static void BM_InferOne(benchmark::State& state) {
  set_threads();
  InputShape in{Layout::Volume, 1, {16, 64, 64}};
  auto net = make_network("inception", in, 3);
  net->eval();
  torch::NoGradGuard ng;
  auto x = torch::rand({1, 1, 16, 64, 64});
  for (auto _ : state) benchmark::DoNotOptimize(net->forward(x));
  state.SetItemsProcessed(state.iterations());
  state.SetLabel(fmt::format("inception, 1x16x64x64, batch 1, {} threads", at::get_num_threads()));
}
BENCHMARK(BM_InferOne)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(3);

// The frozen TorchScript path (octbench bench's "octbench" column).
static void BM_InferOneFrozen(benchmark::State& state) {
  set_threads();
  InputShape in{Layout::Volume, 1, {16, 64, 64}};
  auto net = make_network("inception", in, 3);
  net->eval();
  FrozenNetwork frozen(*net, {1, 1, 16, 64, 64});
  auto x = torch::rand({1, 1, 16, 64, 64});
  for (auto _ : state) benchmark::DoNotOptimize(frozen.forward(x));
  state.SetItemsProcessed(state.iterations());
  state.SetLabel(
      fmt::format("inception frozen, 1x16x64x64, batch 1, {} threads", at::get_num_threads()));
}
BENCHMARK(BM_InferOneFrozen)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(3);
