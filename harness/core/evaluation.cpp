#include "octbench/evaluation.h"

#include <cmath>

#include "octbench/metric.h"

namespace octb {

double pearson(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  const Eigen::ArrayXd x = a.array() - a.mean();
  const Eigen::ArrayXd y = b.array() - b.mean();
  const double den = std::sqrt(x.square().sum() * y.square().sum());
  return den > 0 ? (x * y).sum() / den : 0.0;
}

static nlohmann::json group(const Eigen::MatrixXd& p, const Eigen::MatrixXd& t, const char* unit) {
  nlohmann::json j{{"unit", unit}};
  // every registered metric, plugins' included (octbench list metrics)
  for (const MetricEntry* m : metrics().entries()) {
    auto v = m->compute(p, t);
    j[m->name] = {{"mean", v.mean}, {"std", v.std}};
  }
  // per axis: the MAE, and the correlation of prediction and label, which tells an axis the
  // network has not learnt from a merely imprecise one
  nlohmann::json mae = nlohmann::json::array(), acc = nlohmann::json::array();
  for (Eigen::Index k = 0; k < p.cols(); ++k) {
    mae.push_back((p.col(k) - t.col(k)).cwiseAbs().mean());
    acc.push_back(pearson(p.col(k), t.col(k)));
  }
  j["mae_per_component"] = mae;
  j["acc_per_component"] = acc;
  return j;
}

nlohmann::json evaluate_poses(const Eigen::MatrixXd& pred, const Eigen::MatrixXd& truth,
                              const Eigen::VectorXd& label_max) {
  nlohmann::json j;
  j["n"] = pred.rows();
  j["position"] = group(pred.leftCols(3) * 1000.0, truth.leftCols(3) * 1000.0, "um");
  j["orientation"] = group(pred.rightCols(3), truth.rightCols(3), "deg");
  Eigen::MatrixXd d = pred - truth;
  for (Eigen::Index k = 0; k < 6; ++k) d.col(k) /= label_max(k);
  j["nmse"] = d.array().square().mean();
  j["label_max"] = std::vector<double>(label_max.data(), label_max.data() + 6);
  return j;
}

Eigen::MatrixXd select_rows(const Eigen::MatrixXd& m, const std::vector<int64_t>& idx) {
  Eigen::MatrixXd out(static_cast<Eigen::Index>(idx.size()), m.cols());
  for (size_t i = 0; i < idx.size(); ++i) out.row(static_cast<Eigen::Index>(i)) = m.row(idx[i]);
  return out;
}

Eigen::VectorXd label_maxima(const Eigen::MatrixXd& poses) {
  Eigen::VectorXd m = poses.cwiseAbs().colwise().maxCoeff().transpose();
  for (Eigen::Index k = 0; k < m.size(); ++k)
    if (m(k) == 0) m(k) = 1;
  return m;
}

}  // namespace octb
