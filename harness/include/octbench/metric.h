// Metric plugins: compare predicted and true poses of one label group.
#pragma once
#include <Eigen/Dense>
#include <functional>

#include "octbench/registry.h"

namespace octb {

/// mean ± std over test samples (std with N-1; 0 for N < 2).
struct MetricValue {
  double mean = 0;
  double std = 0;
};

/// Contract: pred and truth are [N, K] in reporting units (µm for position,
/// degrees for orientation, or raw label units); N >= 1, K >= 1; pure.
struct MetricEntry : EntryBase {
  std::string unit;  // "label" (same unit as inputs) or "1" (dimensionless)
  std::function<MetricValue(const Eigen::MatrixXd& pred, const Eigen::MatrixXd& truth)> compute;
};

Registry<MetricEntry>& metrics();

}  // namespace octb

#define OCTB_REGISTER_METRIC(key, help_text, unit_text, fn)                                  \
  static const bool OCTB_UNIQUE(octb_metric_registered_) = ::octb::metrics().add_static([] { \
    ::octb::MetricEntry e;                                                                   \
    e.name = key;                                                                            \
    e.help = help_text;                                                                      \
    e.unit = unit_text;                                                                      \
    e.compute = fn;                                                                          \
    e.origin = OCTB_BUILTIN_ORIGIN;                                                          \
    return e;                                                                                \
  }())
