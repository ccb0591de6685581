// A run's aggregation and tables (the typed record: octbench/results.h).
#pragma once
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "octbench/plot.h"
#include "octbench/results.h"

namespace octb {

/// Groups a run's cells by configuration (all but the seed) and reports, per
/// group and figure, mean ± std across seeds and a 95 % confidence interval
/// (Student t). Sets run.groups, in the order of their first cells, and marks
/// the best group per dataset.
void aggregate_run(RunRecord& run);

/// A configuration value of a cell key as text: a column ("split",
/// "dataset", "architecture", ...), a method parameter, or a path into a
/// component parameter ("architecture.link"; also spelt
/// "architecture_params.link", as schema 1 did); "" when absent.
std::string key_value(const nlohmann::json& key, const std::string& name);
/// key_value for display: a file parameter (ParamSpec::is_file) by its file's
/// name ("inception3d.pt") instead of its absolute path, and the 0 of an Int
/// that has a ParamSpec::zero_means by that meaning ("size/4").
std::string key_display(const nlohmann::json& key, const std::string& name);

/// A schema-1 cell key (parameters as "k=v" text) as schema 2 (the resolved
/// tree under "params"), resolved against today's registries; returned
/// unchanged when already schema 2 or when its method is not registered.
nlohmann::json upgrade_cell_key(const nlohmann::json& key);

/// Reads a run.json (a run folder or the file itself), upgraded to schema 2.
/// Throws InputError naming the file (and the field) when it is missing, not
/// a run.json, or has a field of the wrong type.
RunRecord read_run(const std::string& dir_or_file);

/// Upgrades a schema-1 run.json in place (cell and group keys), so that
/// report, compare and merge read version-1 run folders. Throws nothing: what
/// it cannot read (a version or key field of the wrong type) is left as it is,
/// for run_from_json to refuse with the field's path.
void upgrade_run(nlohmann::json& run);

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
/// per dataset is bold. With `uncertainty_columns` it also has a column for
/// each NLL and UCE figure a configuration has (the CSV reporter's one table);
/// without, those are left to uncertainty_table().
ResultTable result_table(const RunRecord& run, bool uncertainty_columns = true);

/// The configurations that predict variances, one row each: nMSE and every
/// NLL and UCE figure (octbench/uncertainty.h); the lowest of each column per
/// dataset is bold. None when no configuration has them.
std::optional<ResultTable> uncertainty_table(const RunRecord& run);

/// The suite's [[tables]] in the paper's layouts (docs/suites.md): metric rows
/// (MAE, rMAE, aCC) per part, one column per value of a configuration key,
/// optional row groups; the best entry of each row is bold.
std::vector<ResultTable> layout_tables(const RunRecord& run);

/// result_table() without its uncertainty columns, uncertainty_table() (so
/// that neither is wider than a page), the suite's [[references]] (published results) in a table
/// of their own, layout_tables(), then the findings table when the run has
/// claims (octbench/findings.h).
std::vector<ResultTable> all_tables(const RunRecord& run);

/// Aggregates `run`, computes its findings (run.findings, from the cells'
/// predictions.csv under `dir`), and writes dir/run.json and dir/table.<ext> for every
/// registered reporter but json, and report.html, each atomically. Returns the aggregated run.
RunRecord write_run_reports(const std::string& dir, RunRecord run);

}  // namespace octb
