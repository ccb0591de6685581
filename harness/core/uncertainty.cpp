#include "octbench/uncertainty.h"

#include <fmt/format.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <set>

#include "octbench/error.h"

namespace octb {

double gaussian_nll(const Eigen::VectorXd& mean_sq_error, const Eigen::VectorXd& variance) {
  if (mean_sq_error.size() != variance.size() || variance.size() == 0)
    throw Error("gaussian_nll: errors and variances must have the same, non-zero length");
  double sum = 0;
  for (Eigen::Index i = 0; i < variance.size(); ++i)
    sum += mean_sq_error(i) / variance(i) + std::log(variance(i));
  return sum / static_cast<double>(variance.size());
}

Calibration calibration_error(const Eigen::VectorXd& error, const Eigen::VectorXd& sigma,
                              int bins) {
  if (error.size() != sigma.size() || sigma.size() == 0 || bins < 1)
    throw Error("calibration_error: errors and σ must have the same, non-zero length");
  Calibration c;
  const double lo = sigma.minCoeff(), hi = sigma.maxCoeff();
  const auto n = static_cast<double>(sigma.size());
  if (!(hi > lo)) {  // one σ for every volume: one bin of all (theirs would hold none, UCE 0)
    c.uce = std::abs(sigma.mean() - error.mean());
    c.lower = {lo};
    c.upper = {hi};
    c.share = {1.0};
    c.mean_sigma = {sigma.mean()};
    c.mean_error = {error.mean()};
    return c;
  }
  for (int b = 0; b < bins; ++b) {
    // the bounds as torch.linspace(lo, hi, bins + 1) gives them
    const double lower = lo + (hi - lo) * b / bins;
    const double upper = b + 1 == bins ? hi : lo + (hi - lo) * (b + 1) / bins;
    double s = 0, e = 0;
    int64_t k = 0;
    for (Eigen::Index i = 0; i < sigma.size(); ++i)
      if (sigma(i) > lower && sigma(i) <= upper) {
        s += sigma(i);
        e += error(i);
        ++k;
      }
    if (k == 0) continue;
    const double share = static_cast<double>(k) / n;
    const double ms = s / static_cast<double>(k), me = e / static_cast<double>(k);
    c.uce += std::abs(ms - me) * share;
    c.lower.push_back(lower);
    c.upper.push_back(upper);
    c.share.push_back(share);
    c.mean_sigma.push_back(ms);
    c.mean_error.push_back(me);
  }
  return c;
}

double fit_sigma_scale(const Eigen::VectorXd& mean_sq_error, const Eigen::VectorXd& sigma) {
  if (mean_sq_error.size() != sigma.size() || sigma.size() == 0)
    throw Error("fit_sigma_scale: errors and σ must have the same, non-zero length");
  // d/dS of mean(e / (S σ)² + log (S σ)²) = 0  <=>  S² = mean(e / σ²)
  return std::sqrt((mean_sq_error.array() / sigma.array().square()).mean());
}

Eigen::VectorXd AuxRecalibration::apply(const Eigen::VectorXd& sigma) const {
  Eigen::VectorXd out(sigma.size());
  for (Eigen::Index i = 0; i < sigma.size(); ++i) {
    const double x = std::log(sigma(i) * sigma(i));
    double y = b2;
    for (size_t k = 0; k < w1.size(); ++k) y += w2[k] * std::max(0.0, w1[k] * x + b1[k]);
    out(i) = std::exp(0.5 * y);
  }
  return out;
}

nlohmann::json AuxRecalibration::to_json() const {
  return {{"hidden", w1.size()},
          {"steps", steps},
          {"final_lr", final_lr},
          {"calibration_nll", loss},
          {"w1", w1},
          {"b1", b1},
          {"w2", w2},
          {"b2", b2}};
}

AuxRecalibration fit_aux_recalibration(const Eigen::VectorXd& mean_sq_error,
                                       const Eigen::VectorXd& sigma, const AuxOptions& o) {
  if (mean_sq_error.size() != sigma.size() || sigma.size() == 0)
    throw Error("fit_aux_recalibration: errors and σ must have the same, non-zero length");
  if ((sigma.array() <= 0).any()) throw Error("fit_aux_recalibration: every σ must be > 0");
  if (o.hidden < 1 || o.steps < 1 || !(o.lr > 0))
    throw Error("fit_aux_recalibration: hidden, steps and lr must be positive");
  const int64_t n = sigma.size(), h = o.hidden;
  const auto f64 = torch::TensorOptions().dtype(torch::kFloat64);
  std::vector<double> xs(static_cast<size_t>(n)), es(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) {
    xs[static_cast<size_t>(i)] = std::log(sigma(i) * sigma(i));
    es[static_cast<size_t>(i)] = mean_sq_error(i);
  }
  const torch::Tensor x = torch::from_blob(xs.data(), {n, 1}, f64).clone();
  const torch::Tensor e = torch::from_blob(es.data(), {n, 1}, f64).clone();
  // nn.Linear's initialisation: U(−1/√fan_in, 1/√fan_in) for weights and biases
  auto gen = at::detail::createCPUGenerator(o.seed);
  auto uniform = [&](std::vector<int64_t> shape, double bound) {
    return ((torch::rand(shape, gen, f64) * 2 - 1) * bound).requires_grad_();
  };
  torch::Tensor w1 = uniform({h, 1}, 1.0), b1 = uniform({h}, 1.0);
  const double b = 1.0 / std::sqrt(static_cast<double>(h));
  torch::Tensor w2 = uniform({1, h}, b), b2 = uniform({1}, b);
  torch::optim::Adam opt({w1, b1, w2, b2}, torch::optim::AdamOptions(o.lr).weight_decay(0));
  auto nll = [&] {
    const torch::Tensor y = torch::relu(x.mm(w1.t()) + b1).mm(w2.t()) + b2;  // log σ'²
    return (e * torch::exp(-y) + y).mean();
  };
  // torch.optim.lr_scheduler.ReduceLROnPlateau(patience=100, factor=0.1) with its
  // defaults: mode min, threshold 1e-4 relative, no cooldown, eps 1e-8
  double lr = o.lr, best = std::numeric_limits<double>::infinity(), last = 0;
  int bad = 0;
  for (int step = 0; step < o.steps; ++step) {
    opt.zero_grad();
    torch::Tensor loss = nll();
    loss.backward();
    opt.step();
    last = loss.item<double>();
    if (last < best * (1 - 1e-4)) {
      best = last;
      bad = 0;
    } else if (++bad > 100) {
      const double next = lr * 0.1;
      if (lr - next > 1e-8) {
        lr = next;
        for (auto& g : opt.param_groups())
          static_cast<torch::optim::AdamOptions&>(g.options()).lr(lr);
      }
      bad = 0;
    }
  }
  AuxRecalibration a;
  a.steps = o.steps;
  a.final_lr = lr;
  torch::NoGradGuard no_grad;
  a.loss = nll().item<double>();
  for (int64_t k = 0; k < h; ++k) {
    a.w1.push_back(w1[k][0].item<double>());
    a.b1.push_back(b1[k].item<double>());
    a.w2.push_back(w2[0][k].item<double>());
  }
  a.b2 = b2[0].item<double>();
  return a;
}

std::vector<double> rejection_curve(const Eigen::VectorXd& error, const Eigen::VectorXd& sigma,
                                    const std::vector<double>& fractions) {
  if (error.size() != sigma.size() || sigma.size() == 0)
    throw Error("rejection_curve: errors and σ must have the same, non-zero length");
  std::vector<Eigen::Index> order(static_cast<size_t>(sigma.size()));
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](Eigen::Index a, Eigen::Index b) { return sigma(a) < sigma(b); });
  std::vector<double> out;
  for (double f : fractions) {
    if (!(f >= 0 && f < 1)) throw Error("rejection_curve: a fraction must lie in [0, 1)");
    const auto keep =
        static_cast<size_t>(std::ceil((1 - f) * static_cast<double>(order.size()) - 1e-9));
    double sum = 0;
    for (size_t i = 0; i < keep; ++i) sum += error(order[i]);
    out.push_back(sum / static_cast<double>(std::max<size_t>(keep, 1)));
  }
  return out;
}

