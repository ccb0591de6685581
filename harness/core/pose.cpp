#include "octbench/pose.h"

#include <algorithm>
#include <cmath>

namespace octb {

Eigen::Matrix3d rotation_xyz_deg(const Eigen::Vector3d& deg) {
  constexpr double k = M_PI / 180.0;
  return (Eigen::AngleAxisd(deg.x() * k, Eigen::Vector3d::UnitX()) *
          Eigen::AngleAxisd(deg.y() * k, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(deg.z() * k, Eigen::Vector3d::UnitZ()))
      .toRotationMatrix();
}

Eigen::Matrix<double, 6, 1> Pose::vector() const {
  Eigen::Matrix<double, 6, 1> v;
  v << t, theta_deg;
  return v;
}

Pose Pose::from_vector(const Eigen::Matrix<double, 6, 1>& v) {
  Pose p;
  p.t = v.head<3>();
  p.theta_deg = v.tail<3>();
  return p;
}

Eigen::Isometry3d pose_to_isometry(const Eigen::Matrix<double, 6, 1>& p) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = rotation_xyz_deg(p.tail<3>());
  t.translation() = p.head<3>();
  return t;
}

Eigen::Matrix<double, 6, 1> isometry_to_pose(const Eigen::Isometry3d& t) {
  constexpr double deg = 180.0 / M_PI;
  const Eigen::Matrix3d r = t.linear();
  // R = Rx(a) Ry(b) Rz(c): r02 = sin b, r12 = −sin a cos b, r22 = cos a cos b, r01 = −cos b sin c,
  // r00 = cos b cos c
  Eigen::Matrix<double, 6, 1> p;
  p.head<3>() = t.translation();
  p(4) = std::asin(std::clamp(r(0, 2), -1.0, 1.0)) * deg;
  p(3) = std::atan2(-r(1, 2), r(2, 2)) * deg;
  p(5) = std::atan2(-r(0, 1), r(0, 0)) * deg;
  return p;
}

}  // namespace octb
