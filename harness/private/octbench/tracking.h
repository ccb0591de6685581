// Tracking: the relative motion between two predicted poses.
#pragma once
#include <Eigen/Geometry>

namespace octb {

struct RelativeMotion {
  Eigen::Matrix4d matrix =
      Eigen::Matrix4d::Identity();  // T_b · T_a⁻¹: maps the marker at pose a onto pose b
  Eigen::Vector3d translation_mm = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();  // unit rotation axis (z when the angle is 0)
  double angle_deg = 0;                             // in [0, 180]
};

/// Poses are hexapod labels (t in mm, θ in degrees, R = R(θx)·R(θy)·R(θz)).
RelativeMotion relative_motion(const Eigen::Matrix<double, 6, 1>& a,
                               const Eigen::Matrix<double, 6, 1>& b);

}  // namespace octb
