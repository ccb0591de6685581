// Google Benchmarks for the data path: simulator throughput (full-resolution
// acquisitions, 1 and 2 threads), representation extraction and dataset reads.
//   build/bench/octbench_bench --benchmark_filter=Simulate
#include <benchmark/benchmark.h>
#include <omp.h>

#include <filesystem>

#include "octbench/dataset.h"
#include "octbench/representation.h"
#include "plugins/datasets/simulator/simulator.h"

using namespace octb;

// One full 128x128x512 acquisition stored at 64^3; items/s = acquisitions/s.
static void BM_Simulate(benchmark::State& state) {
  SimulatorOptions o(state.range(0) == 0 ? "A" : "B");
  o.occlusion = state.range(0) == 2;
  omp_set_num_threads(static_cast<int>(state.range(1)));
  Simulator sim(o);
  std::vector<uint8_t> out;
  int64_t i = 0;
  for (auto _ : state) {
    sim.render(i++, out);
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(state.iterations());
  state.SetLabel(std::string(o.marker) + (o.occlusion ? "+occlusion" : "") + ", threads " +
                 std::to_string(state.range(1)));
}
BENCHMARK(BM_Simulate)
    ->ArgsProduct({{0, 1, 2}, {1, 2}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

static void BM_Representation(benchmark::State& state, const char* name) {
  auto r = make_representation(name);
  auto v = torch::randint(0, 256, {64, 64, 64}, torch::kUInt8);
  for (auto _ : state) benchmark::DoNotOptimize(r->compute(v));
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK_CAPTURE(BM_Representation, vol, "vol")->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Representation, vol2d, "vol2d")->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Representation, m3, "m3")->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Representation, d3, "d3")->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Representation, md, "md")->Unit(benchmark::kMicrosecond);

// Reading one 64^3 volume (chunk decompression and checksum) from a dataset file.
static void BM_DatasetRead(benchmark::State& state) {
  const std::string path =
      (std::filesystem::temp_directory_path() / "octbench_bench_read.h5").string();
  if (!std::filesystem::exists(path)) {
    SimulatorOptions o("B");
    simulate_dataset(o, 16, {16, 0, 0}, path);
  }
  auto d = Dataset::open(path);
  int64_t i = 0;
  for (auto _ : state) benchmark::DoNotOptimize(d->volume(i++ % d->size()));
  state.SetItemsProcessed(state.iterations());
  state.SetBytesProcessed(state.iterations() * 64 * 64 * 64);
}
BENCHMARK(BM_DatasetRead)->Unit(benchmark::kMicrosecond);

BENCHMARK_MAIN();
