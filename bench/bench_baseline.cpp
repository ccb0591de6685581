// Google Benchmark for the classical baseline: zhang_woern's prediction of the
// 20 test volumes (64³, speckled marker B: features, ICP, and with the model
// reference the model fit), fitted once on 100 simulated volumes; 1 and 2
// threads (volumes run in parallel). items/s = volumes/s; the goal is under
// 50 ms per volume on 2 cores.
//   build/bench/octbench_bench --benchmark_filter=ZhangWoern
#include <benchmark/benchmark.h>
#include <torch/torch.h>

#include <filesystem>

#include "octbench/dataset.h"
#include "octbench/method.h"
#include "plugins/datasets/simulator/simulator.h"

using namespace octb;

namespace {
std::shared_ptr<const Dataset> baseline_data() {
  static std::shared_ptr<const Dataset> d = [] {
    const std::string path =
        (std::filesystem::temp_directory_path() / "octbench_bench_baseline_b64.h5").string();
    if (!std::filesystem::exists(path)) {
      SimulatorOptions o("B");
      o.seed = 5;
      simulate_dataset(o, 120, {100, 0, 20}, path);
    }
    return std::shared_ptr<const Dataset>(Dataset::open(path));
  }();
  return d;
}
}  // namespace

// range(0): 0 = reference scan, 1 = marker model; range(1): threads.
static void BM_ZhangWoern(benchmark::State& state) {
  const bool model = state.range(0) == 1;
  at::set_num_threads(static_cast<int>(state.range(1)));
  auto d = baseline_data();
  auto m = make_method("zhang_woern",
                       {{"reference", ParamValue(std::string(model ? "model" : "scan"))}});
  FitContext ctx;
  ctx.data = d;
  m->fit(ctx);
  const auto& test = d->split("test");
  for (auto _ : state) benchmark::DoNotOptimize(m->predict(*d, test).poses);
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(test.size()));
  state.SetLabel(std::string(model ? "model" : "scan") + ", threads " +
                 std::to_string(state.range(1)));
}
BENCHMARK(BM_ZhangWoern)
    ->ArgsProduct({{0, 1}, {1, 2}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
