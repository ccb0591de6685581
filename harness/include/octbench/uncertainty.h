// Predictive uncertainty: how well a method's predicted variances describe its
// errors (docs/metrics.md, "Uncertainty"). The measures are those of Laves et
// al.'s published code (mlaves/well-calibrated-regression-uncertainty:
// utils.py nll_criterion_gaussian, uce.py uceloss, calibration.py), computed
// on labels divided by the dataset's label_max, as octbench's nMSE is.
#pragma once
#include <Eigen/Dense>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <vector>

#include "octbench/method.h"

namespace octb {

/// Their Gaussian NLL: mean over volumes i of e_i / v_i + log v_i, where e_i is
/// the squared error averaged over the outputs and v_i the predicted variance
/// (one per volume). No factor ½ and no log 2π, as in their code: a value
/// comparable with their tables, not a log-likelihood in nats.
/// mean_sq_error, variance: [N], variance > 0.
double gaussian_nll(const Eigen::VectorXd& mean_sq_error, const Eigen::VectorXd& variance);

/// The uncertainty calibration error (their uceloss): `bins` equal-width bins
/// of the predicted σ from its minimum to its maximum, a volume in bin b when
/// lower_b < σ <= upper_b (so the volume of the smallest σ is in none, as
/// theirs), UCE = Σ_b |B_b|/N · |mean σ in B_b − mean error in B_b| over the
/// bins that hold a volume. When every volume has the same σ, one bin holds
/// them all (theirs would hold none and give 0). error, sigma: [N], the error an RMSE over the
/// outputs (theirs) or one output's absolute error.
struct Calibration {
  double uce = 0;
  /// per bin that holds a volume: its bounds, share of the volumes, mean σ, mean error
  std::vector<double> lower, upper, share, mean_sigma, mean_error;
};
Calibration calibration_error(const Eigen::VectorXd& error, const Eigen::VectorXd& sigma,
                              int bins = 15);

/// σ scaling: the one factor S that minimises gaussian_nll(e, (S σ)²) on a
/// calibration set. Their code finds it by LBFGS from Σ error / Σ σ; the
/// minimum has the closed form S² = mean_i(e_i / σ_i²), which this returns.
double fit_sigma_scale(const Eigen::VectorXd& mean_sq_error, const Eigen::VectorXd& sigma);

/// Their auxiliary recalibration (calibration.py: AuxModel(1), train_aux): a
/// network of one hidden layer (1 → 16 ReLU → 1) maps each volume's log σ² to
/// a recalibrated log σ², fitted on the calibration set by minimising
/// gaussian_nll with full-batch Adam and their ReduceLROnPlateau (patience
/// 100, factor 0.1). Their weights start from PyTorch's nn.Linear
/// initialisation under torch.manual_seed(0); these start from the same
/// distribution, drawn from a generator seeded with `seed`, in float64.
/// Theirs takes 1,000 steps at a learning rate of 3e-4, which stops short of
/// even the σ-scaling optimum on a planted case (docs/metrics.md); the
/// defaults here, 3,000 steps at 1e-2, reach the true σ's NLL from every one
/// of 8 initialisations tried. Deterministic: the same inputs and options give
/// the same weights.
struct AuxOptions {
  int hidden = 16;
  int steps = 3000;
  double lr = 1e-2;
  uint64_t seed = 0;
};
struct AuxRecalibration {
  std::vector<double> w1, b1, w2;  // [hidden] each: hidden = relu(w1 x + b1)
  double b2 = 0;                   // log σ'² = w2 · hidden + b2
  double loss = 0;                 // gaussian_nll on the calibration set after the last step
  int steps = 0;
  double final_lr = 0;
  /// the recalibrated σ of each volume (σ > 0)
  Eigen::VectorXd apply(const Eigen::VectorXd& sigma) const;
  nlohmann::json to_json() const;
};
AuxRecalibration fit_aux_recalibration(const Eigen::VectorXd& mean_sq_error,
                                       const Eigen::VectorXd& sigma, const AuxOptions& o = {});

/// The rejection curve: the volumes sorted by predicted σ, the largest
/// rejected first; for each fraction f of `fractions` (in [0, 1)), the mean of
/// `error` over the volumes kept (the ⌈(1 − f) N⌉ of smallest σ, ties kept in
/// index order). A useful σ gives a falling curve.
std::vector<double> rejection_curve(const Eigen::VectorXd& error, const Eigen::VectorXd& sigma,
                                    const std::vector<double>& fractions);

/// Everything evaluate_uncertainty reports for one set of predictions.
/// pred, truth: [N, 6] poses; variance: [N, 6] predicted variances of the
/// poses (mm², deg²); label_max: the normalisation (evaluation.h). When the
/// calibration set (the validation split's predictions) is given, S is fitted
/// on it and the scaled figures are reported too, and the auxiliary
/// recalibration is fitted on it for the aux figures. Returns
/// {kind, n, nll, uce, sigma_mean, [sigma_scale, nll_scaled, uce_scaled,
///  nll_aux, uce_aux, aux: {...}],
///  per_component: {nll: [6], uce: [6]}, calibration: {bins...},
///  [calibration_scaled: {...}, calibration_aux: {...}], rejection: {fraction: [...], nmse:
///  [...]}}.
struct UncertainSet {
  Eigen::MatrixXd pred, variance, truth;
};
nlohmann::json evaluate_uncertainty(const UncertainSet& test,
                                    const std::optional<UncertainSet>& calibration,
                                    const Eigen::VectorXd& label_max, const std::string& kind);

/// Members' predictions of the same volumes as one deep ensemble
/// (Lakshminarayanan et al. 2017): the poses averaged, and the variance of the
/// equal-weight mixture, the mean of the members' variances (0 for a member
/// without) plus the variance of their poses across members (divided by M).
/// With one member: that member. The failures of every member are kept
/// (each volume once). Members must predict the same number of volumes.
Predictions combine_ensemble(const std::vector<Predictions>& members);

}  // namespace octb
