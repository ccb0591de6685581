// The geometry of the simulated markers A and B: a convex body in the marker
// frame, with air cavities in B (docs/simulator.md). The simulator renders it
// and the classical baseline fits to it, so it belongs to neither.
#pragma once
#include <Eigen/Geometry>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace octb {

/// The half-spaces n·x <= c (marker frame, mm, z up toward the probe, base at
/// z = 0) whose intersection is the body of marker "A" or "B", as listed in
/// docs/simulator.md; empty for any other name. n is not normalised.
std::vector<std::pair<Eigen::Vector3d, double>> marker_half_spaces(const std::string& marker);

/// Where the ray o + t·d crosses the convex body {x : n·x <= c for every plane}
/// (n of unit length): entry t0 < exit t1, with the planes' normals there.
struct RayCrossing {
  double t0 = 0, t1 = 0;
  Eigen::Vector3d n0 = Eigen::Vector3d::Zero(), n1 = Eigen::Vector3d::Zero();
};
/// nullopt when the ray misses the body. The simulator renders the markers
/// with this, and check_fit finds where a beam enters the model.
std::optional<RayCrossing> cross_half_spaces(
    const std::vector<std::pair<Eigen::Vector3d, double>>& planes, const Eigen::Vector3d& o,
    const Eigen::Vector3d& d);

/// An air cavity inside a marker body (marker frame, mm).
struct MarkerCavity {
  enum class Kind { kSphere, kCylinderX, kBox };
  Kind kind = Kind::kSphere;
  Eigen::Vector3d centre =
      Eigen::Vector3d::Zero();  // sphere centre; a point on the cylinder's axis
  double radius = 0;            // sphere, cylinder
  double half_length = 0;       // cylinder: |x - centre.x| <= half_length
  std::vector<std::pair<Eigen::Vector3d, double>> half_spaces;  // box: n·x <= c
};
/// The cavities of marker "B" (a sphere, a cylinder along x, a box channel); none for others.
std::vector<MarkerCavity> marker_cavities(const std::string& marker);

}  // namespace octb
