// Feature detection and rigid registration for the classical baseline
// (method "zhang_woern", docs/baseline.md): surface and interface points per
// A-scan, trimmed ICP seeded by centroids and principal axes, the closed-form
// rigid fit (Umeyama), and the hexapod-to-OCT calibration (AX = XB).
#pragma once
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "octbench/pose.h"

namespace octb {

/// Points are OCT coordinates in mm: x, y lateral, z depth (voxel centres at
/// (i + 0.5) · spacing).
using PointCloud = std::vector<Eigen::Vector3d>;

struct FeatureOptions {
  double threshold_k = 8;    // threshold = noise median + k · noise sigma (MAD-based) ...
  double min_contrast = 25;  // ... and at least the median plus this many grey levels
  int64_t max_peaks = 1;     // 1: surface only; more: also deeper interfaces
  int64_t min_gap = 3;       // samples between two peaks of one A-scan
  double max_slope = 1.5;    // surface points with a steeper depth step to a neighbour are left out
};

/// The median of v by nth_element: for an even count, the upper of the two
/// middle values. v must not be empty.
double median_of(std::vector<double> v);

/// Noise statistics of a volume: median and robust sigma (1.4826 · MAD) of all voxels.
struct NoiseFloor {
  double median = 0, sigma = 0, threshold = 0;
};
NoiseFloor estimate_noise(const uint8_t* volume, int64_t n);

/// Per A-scan: the first sample above the threshold, refined to the local
/// maximum that follows with a parabolic (sub-voxel) fit; with max_peaks > 1
/// also later maxima separated from the previous one by a dip under the
/// threshold. `surface` (if given) receives the first peak's depth per A-scan
/// (NaN where none or on a steep wall), Y × X; `status` (if given) per A-scan
/// 1 = something above the threshold, 0 = nothing, -1 = bright from the first
/// sample (the surface lies above the field of view). Returns the first-surface
/// points first (one per finite `surface` entry), then the deeper ones. volume is Z × Y × X (z
/// fastest-varying last: index (z·Y + y)·X + x).
PointCloud extract_features(const uint8_t* volume, const std::array<int64_t, 3>& shape,
                            const std::array<double, 3>& spacing_mm, const FeatureOptions& o,
                            NoiseFloor* noise = nullptr, std::vector<double>* surface = nullptr,
                            std::vector<int8_t>* status = nullptr);

/// Extra points on the first-peak surface between neighbouring A-scans
/// (bilinear, `factor` per pitch and axis), where the four depths differ by
/// less than max_step_mm. Makes a reference cloud dense enough that
/// point-to-point ICP does not snap to the A-scan grid.
PointCloud densify_surface(const std::vector<double>& surface_depth, int64_t Y, int64_t X,
                           const std::array<double, 3>& spacing_mm, int64_t factor,
                           double max_step_mm);

struct IcpOptions {
  double reject_k = 3;            // pairs farther than max(reject_k · median distance, ...
  double reject_floor_mm = 0.15;  // ... this floor) are outliers
  int64_t max_iterations = 60;
  double tolerance_mm = 2e-4;    // stop when the update moves no point more than this
  double max_rotation_deg = 45;  // a result rotated further from the reference is implausible
  bool point_to_plane = false;   // minimise distances along the fixed cloud's normals
                                 // (linearised, 6×6 normal equations) instead of Umeyama
};

struct IcpResult {
  Eigen::Isometry3d transform =
      Eigen::Isometry3d::Identity();  // maps the moving cloud onto the fixed one
  double rms_mm = 0;                  // RMS distance of the kept correspondences
  int64_t kept = 0;                   // correspondences kept in the last iteration
  int64_t iterations = 0;
  bool converged = false;
  bool plausible = true;  // rotation within max_rotation_deg
  std::string seed;       // which initialisation won: "centroid" or "principal-axes"
};

/// A k-d tree over a fixed cloud (nanoflann), queried by ICP.
class FixedCloud {
 public:
  explicit FixedCloud(PointCloud points);
  ~FixedCloud();
  FixedCloud(const FixedCloud&) = delete;
  FixedCloud& operator=(const FixedCloud&) = delete;
  const PointCloud& points() const { return points_; }
  /// Unit surface normal per point: the least-variance axis of its 8 nearest
  /// neighbours (sign arbitrary). Computed on first call (thread-safe).
  const PointCloud& normals() const;
  /// Index of the nearest fixed point and the squared distance.
  std::pair<size_t, double> nearest(const Eigen::Vector3d& q) const;

 private:
  struct Tree;
  /// The k nearest fixed points of q (indices, squared distances); returns how many.
  size_t knn(const Eigen::Vector3d& q, size_t k, size_t* idx, double* d2) const;
  PointCloud points_;
  mutable PointCloud normals_;
  mutable std::once_flag normals_once_;
  std::unique_ptr<Tree> tree_;
};

/// Robust ICP of `moving` onto `fixed`, started from the centroid shift and
/// from the principal-axes alignment closest to the identity; returns the run
/// that keeps more pairs (then: the lower RMS).
IcpResult register_icp(const PointCloud& moving, const FixedCloud& fixed, const IcpOptions& o);

/// Solves A_i X = X B_i for a rigid X in the least-squares sense: rotation by
/// aligning the rotation vectors (Kabsch), then translation by linear least
/// squares. Needs at least 3 pairs with non-parallel rotation axes.
Eigen::Isometry3d solve_ax_xb(const std::vector<Eigen::Isometry3d>& a,
                              const std::vector<Eigen::Isometry3d>& b);

/// Solves T_i = X H_i Y for rigid X and Y in the least-squares sense, where T_i
/// are measured marker poses (marker -> OCT) and H_i the hexapod poses: X is
/// the hexapod-to-OCT transform, Y the marker-to-platform one. Starts from
/// AX = XB on the motions relative to the first pair; the rotations then
/// alternate R_Y = mean(R_H⁻¹ R_X⁻¹ R_T) and R_X = mean(R_T R_Y⁻¹ R_H⁻¹)
/// (projected onto SO(3)) until they stop changing, and the translations are
/// the linear least-squares solution given them. Needs 3 pairs or more.
std::pair<Eigen::Isometry3d, Eigen::Isometry3d> solve_ax_yb(
    const std::vector<Eigen::Isometry3d>& t, const std::vector<Eigen::Isometry3d>& h);

}  // namespace octb