namespace {

// The smallest variance taken: a network may predict exp(log σ²) = 0 in float.
constexpr double kMinVariance = 1e-12;

struct Normalised {
  Eigen::MatrixXd sq;                     // [N, 6] squared normalised errors
  Eigen::MatrixXd variance;               // [N, 6] normalised variances
  Eigen::VectorXd mse, var, rmse, sigma;  // per volume, over the outputs
};

Normalised normalise(const UncertainSet& s, const Eigen::VectorXd& label_max) {
  if (s.pred.rows() != s.truth.rows() || s.variance.rows() != s.pred.rows() || s.pred.cols() != 6 ||
      s.variance.cols() != 6 || s.truth.cols() != 6)
    throw Error("evaluate_uncertainty: predictions, variances and labels must be [N, 6] alike");
  Normalised n;
  n.sq = s.pred - s.truth;
  n.variance = s.variance;
  for (Eigen::Index k = 0; k < 6; ++k) {
    n.sq.col(k) /= label_max(k);
    n.variance.col(k) /= label_max(k) * label_max(k);
  }
  n.sq = n.sq.array().square();
  n.variance = n.variance.cwiseMax(kMinVariance);
  // theirs: err = sqrt(mean over outputs of the squared error), σ² = the mean
  // over outputs of the predicted variances
  n.mse = n.sq.rowwise().mean();
  n.var = n.variance.rowwise().mean();
  n.rmse = n.mse.cwiseSqrt();
  n.sigma = n.var.cwiseSqrt();
  return n;
}

nlohmann::json to_json(const Calibration& c) {
  return {{"uce", c.uce},     {"lower", c.lower},           {"upper", c.upper},
          {"share", c.share}, {"mean_sigma", c.mean_sigma}, {"mean_error", c.mean_error},
          {"error", "rmse"}};
}

}  // namespace

