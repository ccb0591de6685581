// The fit of one volume's features to the marker's body: the "model"
// reference of the classical baseline (docs/baseline.md). The body is the
// marker's construction drawing (octbench/marker_geometry.h), the same planes
// the simulator renders, not a scan.
#pragma once
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "octbench/marker_geometry.h"

namespace octb {

/// A marker body as unit-normal half-spaces, with its cavities.
class MarkerModel {
 public:
  /// The model of marker "A" or "B"; nullopt for markers without one (e.g. real data).
  static std::optional<MarkerModel> builtin(const std::string& marker);
  explicit MarkerModel(std::vector<std::pair<Eigen::Vector3d, double>> half_spaces,
                       std::vector<MarkerCavity> cavities = {});

  /// Signed distance of q (marker frame) to the body's faces: the largest
  /// plane distance (exact inside and next to a face; an underestimate near
  /// edges outside).
  double distance(const Eigen::Vector3d& q) const;
  /// The face that distance() takes (index into planes()) and that distance.
  std::pair<size_t, double> active_face(const Eigen::Vector3d& q) const;
  /// Corners of the body intersected with extra half-spaces (same frame).
  std::vector<Eigen::Vector3d> corners(
      const std::vector<std::pair<Eigen::Vector3d, double>>& extra = {}) const;
  /// Corners of the top faces (normal within 45° of the marker's z axis): their
  /// outline seen from the probe is what marker_view measures. Found once, at
  /// construction.
  const std::vector<Eigen::Vector3d>& top_corners() const { return top_; }
  const std::vector<std::pair<Eigen::Vector3d, double>>& planes() const { return planes_; }
  /// Unsigned distance of q to the nearest cavity wall (infinity without cavities).
  double cavity_distance(const Eigen::Vector3d& q) const;
  bool has_cavities() const { return !cavities_.empty(); }

