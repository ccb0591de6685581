// Pose metrics as defined in the paper (docs/metrics.md):
//  mae   per-sample mean absolute error over the outputs; mean ± std over samples
//  rmae  per-output absolute error / std of that output's ground truth (test set),
//        averaged over outputs; mean ± std over samples
//  acc   mean over outputs of the Pearson correlation of prediction and truth
//  rmse  root mean squared error over all outputs and samples
#include <cmath>

#include "octbench/evaluation.h"
#include "octbench/metric.h"
#include "octbench/metric_math.h"

namespace octb {

MetricValue mean_std(const Eigen::VectorXd& v) {
  MetricValue m;
  const auto n = v.size();
  if (n == 0) return m;
  m.mean = v.mean();
  if (n > 1) m.std = std::sqrt((v.array() - m.mean).square().sum() / static_cast<double>(n - 1));
  return m;
}

MetricValue metric_mae(const Eigen::MatrixXd& pred, const Eigen::MatrixXd& truth) {
  return mean_std((pred - truth).cwiseAbs().rowwise().mean());
}

MetricValue metric_rmae(const Eigen::MatrixXd& pred, const Eigen::MatrixXd& truth) {
  Eigen::MatrixXd err = (pred - truth).cwiseAbs();
  for (Eigen::Index k = 0; k < truth.cols(); ++k) {
    double s = mean_std(truth.col(k)).std;
    err.col(k) /= (s > 0 ? s : 1.0);
  }
  return mean_std(err.rowwise().mean());
}

MetricValue metric_acc(const Eigen::MatrixXd& pred, const Eigen::MatrixXd& truth) {
  double sum = 0;
  for (Eigen::Index k = 0; k < truth.cols(); ++k) sum += pearson(pred.col(k), truth.col(k));
  MetricValue m;
  m.mean = truth.cols() ? sum / static_cast<double>(truth.cols()) : 0;
  return m;
}

MetricValue metric_rmse(const Eigen::MatrixXd& pred, const Eigen::MatrixXd& truth) {
  MetricValue m;
  m.mean = std::sqrt((pred - truth).array().square().mean());
  return m;
}

MetricValue metric_mse(const Eigen::MatrixXd& pred, const Eigen::MatrixXd& truth) {
  Eigen::VectorXd per = (pred - truth).array().square().rowwise().mean();
  return mean_std(per);
}

// the paper's three: MAE, rMAE and aCC, the columns of every table
OCTB_REGISTER_METRIC_COLUMN("mae",
                            "mean absolute error per sample (over outputs), mean ± std over "
                            "samples",
                            "label", metric_mae, {"MAE", 2, 3, true, false, 10});
OCTB_REGISTER_METRIC_COLUMN("rmae",
                            "MAE relative to each output's test-set std, mean ± std over samples",
                            "1", metric_rmae, {"rMAE", 3, 3, true, false, 20});
OCTB_REGISTER_METRIC_COLUMN("acc",
                            "mean over outputs of the Pearson correlation (prediction vs truth)",
                            "1", metric_acc, {"aCC", 4, 4, false, true, 30});
OCTB_REGISTER_METRIC("rmse", "root mean squared error over all outputs and samples", "label",
                     metric_rmse);
OCTB_REGISTER_METRIC("mse", "mean squared error per sample (over outputs), mean ± std over samples",
                     "label^2", metric_mse);

}  // namespace octb