nlohmann::json evaluate_uncertainty(const UncertainSet& test,
                                    const std::optional<UncertainSet>& calibration,
                                    const Eigen::VectorXd& label_max, const std::string& kind) {
  const Normalised t = normalise(test, label_max);
  nlohmann::json j{{"kind", kind}, {"n", test.pred.rows()}};
  j["nll"] = gaussian_nll(t.mse, t.var);
  const Calibration cal = calibration_error(t.rmse, t.sigma);
  j["uce"] = cal.uce;
  j["sigma_mean"] = t.sigma.mean();
  j["calibration"] = to_json(cal);
  nlohmann::json nll = nlohmann::json::array(), uce = nlohmann::json::array();
  for (Eigen::Index k = 0; k < 6; ++k) {
    nll.push_back(gaussian_nll(t.sq.col(k), t.variance.col(k)));
    uce.push_back(calibration_error(t.sq.col(k).cwiseSqrt(), t.variance.col(k).cwiseSqrt()).uce);
  }
  j["per_component"] = {{"nll", nll}, {"uce", uce}};
  if (calibration && calibration->pred.rows() > 0) {
    const Normalised c = normalise(*calibration, label_max);
    const double s = fit_sigma_scale(c.mse, c.sigma);
    j["sigma_scale"] = s;
    j["calibration_volumes"] = calibration->pred.rows();
    j["nll_scaled"] = gaussian_nll(t.mse, t.var * (s * s));
    const Calibration scaled = calibration_error(t.rmse, t.sigma * s);
    j["uce_scaled"] = scaled.uce;
    j["calibration_scaled"] = to_json(scaled);
    // their auxiliary recalibration, fitted on the same calibration set
    const AuxRecalibration aux = fit_aux_recalibration(c.mse, c.sigma);
    const Eigen::VectorXd sigma_aux = aux.apply(t.sigma);
    j["nll_aux"] = gaussian_nll(t.mse, sigma_aux.array().square().matrix());
    const Calibration recal = calibration_error(t.rmse, sigma_aux);
    j["uce_aux"] = recal.uce;
    j["calibration_aux"] = to_json(recal);
    j["aux"] = aux.to_json();
  }
  const std::vector<double> fractions{0,   0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45,
                                      0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9};
  j["rejection"] = {{"fraction", fractions},
                    {"nmse", rejection_curve(t.mse, t.sigma, fractions)},
                    {"nmse_random", std::vector<double>(fractions.size(), t.mse.mean())}};
  return j;
}

Predictions combine_ensemble(const std::vector<Predictions>& members) {
  if (members.empty()) throw Error("combine_ensemble: no members");
  if (members.size() == 1) return members.front();
  const Eigen::Index n = members.front().poses.rows();
  const auto m = static_cast<double>(members.size());
  Predictions out;
  out.poses = Eigen::MatrixXd::Zero(n, 6);
  Eigen::MatrixXd second = Eigen::MatrixXd::Zero(n, 6), aleatoric = Eigen::MatrixXd::Zero(n, 6);
  std::set<int64_t> failed;
  std::string kinds;
  for (const auto& p : members) {
    if (p.poses.rows() != n || p.poses.cols() != 6)
      throw Error("combine_ensemble: members predicted different numbers of volumes");
    out.poses += p.poses;
    second += p.poses.array().square().matrix();
    if (p.variances.rows() == n && p.variances.cols() == 6) {
      aleatoric += p.variances;
      if (kinds.find(p.uncertainty) == std::string::npos) kinds += "+" + p.uncertainty;
    }
    for (const auto& f : p.failures)
      if (failed.insert(f.index).second) out.failures.push_back(f);
  }
  out.poses /= m;
  const Eigen::MatrixXd spread =
      (second / m - out.poses.array().square().matrix()).cwiseMax(0.0);  // across members
  out.variances = aleatoric / m + spread;
  out.uncertainty = "ensemble" + kinds;
  out.details["members"] = members.size();
  return out;
}

}  // namespace octb
