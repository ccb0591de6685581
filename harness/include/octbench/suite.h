// Suites: TOML experiment matrices (docs/suites.md).
#pragma once
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "octbench/param.h"
#include "octbench/trainer.h"

namespace octb {

struct SuiteDataset {
  std::string name;
  std::string file;            // existing dataset, or
  nlohmann::json simulate;     // simulator settings: marker, count, split [3], size, seed, occlusion
};

struct SuiteCell {
  std::string name;            // unique, stable: dataset-architecture-representation-split-sSEED[-params]
  std::string dataset;
  std::string method = "cnn";
  std::map<std::string, ParamValue> method_params;
  TrainOptions train;
  nlohmann::json key;          // configuration without the seed (groups seeds of one cell)
};

struct Suite {
  std::string name, description, path;
  std::map<std::string, SuiteDataset> datasets;
  std::vector<SuiteCell> cells;
};

/// Parses and validates `path` for scale `scale`. Every problem is reported
/// as "FILE:LINE:COL: message" and all are thrown together as one InputError.
Suite load_suite(const std::string& path, const std::string& scale);

/// Simulates (or finds in `cache_dir`) the dataset; returns its path.
std::string materialize_dataset(const SuiteDataset& d, const std::string& cache_dir);

}  // namespace octb
