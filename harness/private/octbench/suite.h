// Suites: TOML experiment matrices (docs/suites.md).
#pragma once
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "octbench/method.h"
#include "octbench/param.h"
#include "octbench/trainer.h"

namespace octb {

struct SuiteDataset {
  std::string name;
  std::string file;         // an existing dataset file, or
  std::string source;       // a registered dataset source ("simulate", "import", ...)
  nlohmann::json settings;  // with its resolved settings (octbench/dataset_source.h)
  std::vector<double>
      label_max;  // per-component maxima for the normalised MSE (empty: max |label|)
};

struct SuiteCell {
  std::string name;  // unique, stable: dataset-architecture-representation-split-sSEED[-params]
  std::string dataset;
  std::string method;  // load_suite: the cell's, or default_method_name()
  std::map<std::string, ParamValue> method_params;  // as given, with the context's defaults
  TrainOptions train;
  // The configuration without the seed (groups seeds of one cell): dataset,
  // method, its columns (architecture, representation, split), "params" (the
  // resolved tree) and "training" (seeded methods).
  nlohmann::json key;
  /// An ensemble cell ([[cells]] with `ensemble = true`): the cells of one
  /// configuration over its seeds, whose trained models it combines as one
  /// deep ensemble (combine_ensemble) once they have ended; it trains
  /// nothing. Empty for a cell that trains.
  std::vector<std::string> ensemble_of;
};

struct Suite {
  std::string name, description, path;
  std::map<std::string, SuiteDataset> datasets;
  std::vector<SuiteCell> cells;
  nlohmann::json tables =
      nlohmann::json::array();  // [[tables]]: paper-layout tables (docs/suites.md)
  /// metrics = [...]: the metric columns of the tables (metric.h
  /// table_columns); empty: every metric with a default column
  std::vector<std::string> table_metrics;
  nlohmann::json references =
      nlohmann::json::array();  // [[references]]: literature rows for the tables
  // [[claims]]: the paper's findings the suite tests (docs/findings.md)
  nlohmann::json claims = nlohmann::json::array();
};

/// Parses and validates `path` for scale `scale`. Every problem is reported
/// as "FILE:LINE:COL: message" and all are thrown together as one InputError.
/// `dataset_dirs` overrides the directory of import datasets by name (--dataset-dir NAME=DIR).
/// $OCTBENCH_SEEDS as a seed list ("4,5,6"), which load_suite puts in place of
/// every seed list of the suite (the suite's, its scale's and its cells');
/// nullopt when unset. A malformed value throws InputError naming it.
std::optional<std::vector<int64_t>> seeds_from_environment();

Suite load_suite(const std::string& path, const std::string& scale,
                 const std::map<std::string, std::string>& dataset_dirs = {});

/// The dataset's file: `file`, or the source's dataset for these settings,
/// written into `cache_dir` unless already there. Returns its path.
std::string materialize_dataset(const SuiteDataset& d, const std::string& cache_dir);

}  // namespace octb
