// The canonical run JSON (run.json, schema_version 1) and its aggregation.
#pragma once
#include <nlohmann/json.hpp>

namespace octb {

/// Groups a run's cells by configuration (all but the seed) and reports, per
/// group and figure, mean ± std across seeds and a 95 % confidence interval
/// (Student t). Adds run["groups"] and marks the best group per dataset.
void aggregate_run(nlohmann::json& run);

/// The table every reporter renders: a header row and one row per group.
struct ResultTable {
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
  std::vector<bool> best;  // per row: lowest position MAE on its dataset
};
ResultTable result_table(const nlohmann::json& run);

/// Aggregates `run` and writes dir/run.json and dir/table.<ext> for every
/// registered reporter but json, each atomically. Returns the aggregated run.
nlohmann::json write_run_reports(const std::string& dir, nlohmann::json run);

}  // namespace octb
