// One train-and-evaluate job: what `octbench train` runs, and what the suite
// runner runs for each cell.
#pragma once
#include <Eigen/Dense>
#include <map>
#include <nlohmann/json.hpp>
#include <string>

#include "octbench/method.h"
#include "octbench/param.h"
#include "octbench/trainer.h"

namespace octb {

struct CellRequest {
  CellRequest(std::string dataset, std::string out_dir)
      : dataset(std::move(dataset)), out_dir(std::move(out_dir)) {}
  std::string dataset, out_dir;
  std::string method = kDefaultMethod;
  std::map<std::string, ParamValue> method_params;
  TrainOptions train;
  bool resume = false;
  Eigen::VectorXd label_max;  // empty: max |label| of the dataset
  bool print_epochs = true;
  /// A suite cell needs a test split (checked before training); `train`
  /// trains without one and reports that nothing was evaluated.
  bool require_test = true;
};

/// Trains and evaluates on the test split (a dataset without one: trains,
/// saves the model, and metrics.json says "evaluated": false); writes out_dir/metrics.json
/// (status ok, or failed with the error for a non-finite loss), curves.csv,
/// curves.svg, model/ and checkpoints. Returns the metrics.json content.
/// Bad input throws InputError; an existing run without `resume` is refused.
nlohmann::json run_cell(const CellRequest& r);

/// Prints a metrics block (position / orientation / nmse) to stdout.
void print_metrics(const nlohmann::json& metrics);

}  // namespace octb
