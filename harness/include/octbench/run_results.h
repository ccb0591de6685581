// The canonical run JSON (run.json, schema_version 1) and its aggregation.
#pragma once
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "octbench/plot.h"

namespace octb {

/// Groups a run's cells by configuration (all but the seed) and reports, per
/// group and figure, mean ± std across seeds and a 95 % confidence interval
/// (Student t). Adds run["groups"] and marks the best group per dataset.
void aggregate_run(nlohmann::json& run);

/// A configuration value of a cell key as text: a key ("split", "dataset",
/// ...) or one parameter of a parameter list ("architecture_params.link");
/// "" when absent.
std::string key_value(const nlohmann::json& key, const std::string& name);

/// A table as reporters render it: an optional spanning header row (label,
/// number of columns), the column header, the rows, and which cells are bold
/// (the best entry, as the paper marks it).
struct ResultTable {
  std::string title;
  std::vector<std::pair<std::string, size_t>> spans;
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
  std::vector<std::vector<bool>> bold;
  std::vector<std::string> notes;
  /// Layout tables: MAE ± std per column (and row group), one panel per part,
  /// drawn in report.html and written as figure-N.svg.
  std::vector<BarPanel> figure;
};

/// One row per configuration: every group of the run. The best position MAE
/// per dataset is bold.
ResultTable result_table(const nlohmann::json& run);

/// The suite's [[tables]] in the paper's layouts (docs/suites.md): metric rows
/// (MAE, rMAE, aCC) per part, one column per value of a configuration key,
/// optional row groups; the best entry of each row is bold.
std::vector<ResultTable> layout_tables(const nlohmann::json& run);

/// result_table(), the suite's [[references]] (published results) in a table
/// of their own, layout_tables(), then the findings table when the run has
/// claims (octbench/findings.h).
std::vector<ResultTable> all_tables(const nlohmann::json& run);

/// Aggregates `run`, computes its findings (run["findings"], from the cells'
/// predictions.csv under `dir`), and writes dir/run.json and dir/table.<ext> for every
/// registered reporter but json, and report.html, each atomically. Returns the aggregated run.
nlohmann::json write_run_reports(const std::string& dir, nlohmann::json run);

}  // namespace octb
