// Turning predictions into the reported figures (docs/metrics.md).
#pragma once
#include <Eigen/Dense>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <vector>

namespace octb {

/// pred, truth: [N, 6] poses (mm, degrees). label_max: per-component maxima
/// for the normalised MSE (the needle data's published measure).
/// Returns {position: {unit: "µm", mae, rmae, acc, rmse, mae_per_component,
///                     acc_per_component},
///          orientation: {unit: "deg", ...}, nmse, n}. Position in µm.
nlohmann::json evaluate_poses(const Eigen::MatrixXd& pred, const Eigen::MatrixXd& truth,
                              const Eigen::VectorXd& label_max);

/// Pearson's correlation of a and b (same length); 0 where either is constant.
double pearson(const Eigen::VectorXd& a, const Eigen::VectorXd& b);

/// Rows `idx` of `m`.
Eigen::MatrixXd select_rows(const Eigen::MatrixXd& m, const std::vector<int64_t>& idx);

/// Per-component max |label| over all rows (0 replaced by 1).
Eigen::VectorXd label_maxima(const Eigen::MatrixXd& poses);

}  // namespace octb
