#include "octbench/marker_geometry.h"

#include <cmath>
#include <limits>

namespace octb {

std::vector<std::pair<Eigen::Vector3d, double>> marker_half_spaces(const std::string& marker) {
  using V = Eigen::Vector3d;
  if (marker == "A")  // 3.75 x 2.4 x 2 mm asymmetric prism
    return {
        {V(1, 0, 0), 1.875}, {V(-1, 0, 0), 1.875}, {V(0, 1, 0), 1.2},        {V(0, -1, 0), 1.2},
        {V(0, 0, -1), 0},    {V(0, 0, 1), 2.0},    {V(0.18667, 0, 1), 1.65},  // top slanted along x
        {V(1, 1, 0), 2.4},    // vertical chamfer on the +x+y edge
        {V(0, -1, 1), 2.6}};  // bevel on the -y top edge
  if (marker == "B")          // 3.2 x 2.68 x 1.9 mm
    return {{V(1, 0, 0), 1.6},  {V(-1, 0, 0), 1.6}, {V(0, 1, 0), 1.34},    {V(0, -1, 0), 1.34},
            {V(0, 0, -1), 0},   {V(0, 0, 1), 1.9},  {V(0, 0.149, 1), 1.7},  // top slanted along y
            {V(1, -1, 0), 2.3},    // chamfer on the +x-y edge
            {V(0.3, 0, 1), 2.1}};  // bevel on the +x top edge
  return {};
}

std::vector<MarkerCavity> marker_cavities(const std::string& marker) {
  if (marker != "B") return {};
  using V = Eigen::Vector3d;
  MarkerCavity sphere, cylinder, channel;
  sphere.centre = V(-0.6, 0.3, 1.15);
  sphere.radius = 0.35;
  cylinder.kind = MarkerCavity::Kind::kCylinderX;
  cylinder.centre = V(0, -0.55, 1.3);
  cylinder.radius = 0.16;
  cylinder.half_length = 1.1;
  channel.kind = MarkerCavity::Kind::kBox;  // a rectangular channel along y
  channel.half_spaces = {{V(1, 0, 0), 1.0},  {V(-1, 0, 0), -0.6}, {V(0, 1, 0), 0.9},
                         {V(0, -1, 0), 0.9}, {V(0, 0, 1), 1.05},  {V(0, 0, -1), -0.8}};
  return {sphere, cylinder, channel};
}

std::optional<RayCrossing> cross_half_spaces(
    const std::vector<std::pair<Eigen::Vector3d, double>>& planes, const Eigen::Vector3d& o,
    const Eigen::Vector3d& d) {
  RayCrossing h;
  h.t0 = -1e30;
  h.t1 = 1e30;
  for (const auto& [n, c] : planes) {
    const double dn = n.dot(d), on = n.dot(o) - c;
    if (std::abs(dn) < 1e-12) {
      if (on > 0) return std::nullopt;  // parallel to the plane, outside it
      continue;
    }
    const double t = -on / dn;
    if (dn < 0) {
      if (t > h.t0) h.t0 = t, h.n0 = n;
    } else if (t < h.t1) {
      h.t1 = t, h.n1 = n;
    }
  }
  if (h.t0 >= h.t1) return std::nullopt;
  return h;
}

}  // namespace octb
