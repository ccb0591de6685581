// Random hexapod poses for tests (t in mm, θ in degrees, the paper's ranges).
#pragma once
#include <Eigen/Dense>
#include <random>

namespace octb_test {

inline Eigen::Matrix<double, 6, 1> random_pose(std::mt19937& g) {
  std::uniform_real_distribution<double> t(-5, 5), a(-10, 10);
  Eigen::Matrix<double, 6, 1> p;
  p << t(g), t(g), t(g) / 4, a(g), a(g), a(g);
  return p;
}

}  // namespace octb_test