 private:
  std::vector<std::pair<Eigen::Vector3d, double>> planes_;  // unit n, c
  std::vector<MarkerCavity> cavities_;
  std::vector<Eigen::Vector3d> top_;  // top_corners()
};

/// What a volume shows of a marker for a model fit, in OCT coordinates (mm,
/// as extract_features): first-surface points of the top faces (not on steep
/// walls, not at their edge) and outline points of the top faces, where their
/// coverage of the A-scans crosses one half between two neighbouring A-scans
/// (linear interpolation).
struct MarkerView {
  std::vector<Eigen::Vector3d> surface;
  std::vector<Eigen::Vector2d> outline;
  /// Stored A-scans near the outline: centre (x, y) and the measured coverage 0..1.
  std::vector<std::pair<Eigen::Vector2d, double>> coverage;
  std::array<double, 2> pitch_mm{0, 0};              // stored A-scan pitch, y and x
  std::array<int64_t, 2> acquired_per_stored{1, 1};  // acquired A-scans per stored one, y and x
  std::vector<Eigen::Vector3d> interfaces;  // deeper peaks (cavity floors), filled by the caller
  /// Stored A-scans (Y × X, row-major) with nothing above the feature threshold.
  std::array<int64_t, 2> grid{0, 0};
  std::vector<uint8_t> empty;
  double depth_mm = 0, axial_mm = 0;  // the volume's depth range (Z × spacing) and its spacing
};

/// Builds the view of one volume (Z × Y × X, as extract_features).
/// surface_depth: first-peak depth per A-scan (NaN: none or steep), status:
/// per A-scan 1 = marker seen, 0 = nothing above the threshold, -1 = unknown
/// (bright from the first sample), noise_median: the volume's noise median.
/// An A-scan's coverage is its peak above the noise median at the depth the
/// neighbouring top surface predicts there, over the median peak of interior
/// top A-scans (all 8 neighbours on the top) within 3 pitches.
/// acquired_per_stored: how many acquired A-scans (y, x) were averaged into one
/// stored A-scan (simulated data: acquisition / stored size; 1 when unknown).
MarkerView marker_view(const uint8_t* volume, const std::array<int64_t, 3>& shape,
                       const std::array<double, 3>& spacing_mm,
                       const std::vector<double>& surface_depth, const std::vector<int8_t>& status,
                       double noise_median, std::array<int64_t, 2> acquired_per_stored = {1, 1});

struct ModelFitOptions {
  int64_t max_iterations = 150;
};

struct ModelFitResult {
  Eigen::Isometry3d model_to_oct = Eigen::Isometry3d::Identity();
  double surface_rms_mm = 0;    // RMS distance of the surface points to the faces (inliers)
  double outline_rms_mm = 0;    // RMS distance of the outline points to the silhouette
  double interface_rms_mm = 0;  // RMS distance of the interface points to the cavities
  double cost = 0;              // the robust cost at the end (for comparing starts)
  int64_t iterations = 0;
  bool converged = false;
};

/// Fits the marker's pose to a view by Levenberg–Marquardt from `start`, in
/// five stages. All fit surface points to the model's faces and interface
/// points to the nearest cavity wall (when the model has cavities). The first
/// fits the outline points to the outline of the top faces projected along the
/// beam (OCT z); the other four, each from the one before, the measured
/// coverage of the A-scans near the outline to the coverage the model predicts:
/// the share of the acquired A-scans inside the outline, each counted with a
/// logistic ramp that narrows from one acquired pitch to 0.45, 0.2 and 0.05 of
/// it (wide ramps first: fewer local minima; the edge's sub-A-scan position is
/// what the averaged A-scans still record). Each term is weighted by its own
/// robust spread (1.4826 · MAD), with Huber weights at 2 spreads.
ModelFitResult fit_marker_model(const MarkerModel& model, const MarkerView& view,
                                const Eigen::Isometry3d& start, const ModelFitOptions& o);

/// How far a fitted pose agrees with what the volume shows. A wrong fit of a
/// partial view can have small residuals on the few points it explains; it
/// still puts the top faces over A-scans that show nothing, or leaves the
/// top-face points outside them.
struct FitCheck {
  int64_t covered = 0;  // A-scans the top outline covers by at least one pitch, the top in range
  int64_t covered_empty = 0;    // ... of them with nothing above the threshold
  int64_t surface = 0;          // top-face points of the view
  int64_t surface_outside = 0;  // ... of them more than one pitch outside the top outline
  int64_t surface_far = 0;      // ... of them more than one pitch from the body's faces
  double empty_share() const {
    return covered ? static_cast<double>(covered_empty) / static_cast<double>(covered) : 0.0;
  }
  double outside_share() const {
    return surface ? static_cast<double>(surface_outside) / static_cast<double>(surface) : 0.0;
  }
  double far_share() const {
    return surface ? static_cast<double>(surface_far) / static_cast<double>(surface) : 0.0;
  }
  /// Empty when the fit agrees with the view at share k (0..1); otherwise what
  /// contradicts it: more than k of the covered A-scans empty, more than k of
  /// the top-face points outside the top or off the faces, or fewer covered
  /// A-scans than k × the top-face points. k = 1 never contradicts.
  std::string contradiction(double k) const;
};
/// The check of the pose model_to_oct against view.empty and view.surface: the
/// model's top outline along OCT z, and where a covered A-scan's beam enters
/// the body (it counts only within the depth range, two samples from its ends).
FitCheck check_fit(const MarkerModel& model, const MarkerView& view,
                   const Eigen::Isometry3d& model_to_oct);

/// Signed distance of p to the convex polygon `hull` (counter-clockwise,
/// from convex_hull_2d); negative inside.
double polygon_distance(const std::vector<Eigen::Vector2d>& hull, const Eigen::Vector2d& p);
/// Convex hull, counter-clockwise, without collinear points (Andrew's monotone chain).
std::vector<Eigen::Vector2d> convex_hull_2d(std::vector<Eigen::Vector2d> pts);

}  // namespace octb
