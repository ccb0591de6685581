#include "octbench/tracking.h"

#include <cmath>

#include "octbench/pose.h"

namespace octb {

RelativeMotion relative_motion(const Eigen::Matrix<double, 6, 1>& a,
                               const Eigen::Matrix<double, 6, 1>& b) {
  const Eigen::Isometry3d t = pose_to_isometry(b) * pose_to_isometry(a).inverse();
  RelativeMotion m;
  m.matrix = t.matrix();
  m.translation_mm = t.translation();
  Eigen::AngleAxisd aa(t.linear());
  m.angle_deg = aa.angle() * 180 / M_PI;
  if (aa.angle() > 1e-12) m.axis = aa.axis();
  return m;
}

}  // namespace octb
