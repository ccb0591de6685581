// One train-and-evaluate job: what `octbench train` runs, and what the suite
// runner runs for each cell.
#pragma once
#include <Eigen/Dense>
#include <functional>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <string>

#include "octbench/method.h"
#include "octbench/param.h"
#include "octbench/results.h"
#include "octbench/trainer.h"
#include "octbench/uncertainty.h"

namespace octb {

class Dataset;

struct CellRequest {
  CellRequest(std::string dataset, std::string out_dir)
      : dataset(std::move(dataset)), out_dir(std::move(out_dir)) {}
  std::string dataset, out_dir;
  std::string method;  // "": default_method_name()
  std::map<std::string, ParamValue> method_params;
  TrainOptions train;
  bool resume = false;
  Eigen::VectorXd label_max;  // empty: max |label| of the dataset
  bool print_epochs = true;
  /// A suite cell needs a test split (checked before training); `train`
  /// trains without one and reports that nothing was evaluated.
  bool require_test = true;
  /// The dataset `dataset` names, already open (the suite runner opens each
  /// once); null: run_cell opens it.
  std::shared_ptr<const Dataset> data;
  /// The method `method` and `method_params` name, already built (the runner
  /// built it for the cell cache's key); null: run_cell builds it.
  std::shared_ptr<Method> built;
  /// Called after every epoch, besides the printing (the runner's sink).
  std::function<void(const EpochRecord&)> on_epoch;
};

/// What a cell ended with: metrics.json as written, and its typed fields.
struct CellOutcome {
  nlohmann::json file;  // metrics.json's content
  std::string status;   // "ok" | "failed"
  std::string error;    // when failed
  bool evaluated = false;
  std::optional<CellMetrics> metrics;  // when ok and evaluated
  nlohmann::json summary;              // the method's training summary
  nlohmann::json dataset;              // dataset_record(), with "files"
  bool ok() const { return status == "ok"; }
  /// From a metrics.json's content; `where` names it in errors (InputError
  /// naming the field, as cell_metrics_from_json does).
  static CellOutcome from_json(const nlohmann::json& metrics_json, const std::string& where);
};

/// Trains and evaluates on the test split (a dataset without one: trains,
/// saves the model, and metrics.json says "evaluated": false); writes out_dir/metrics.json
/// (status ok, or failed with the error for a non-finite loss), curves.csv,
/// curves.svg, model/ and checkpoints. Returns what it wrote to metrics.json.
/// Bad input throws InputError; an existing run without `resume` is refused.
CellOutcome run_cell(const CellRequest& r);

/// An ensemble cell (a suite's `ensemble = true`): the trained models of
/// `members` (cell folders, each with its model/) on the dataset's test split
/// as one deep ensemble (combine_ensemble; σ scaling fitted on the validation
/// split), written to out_dir as a cell is: metrics.json (with "ensemble":
/// the members), predictions.csv, calibration.svg and rejection.svg. Trains
/// nothing. A member without a model: InputError naming it.
struct EnsembleRequest {
  std::string dataset, out_dir;
  std::shared_ptr<const Dataset> data;  // open, else `dataset` is opened
  std::vector<std::string> members;     // the members' cell folders
  Eigen::VectorXd label_max;            // empty: max |label| of the dataset
};
CellOutcome run_ensemble_cell(const EnsembleRequest& r);

/// Prints a metrics block (position / orientation / nmse) to stdout.
void print_metrics(const nlohmann::json& metrics);

/// Writes `path` (CSV: dataset index, label, prediction, position error in µm,
/// largest angle error in degrees, failed) for the volumes `idx`, atomically,
/// and returns the summary metrics.json keeps as "per_volume" (median and 90th
/// percentile of both errors, the file's name).
/// With `variances` ([N, 6], a method with predictive uncertainty) the
/// predicted standard deviations follow as sd_t_x_mm ... sd_theta_z_deg.
nlohmann::json write_predictions_csv(const std::string& path, const std::vector<int64_t>& idx,
                                     const Eigen::MatrixXd& pred, const Eigen::MatrixXd& truth,
                                     const std::set<int64_t>& failed,
                                     const Eigen::MatrixXd& variances = {});

/// The uncertainty figures of test predictions with variances
/// (evaluate_uncertainty; σ scaling fitted on `val` when given), and, when
/// `plot_dir` is not empty, its calibration.svg (the calibration diagram) and
/// rejection.svg (the rejection curve).
nlohmann::json uncertainty_figures(const UncertainSet& test, const std::optional<UncertainSet>& val,
                                   const Eigen::VectorXd& label_max, const std::string& kind,
                                   const std::string& plot_dir);

/// metrics.json's "dataset" record: the path, marker, volume count, content
/// hash (the cell cache's), the file's source (simulator parameters, or the
/// imported directory with its split seed and fractions), the split sizes,
/// and the first and last source file of an imported set.
nlohmann::json dataset_record(const Dataset& d, const std::string& path);

/// The dataset's volume list as CSV: index, split (train | val | test |
/// none) and, for an imported set, the source file each volume came from.
std::string files_csv(const Dataset& d);

/// Writes files_csv() to dir/files.csv and returns {file, hash, names_recorded}.
nlohmann::json write_files_csv(const Dataset& d, const std::string& dir);

/// Prints a "per_volume" summary as one line.
void print_per_volume(const nlohmann::json& per_volume);

}  // namespace octb
