// The metric functions behind the registered metrics (metrics/pose_metrics.cpp).
#pragma once
#include <Eigen/Dense>

#include "octbench/metric.h"

namespace octb {
MetricValue mean_std(const Eigen::VectorXd& v);
MetricValue metric_mae(const Eigen::MatrixXd& pred, const Eigen::MatrixXd& truth);
MetricValue metric_rmae(const Eigen::MatrixXd& pred, const Eigen::MatrixXd& truth);
MetricValue metric_acc(const Eigen::MatrixXd& pred, const Eigen::MatrixXd& truth);
MetricValue metric_rmse(const Eigen::MatrixXd& pred, const Eigen::MatrixXd& truth);
MetricValue metric_mse(const Eigen::MatrixXd& pred, const Eigen::MatrixXd& truth);
}  // namespace octb
