// `octbench evaluate --model RUN --dataset FILE`: a trained model on a dataset split.
#include <fmt/format.h>

#include <CLI/CLI.hpp>

#include "label_max.h"
#include "octbench/atomic_file.h"
#include "octbench/cli.h"
#include "octbench/dataset.h"
#include "octbench/error.h"
#include "octbench/evaluation.h"
#include "octbench/method.h"
#include "octbench/provenance.h"
#include "octbench/run_cell.h"

namespace octb {

OCTB_CLI_COMMAND(evaluate, "re-evaluate a trained run's model on a dataset split")
(CLI::App& sub, const GlobalOptions& g) {
  struct Args {
    std::string model, dataset, split = "test", label_max, out;
  };
  auto a = std::make_shared<Args>();
  sub.add_option("--model", a->model, "run folder written by `octbench train`")->required();
  sub.add_option("--dataset", a->dataset, "dataset .h5")->required();
  sub.add_option("--split", a->split, "train | val | test")
      ->check(CLI::IsMember({"train", "val", "test"}));
  sub.add_option("--label-max", a->label_max, "per-component maxima for the normalised MSE");
  sub.add_option("--out", a->out, "write the metrics JSON here (default: print only)");
  return [a, &g] {
    auto method = load_trained_method(a->model);
    auto data = Dataset::open(a->dataset);
    const auto& idx = data->split(a->split);
    if (idx.empty())
      throw InputError(fmt::format("dataset '{}': split '{}' is empty", a->dataset, a->split));
    const Predictions pred = method->predict(*data, idx);
    auto m = evaluate_poses(pred.poses, select_rows(data->poses(), idx),
                            parse_label_max(a->label_max, *data));
    if (!pred.failures.empty() || !pred.details.empty()) m["failures"] = pred.failures.size();
    nlohmann::json out{{"schema_version", 2},
                       {"kind", "octbench.metrics"},
                       {"status", "ok"},
                       {"provenance", provenance(at::get_num_threads(), 0, g.device)},
                       {"method", method->config()},
                       {"split", a->split},
                       {"metrics", m}};
    fmt::print("{} on {} split '{}' ({} volumes):\n", a->model, a->dataset, a->split, idx.size());
    print_metrics(m);
    if (!a->out.empty()) write_text_atomic(a->out, out.dump(2) + "\n");
    return 0;
  };
}

}  // namespace octb
