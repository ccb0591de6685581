#include <catch2/catch.hpp>
#include <cmath>

#include "octbench/evaluation.h"
#include "octbench/metric.h"
#include "octbench/metric_math.h"
#include "octbench/quantile.h"

using namespace octb;

// Two samples, two outputs; values chosen so every metric is easy by hand.
static Eigen::MatrixXd truth() { return (Eigen::MatrixXd(3, 2) << 0, 0, 1, 2, 2, 4).finished(); }
static Eigen::MatrixXd pred() { return (Eigen::MatrixXd(3, 2) << 1, 0, 1, 4, 2, 4).finished(); }

TEST_CASE("MAE is the per-sample mean over outputs, then mean and std over samples", "[metrics]") {
  // per-sample errors: (1+0)/2 = 0.5, (0+2)/2 = 1, 0 -> mean 0.5, std (n-1) = 0.5
  auto m = metric_mae(pred(), truth());
  CHECK(m.mean == Approx(0.5));
  CHECK(m.std == Approx(0.5));
}

TEST_CASE("rMAE divides by each output's ground-truth std", "[metrics]") {
  // std col0 = 1, std col1 = 2: per-sample (1/1 + 0)/2 = 0.5, (0 + 2/2)/2 = 0.5, 0 -> mean 1/3
  auto m = metric_rmae(pred(), truth());
  CHECK(m.mean == Approx(1.0 / 3.0));
  CHECK(m.std == Approx(std::sqrt(((1.0 / 6) * (1.0 / 6) * 2 + (1.0 / 3) * (1.0 / 3)) / 2)));
}

TEST_CASE("aCC is the mean Pearson correlation over outputs", "[metrics]") {
  // col0: pred (1,1,2) vs truth (0,1,2): r = 0.8660254; col1: (0,4,4) vs (0,2,4): r = 0.8660254
  auto m = metric_acc(pred(), truth());
  CHECK(m.mean == Approx(std::sqrt(3.0) / 2));
  CHECK(metric_acc(truth(), truth()).mean == Approx(1.0));
}

TEST_CASE("per axis: MAE and aCC of each component, a constant prediction at aCC 0", "[metrics]") {
  Eigen::MatrixXd t(4, 6), p(4, 6);
  t << 0, 1, 2, 3, 4, 5,  //
      1, 2, 3, 4, 5, 6,   //
      2, 3, 4, 5, 6, 7,   //
      3, 5, 5, 6, 7, 9;
  p = t;
  p.col(5).setConstant(6);  // theta_z not learnt: the same prediction for every volume
  p.col(0) = -t.col(0);     // t_x reversed
  p(1, 4) += 1;             // theta_y imprecise
  auto j = evaluate_poses(p, t, Eigen::VectorXd::Ones(6));
  const auto pos = j["position"]["acc_per_component"];
  const auto ang = j["orientation"]["acc_per_component"];
  CHECK(pos[0].get<double>() == Approx(-1));
  CHECK(pos[1].get<double>() == Approx(1));
  CHECK(ang[0].get<double>() == Approx(1));
  CHECK(ang[1].get<double>() < 1);
  CHECK(ang[1].get<double>() > 0.5);
  CHECK(ang[2].get<double>() == 0);
  CHECK(j["orientation"]["mae_per_component"][2].get<double>() == Approx((1.0 + 0 + 1 + 3) / 4));
  CHECK(j["orientation"]["acc"]["mean"].get<double>() ==
        Approx((ang[0].get<double>() + ang[1].get<double>()) / 3));
}

TEST_CASE("RMSE and MSE", "[metrics]") {
  CHECK(metric_rmse(pred(), truth()).mean == Approx(std::sqrt(5.0 / 6.0)));
  auto m = metric_mse(pred(), truth());  // per sample: 0.5, 2, 0
  CHECK(m.mean == Approx(2.5 / 3));
}

TEST_CASE("metrics are registered under their names", "[metrics]") {
  CHECK(metrics().at("mae").compute(pred(), truth()).mean == Approx(0.5));
  CHECK(metrics().at("acc").unit == "1");
}

TEST_CASE("one quantile function, three named rules", "[metrics]") {
  using octb::QuantileRule;
  const std::vector<double> even{4, 1, 3, 2}, odd{5, 1, 4, 2, 3};
  CHECK(octb::median(even) == 2.5);  // the mean of the middle two
  CHECK(octb::median(odd) == 3);
  CHECK(octb::quantile(even, 0.5, QuantileRule::Higher) == 3);  // the upper median
  CHECK(octb::quantile(odd, 0.5, QuantileRule::Higher) == 3);
  std::vector<double> ten;
  for (int i = 10; i >= 1; --i) ten.push_back(i);
  CHECK(octb::quantile(ten, 0.9, QuantileRule::InvertedCdf) == 9);  // nearest rank: ceil(9) = 9th
  CHECK(octb::quantile(ten, 0.91, QuantileRule::InvertedCdf) == 10);
  CHECK(octb::quantile(ten, 0.9, QuantileRule::Linear) == Approx(9.1));
  CHECK(octb::quantile(ten, 0.0) == 1);
  CHECK(octb::quantile(ten, 1.0) == 10);
  CHECK(std::isnan(octb::median({})));
}
