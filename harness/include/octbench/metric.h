// Metric plugins: compare predicted and true poses of one label group.
#pragma once
#include <Eigen/Dense>
#include <functional>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "octbench/registry.h"

namespace octb {

/// mean ± std over test samples (std with N-1; 0 for N < 2).
struct MetricValue {
  double mean = 0;
  double std = 0;
};

/// How a metric shows in the tables (run_results.h): one column per label
/// group in the one-row-per-configuration table, one row per part in the
/// paper-layout tables.
struct MetricColumn {
  std::string label;  // "MAE"; the table writes "pos. MAE (µm)"
  int position_decimals = 3, orientation_decimals = 3;
  bool spread = true;             // mean ± spread (over test volumes, or across seeds)
  bool higher_is_better = false;  // which entry of a layout row is bold
  int order = 100;                // default columns sort by it, then by name
};

/// Contract: pred and truth are [N, K] in reporting units (µm for position,
/// degrees for orientation, or raw label units); N >= 1, K >= 1; pure.
struct MetricEntry : EntryBase {
  std::string unit;  // "label" (same unit as inputs), "label^2" or "1" (dimensionless)
  std::function<MetricValue(const Eigen::MatrixXd& pred, const Eigen::MatrixXd& truth)> compute;
  /// A column of every table by default; nullopt: a column only where a
  /// suite names it (`columns = [...]`, docs/suites.md).
  std::optional<MetricColumn> column;
};

Registry<MetricEntry>& metrics();

/// A metric's entry, as the OCTB_REGISTER_METRIC macros and plugins build it.
inline MetricEntry make_metric_entry(
    std::string name, std::string help, std::string unit,
    std::function<MetricValue(const Eigen::MatrixXd&, const Eigen::MatrixXd&)> compute,
    std::optional<MetricColumn> column, std::string origin) {
  MetricEntry e;
  e.name = std::move(name);
  e.help = std::move(help);
  e.unit = std::move(unit);
  e.compute = std::move(compute);
  e.column = std::move(column);
  e.origin = std::move(origin);
  return e;
}

/// The metric columns of a table: `names` (a suite's `columns`) in that
/// order, else every registered metric with a default column, by order and
/// name. A name not registered (a run.json read without its plugin) gets a
/// plain column labelled with its name.
std::vector<std::pair<std::string, MetricColumn>> table_columns(
    const std::vector<std::string>& names);

}  // namespace octb

#define OCTB_REGISTER_METRIC(key, help_text, unit_text, fn)                              \
  static const bool OCTB_UNIQUE(octb_metric_registered_) = ::octb::metrics().add_static( \
      ::octb::make_metric_entry(key, help_text, unit_text, fn, std::nullopt, OCTB_BUILTIN_ORIGIN))

/// The same with a default table column (an octb::MetricColumn's fields in braces).
#define OCTB_REGISTER_METRIC_COLUMN(key, help_text, unit_text, fn, ...) \
  static const bool OCTB_UNIQUE(octb_metric_registered_) =              \
      ::octb::metrics().add_static(::octb::make_metric_entry(           \
          key, help_text, unit_text, fn, ::octb::MetricColumn __VA_ARGS__, OCTB_BUILTIN_ORIGIN))
