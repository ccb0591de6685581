// The pose convention, written once: a hexapod pose label is (t_x, t_y, t_z)
// in mm and (θ_x, θ_y, θ_z) in degrees, with R = R_x(θ_x)·R_y(θ_y)·R_z(θ_z)
// (docs/dataset-format.md). The simulator renders with it, the classical
// baseline and `octbench track` compose poses with it.
#pragma once
#include <Eigen/Geometry>

namespace octb {

/// The six label components in /poses order, as JSON names them, and their
/// short symbols for printed lines.
inline constexpr const char* kPoseComponents[6] = {"t_x",     "t_y",     "t_z",
                                                   "theta_x", "theta_y", "theta_z"};
inline constexpr const char* kPoseSymbols[6] = {"x", "y", "z", "θx", "θy", "θz"};

/// R_x(θ_x)·R_y(θ_y)·R_z(θ_z) for angles in degrees.
Eigen::Matrix3d rotation_xyz_deg(const Eigen::Vector3d& theta_deg);

struct Pose {
  Eigen::Vector3d t = Eigen::Vector3d::Zero();          // mm
  Eigen::Vector3d theta_deg = Eigen::Vector3d::Zero();  // degrees
  Eigen::Matrix3d rotation() const { return rotation_xyz_deg(theta_deg); }
  /// (t, θ) as one 6-vector, the order of a dataset's /poses rows.
  Eigen::Matrix<double, 6, 1> vector() const;
  static Pose from_vector(const Eigen::Matrix<double, 6, 1>& v);
};

/// Pose label <-> rigid transform (translation t, rotation R as above).
Eigen::Isometry3d pose_to_isometry(const Eigen::Matrix<double, 6, 1>& pose);
/// The inverse of pose_to_isometry for θ_y in (−90°, 90°).
Eigen::Matrix<double, 6, 1> isometry_to_pose(const Eigen::Isometry3d& t);

}  // namespace octb
