// The OCT acquisition simulator (docs/simulator.md): a hexapod moves a marker
// (A: POM prism, B: resin prism with cavities) inside a Telesto-like SD-OCT
// field of view, optionally with occluding objects; each A-scan is rendered
// with interface reflections, bulk scattering, Beer-Lambert attenuation,
// shadowing, confocal and roll-off fall-off, complex-Gaussian speckle, a noise
// floor and log compression, then area-downsampled to the stored size.
#pragma once
#include <Eigen/Dense>
#include <array>
#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "octbench/pose.h"

namespace octb {

/// A 6D pose: t (mm), θ (deg); R = R(θx) R(θy) R(θz) about moving axes.
struct SimulatorOptions {
  explicit SimulatorOptions(std::string marker) : marker(std::move(marker)) {}
  std::string marker;  // "A" or "B"
  bool occlusion = false;
  uint64_t seed = 1;
  std::array<int64_t, 3> acquisition{512, 128, 128};  // Z, Y, X rendered
  std::array<int64_t, 3> stored{64, 64, 64};          // Z, Y, X written (divides acquisition)
  std::array<double, 3> fov_mm{2.66, 10.0, 10.0};     // z, y, x
  // hexapod sampling ranges (uniform, ±)
  double t_xy_mm = 5.0, t_z_mm = 1.2, theta_deg = 10.0;
  // hexapod repeatability (uniform, ±), applied to the rendered pose only
  double repeat_t_mm = 0.020, repeat_theta_deg = 0.01146;
  // optics
  double axial_fwhm_um = 7.5, lateral_fwhm_um = 15.0;
  double focus_depth_mm = 1.0, rayleigh_mm = 1.5, rolloff_6db_mm = 2.0;
  double noise_floor = 1e-5;     // noise intensity relative to a unit reflector
  double dynamic_range_db = 50;  // mapped to 0..255 above the noise floor
  bool speckle = true;           // false: noise-free mean intensity (for tests)
  nlohmann::json to_json() const;
};

/// The task settings a suite's `simulate` table and `octbench simulate` may
/// change (docs/simulator.md, "A smaller task than the paper's"), by key:
/// lateral_fov_mm, t_xy_mm, t_z_mm, theta_deg, acquisition ([Z, Y, X]). A key
/// absent from `s` leaves o's value (the paper's by default).
void apply_task_settings(SimulatorOptions& o, const nlohmann::json& s);

/// What the simulator knows about one acquisition (for tests and provenance).
struct SceneInfo {
  Pose commanded, rendered;
  std::vector<std::string> objects;  // occluder types placed
  bool test_objects = false;
};

class Simulator {
 public:
  explicit Simulator(const SimulatorOptions& o);
  const SimulatorOptions& options() const { return o_; }
  /// Commanded pose of acquisition i (a pure function of seed and i).
  Pose commanded_pose(int64_t i) const;
  /// Renders acquisition i into `stored` (Z*Y*X bytes of the stored size).
  /// test_objects picks the occluder types held out for the test split.
  SceneInfo render(int64_t i, std::vector<uint8_t>& stored, bool test_objects = false) const;
  /// Hexapod frame -> OCT frame (the dataset's unknown fixed transform), mm.
  const Eigen::Isometry3d& hexapod_to_oct() const { return h2o_; }
  /// Marker point (marker frame, mm) in OCT coordinates (mm, z = depth) for a pose.
  Eigen::Vector3d marker_to_oct(const Pose& p, const Eigen::Vector3d& x) const;
  /// Occluder types: for training (and validation) and the disjoint held-out test set.
  static const std::vector<std::string>& train_object_types();
  static const std::vector<std::string>& test_object_types();

 private:
  SimulatorOptions o_;
  Eigen::Isometry3d h2o_;
  Eigen::Vector3d pivot_;
};

/// Simulates `count` acquisitions into an HDF5 dataset (written atomically).
/// split = {train, val, test} counts summing to count. progress(done, total).
void simulate_dataset(const SimulatorOptions& o, int64_t count, std::array<int64_t, 3> split,
                      const std::string& path,
                      const std::function<void(int64_t, int64_t)>& progress = {});

}  // namespace octb
