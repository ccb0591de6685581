// The classical baseline (method zhang_woern): pose conversions, the
// hexapod-to-OCT calibration, ICP, and end-to-end runs on simulated and real volumes.
#include <catch2/catch.hpp>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>

#include "octbench/dataset.h"
#include "octbench/evaluation.h"
#include "octbench/method.h"
#include "plugins/datasets/simulator/simulator.h"
#include "plugins/methods/zhang_woern/feature_registration.h"
#include "plugins/methods/zhang_woern/marker_model.h"
#include "pose_util.h"
#include "test_util.h"

using namespace octb;
using octb_test::octbench;
using octb_test::random_pose;

namespace {

double angle_deg(const Eigen::Isometry3d& t) {
  return Eigen::AngleAxisd(t.linear()).angle() * 180 / M_PI;
}

std::string noise_free_dataset() {
  auto dir = std::filesystem::path(OCTB_TEST_BUILD_DIR) /
             ("test-data-schema" + std::to_string(octb::kDatasetSchemaVersion));
  std::filesystem::create_directories(dir);
  auto path = dir / "noise-free-b64.h5";
  if (!std::filesystem::exists(path))
    octb_test::run(std::string(OCTB_BINARY) +
                   " --threads 2 simulate --marker B --size 64x64x64 --count 160 " +
                   "--split 120,0,40 --no-speckle --seed 3 --out " + path.string());
  return path.string();
}

}  // namespace

TEST_CASE("hexapod poses round-trip through 4x4 transforms", "[baseline]") {
  std::mt19937 g(1);
  for (int i = 0; i < 100; ++i) {
    auto p = random_pose(g);
    auto q = isometry_to_pose(pose_to_isometry(p));
    REQUIRE((p - q).cwiseAbs().maxCoeff() < 1e-9);
  }
  // R = R(θx) R(θy) R(θz): a pure θz maps x onto (cos, sin)
  Eigen::Matrix<double, 6, 1> z;
  z << 0, 0, 0, 0, 0, 90;
  REQUIRE((pose_to_isometry(z) * Eigen::Vector3d::UnitX() - Eigen::Vector3d::UnitY()).norm() <
          1e-12);
}

TEST_CASE("AX = XB recovers a known hexapod-to-OCT transform", "[baseline]") {
  std::mt19937 g(2);
  const Eigen::Isometry3d x = pose_to_isometry(random_pose(g));
  std::vector<Eigen::Isometry3d> a, b;
  for (int i = 0; i < 30; ++i) {
    b.push_back(pose_to_isometry(random_pose(g)));
    a.push_back(x * b.back() * x.inverse());
  }
  const Eigen::Isometry3d e = solve_ax_xb(a, b).inverse() * x;
  REQUIRE(angle_deg(e) < 1e-6);
  REQUIRE(e.translation().norm() < 1e-9);
  REQUIRE_THROWS(solve_ax_xb({a[0], a[1]}, {b[0], b[1]}));
}

TEST_CASE("T = X H Y recovers the hexapod-to-OCT and marker-to-platform transforms", "[baseline]") {
  std::mt19937 g(4);
  Eigen::Matrix<double, 6, 1> px, py;
  px << 5, 4.5, 2.3, 178, 3, -2;
  py << 0.1, -0.05, -1.0, 1, -2, 0.5;
  const Eigen::Isometry3d x = pose_to_isometry(px), y = pose_to_isometry(py);
  std::vector<Eigen::Isometry3d> t, h;
  for (int i = 0; i < 40; ++i) {
    h.push_back(pose_to_isometry(random_pose(g)));
    t.push_back(x * h.back() * y);
  }
  auto [ex, ey] = solve_ax_yb(t, h);
  REQUIRE(angle_deg(ex.inverse() * x) < 1e-8);
  REQUIRE((ex.inverse() * x).translation().norm() < 1e-8);
  REQUIRE(angle_deg(ey.inverse() * y) < 1e-8);
  REQUIRE((ey.inverse() * y).translation().norm() < 1e-8);
  REQUIRE_THROWS(solve_ax_yb({t[0], t[1]}, {h[0], h[1]}));
}

TEST_CASE("marker models: geometry, outline and coverage", "[baseline]") {
  REQUIRE_FALSE(MarkerModel::builtin("needle").has_value());
  auto b = MarkerModel::builtin("B");
  REQUIRE(b.has_value());
  REQUIRE(b->has_cavities());
  REQUIRE_FALSE(MarkerModel::builtin("A")->has_cavities());
  // inside the body negative, on the base zero, the base's corners lie on z = 0
  REQUIRE(b->distance({0, 0, 1}) < -0.5);
  REQUIRE(b->distance({0, 0, 0}) == Approx(0).margin(1e-12));
  REQUIRE(b->distance({0, 0, 3}) > 0.9);
  int base = 0;
  for (const auto& c : b->corners()) {
    REQUIRE(b->distance(c) == Approx(0).margin(1e-9));
    base += std::abs(c.z()) < 1e-9;
  }
  REQUIRE(base == 5);  // a rectangle with one chamfered corner
  for (const auto& c : b->top_corners()) REQUIRE(c.z() > 1.0);
  // the sphere cavity: its wall is 0.35 mm from its centre
  REQUIRE(b->cavity_distance({-0.6, 0.3, 1.15}) == Approx(0.35).margin(1e-9));
  REQUIRE(b->cavity_distance({-0.6, 0.3, 1.5}) == Approx(0).margin(1e-9));
  // 2D helpers: a unit square
  auto hull = convex_hull_2d({{0, 0}, {1, 0}, {1, 1}, {0, 1}, {0.5, 0.5}, {1, 0.5}});
  REQUIRE(hull.size() == 4);
  REQUIRE(polygon_distance(hull, {0.5, 0.5}) == Approx(-0.5));
  REQUIRE(polygon_distance(hull, {2, 0.5}) == Approx(1));
  REQUIRE(polygon_distance(hull, {2, 2}) == Approx(std::sqrt(2.0)));
}

namespace {
// Noise-free simulated marker B volumes at 64³ (seed 3) with their true
// model -> OCT transform, in extract_features' frame (origin at the corner).
struct SimulatedViews {
  SimulatorOptions o{"B"};
  std::unique_ptr<Simulator> sim;
  const std::array<int64_t, 3> shape{64, 64, 64};
  std::array<double, 3> sp{};
  SimulatedViews() {
    o.speckle = false;
    o.seed = 3;
    sim = std::make_unique<Simulator>(o);
    sp = {o.fov_mm[0] / 64, o.fov_mm[1] / 64, o.fov_mm[2] / 64};
  }
  std::pair<Eigen::Isometry3d, MarkerView> operator()(int i) const {
    std::vector<uint8_t> v;
    const SceneInfo info = sim->render(i, v);
    Eigen::Isometry3d truth = Eigen::Isometry3d::Identity();
    const Eigen::Vector3d o0 = sim->marker_to_oct(info.rendered, Eigen::Vector3d::Zero());
    for (int k = 0; k < 3; ++k)
      truth.linear().col(k) = sim->marker_to_oct(info.rendered, Eigen::Vector3d::Unit(k)) - o0;
    truth.translation() = o0 + Eigen::Vector3d(o.fov_mm[2] / 2, o.fov_mm[1] / 2, 0);
    std::vector<double> depth;
    std::vector<int8_t> status;
    NoiseFloor nf;
    extract_features(v.data(), shape, sp, FeatureOptions(), &nf, &depth, &status);
    return {truth, marker_view(v.data(), shape, sp, depth, status, nf.median, {2, 2})};
  }
};
}  // namespace

TEST_CASE("the marker model fit recovers simulated poses from a rough start", "[baseline]") {
  const SimulatedViews views;
  const auto model = *MarkerModel::builtin("B");
  std::vector<double> pos, ang;
  for (int i = 0; i < 9; ++i) {
    const auto [truth, view] = views(i);
    if (view.surface.size() < 150) continue;  // a partial view
    REQUIRE(view.outline.size() > 20);
    REQUIRE(view.coverage.size() > view.outline.size());
    Eigen::Matrix<double, 6, 1> off;
    off << 0.25, -0.2, 0.05, 1.5, -1, 3;  // about 1.5 voxels and 3° off, as ICP leaves it
    const ModelFitResult f =
        fit_marker_model(model, view, truth * pose_to_isometry(off), ModelFitOptions());
    const Eigen::Vector3d c(0, 0, 1);
    pos.push_back((f.model_to_oct * c - truth * c).norm());
    ang.push_back(angle_deg(truth.inverse() * f.model_to_oct));
    CHECK(f.surface_rms_mm < 0.01);
  }
  REQUIRE(pos.size() >= 5);
  std::sort(pos.begin(), pos.end());
  std::sort(ang.begin(), ang.end());
  INFO("median " << pos[pos.size() / 2] * 1000 << " µm, " << ang[ang.size() / 2] << "°");
  REQUIRE(pos[pos.size() / 2] < 0.03);
  REQUIRE(ang[ang.size() / 2] < 0.25);
}

TEST_CASE("a model fit is checked against the whole view", "[baseline]") {
  const SimulatedViews views;
  const auto model = *MarkerModel::builtin("B");
  int64_t checked = 0;
  for (int i = 0; i < 6; ++i) {
    const auto [truth, view] = views(i);
    if (view.surface.size() < 30) continue;
    ++checked;
    // the true pose agrees with the view
    const FitCheck c = check_fit(model, view, truth);
    INFO("volume " << i << ": covered " << c.covered << ", empty " << c.covered_empty
                   << ", top points " << c.surface << ", outside " << c.surface_outside
                   << ", off the faces " << c.surface_far);
    REQUIRE(c.covered > 0);
    REQUIRE(c.surface == static_cast<int64_t>(view.surface.size()));
    REQUIRE(c.empty_share() < 0.05);
    REQUIRE(c.outside_share() < 0.05);
    REQUIRE(c.far_share() < 0.05);
    REQUIRE(c.contradiction(0.25).empty());
    // a pose 1.5 mm to the side, or tilted by 20°, does not
    Eigen::Isometry3d side = truth;
    side.translation() += Eigen::Vector3d(1.5, 0, 0);
    const std::string w1 = check_fit(model, view, side).contradiction(0.25);
    INFO("shifted: " << w1);
    REQUIRE(!w1.empty());
    Eigen::Isometry3d tilt =
        truth * Eigen::Isometry3d(Eigen::AngleAxisd(20 * M_PI / 180, Eigen::Vector3d::UnitX()));
    const std::string w2 = check_fit(model, view, tilt).contradiction(0.25);
    INFO("tilted: " << w2);
    REQUIRE(!w2.empty());
    // k = 1 switches the check off
    REQUIRE(check_fit(model, view, side).contradiction(1).empty());
  }
  REQUIRE(checked >= 4);
}

TEST_CASE("ICP recovers a rigid motion of a volume's feature cloud", "[baseline]") {
  auto d = Dataset::open(noise_free_dataset());
  const auto& m = d->meta();
  std::vector<double> depth;
  auto v = d->volume(d->split("train")[0]);
  PointCloud pts = extract_features(v.data_ptr<uint8_t>(), m.shape, m.spacing_mm, FeatureOptions(),
                                    nullptr, &depth);
  REQUIRE(pts.size() > 100);
  // every surface point lies in the volume, and most are sub-voxel (not on a sample centre)
  int64_t off_centre = 0;
  for (const auto& p : pts) {
    REQUIRE(p.z() > 0);
    REQUIRE(p.z() < m.fov_mm[0]);
    const double f = p.z() / m.spacing_mm[0] - 0.5;
    off_centre += std::abs(f - std::round(f)) > 1e-3;
  }
  REQUIRE(off_centre > static_cast<int64_t>(pts.size()) / 2);
  PointCloud fixed = pts;
  auto dense = densify_surface(depth, m.shape[1], m.shape[2], m.spacing_mm, 4, 3 * m.spacing_mm[1]);
  fixed.insert(fixed.end(), dense.begin(), dense.end());
  FixedCloud fc(fixed);
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& p : pts) c += p;
  c /= static_cast<double>(pts.size());
  Eigen::Matrix<double, 6, 1> motion;
  motion << 0.12, -0.2, 0.05, 3, -2, 4;
  const Eigen::Isometry3d t =
      Eigen::Translation3d(c) * pose_to_isometry(motion) * Eigen::Translation3d(-c);
  PointCloud moved;
  for (const auto& p : pts) moved.push_back(t * p);
  for (bool plane : {false, true}) {
    INFO((plane ? "point-to-plane" : "point-to-point"));
    IcpOptions o;
    o.max_iterations = 200;
    o.reject_floor_mm = m.spacing_mm[1];
    o.point_to_plane = plane;
    auto r = register_icp(moved, fc, o);
    const Eigen::Isometry3d e = r.transform * t;
    CHECK(r.converged);
    REQUIRE(angle_deg(e) < 0.01);
    REQUIRE(e.translation().norm() < 0.002);
  }
  // normals of a surface cloud are unit length
  for (size_t i = 0; i < fc.normals().size(); i += 97)
    REQUIRE(fc.normals()[i].norm() == Approx(1).epsilon(1e-9));
}

namespace {
struct Errors {
  double median_position = 0, median_max_angle = 0;
  int64_t within_goal = 0;  // volumes within one lateral voxel and 0.2°
  Eigen::MatrixXd predicted;
};
// per-volume accuracy of a saved zhang_woern model on the test split, against the labels
Errors test_errors(const std::string& dataset, const std::filesystem::path& model) {
  auto data = Dataset::open(dataset);
  auto m = make_method("zhang_woern");
  m->load(model.string());
  const auto& test = data->split("test");
  Errors e;
  e.predicted = m->predict(*data, test).poses;
  const Eigen::MatrixXd t = select_rows(data->poses(), test);
  std::vector<double> pos, ori;
  const double voxel = data->meta().spacing_mm[2];
  for (Eigen::Index i = 0; i < t.rows(); ++i) {
    pos.push_back((e.predicted.row(i).head<3>() - t.row(i).head<3>()).norm());
    ori.push_back((e.predicted.row(i).tail<3>() - t.row(i).tail<3>()).cwiseAbs().maxCoeff());
    e.within_goal += pos.back() < voxel && ori.back() < 0.2;
  }
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    const size_t n = v.size();
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
  };
  e.median_position = median(pos);
  e.median_max_angle = median(ori);
  // deterministic: a second predict gives the same numbers
  REQUIRE((m->predict(*data, test).poses - e.predicted).cwiseAbs().maxCoeff() == 0);
  return e;
}
}  // namespace

TEST_CASE("zhang_woern fits and predicts noise-free simulated volumes, failures counted",
          "[baseline]") {
  const std::string path = noise_free_dataset();
  auto dir = octb_test::scratch_dir("zw-noise-free");
  auto r = octbench("--threads 2 train --dataset " + path + " --method zhang_woern --out " +
                    (dir / "run").string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  auto j = nlohmann::json::parse(octb_test::read_file(dir / "run" / "metrics.json"));
  REQUIRE(j["status"] == "ok");
  REQUIRE(j["metrics"].contains("failures"));
  // a registration has no training curve to draw (report.html says so instead)
  CHECK_FALSE(std::filesystem::exists(dir / "run" / "curves.svg"));
  REQUIRE(j["summary"]["reference"] == "model of marker B");
  const auto& pred = j["prediction"];
  REQUIRE(pred["volumes"] == 40);
  REQUIRE(pred["failures"].get<int64_t>() == static_cast<int64_t>(pred["failed"].size()));
  REQUIRE(pred["failures"].get<int64_t>() <= 4);
  REQUIRE(j["summary"]["calibration_volumes"].get<int64_t>() >= 100);

  auto data = Dataset::open(path);
  const double voxel = data->meta().spacing_mm[2];
  const Errors e = test_errors(path, dir / "run" / "model");
  // metrics.json and predictions.csv carry the same per-volume errors
  const auto& pv = j["per_volume"];
  REQUIRE(pv["volumes"] == 40);
  REQUIRE(pv["median_position_error_um"].get<double>() > 0);
  REQUIRE(pv["median_position_error_um"].get<double>() < 500 * voxel);
  REQUIRE(pv["median_largest_angle_error_deg"].get<double>() < 0.15);
  const std::string csv = octb_test::read_file(dir / "run" / "predictions.csv");
  REQUIRE(std::count(csv.begin(), csv.end(), '\n') == 41);
  REQUIRE(csv.rfind("index,t_x_mm,", 0) == 0);
  REQUIRE(csv.find(",largest_angle_error_deg,failed\n") != std::string::npos);
  // the failed volumes are marked: as many 1s in the last column as failures
  // and every volume not marked failed is registered: the check against the
  // view turns the wrong fits of partial views into failures (measured: all 38
  // within 45 µm; before the check one was 2.1 mm off)
  int64_t marked = 0, ok = 0;
  for (const auto& f : octb_test::csv_rows(csv)) {
    REQUIRE(f.size() == 16);
    if (f.back() == "1") {
      ++marked;
      continue;
    }
    ++ok;
    INFO("volume " << f[0] << ": " << f[13] << " µm");
    REQUIRE(std::stod(f[13]) < 200);  // position_error_um
  }
  REQUIRE(marked == pred["failures"].get<int64_t>());
  REQUIRE(ok >= 36);
  REQUIRE(r.output.find("per volume   median position error") != std::string::npos);
  // The goal: one voxel and 0.2°. Measured: the median volume is 23.3 µm off
  // (0.15 lateral voxels), 0.089° in its largest angle; 29 of 40 within both.
  REQUIRE(e.median_position < 0.5 * voxel);
  REQUIRE(e.median_max_angle < 0.15);
  REQUIRE(e.within_goal >= 24);
  // far better than predicting the training mean
  const auto& test = data->split("test");
  const Eigen::MatrixXd t = select_rows(data->poses(), test);
  const Eigen::RowVectorXd mean = select_rows(data->poses(), data->split("train")).colwise().mean();
  double base = 0, ours = 0;
  for (Eigen::Index i = 0; i < t.rows(); ++i) {
    base += (t.row(i).head<3>() - mean.head<3>()).cwiseAbs().mean();
    ours += (t.row(i).head<3>() - e.predicted.row(i).head<3>()).cwiseAbs().mean();
  }
  REQUIRE(ours < 0.2 * base);
}

TEST_CASE("zhang_woern with a reference scan instead of the marker model", "[baseline]") {
  const std::string path = noise_free_dataset();
  auto dir = octb_test::scratch_dir("zw-noise-free-scan");
  auto r = octbench("--threads 2 train --dataset " + path +
                    " --method zhang_woern --method-param reference=scan --out " +
                    (dir / "run").string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  auto j = nlohmann::json::parse(octb_test::read_file(dir / "run" / "metrics.json"));
  REQUIRE(j["summary"]["reference"] == "scan");
  auto data = Dataset::open(path);
  const double voxel = data->meta().spacing_mm[2];
  const Errors e = test_errors(path, dir / "run" / "model");
  // Measured: 2.34 lateral voxels and 2.58° (largest angle) for the median volume:
  // a reference scan holds the in-plane pose only through its A-scan grid.
  REQUIRE(e.median_position < 2.5 * voxel);
  REQUIRE(e.median_max_angle < 4.5);
}

TEST_CASE("zhang_woern runs end to end on real needle volumes", "[baseline][real]") {
  const std::string src = octb_test::shared_dir() + "/data/oct-needle-laves2020/volumes";
  if (!std::filesystem::is_directory(src)) {
    WARN("the needle data is not at " + src);
    return;
  }
  auto dir = octb_test::scratch_dir("zw-needle");
  auto r = octbench("import npz " + src + " --limit 60 --size 64x64x64 --out " +
                    (dir / "needle.h5").string());
  REQUIRE(r.rc == 0);
  r = octbench("--threads 2 train --dataset " + (dir / "needle.h5").string() +
               " --method zhang_woern --label-max 1,1,0.6,6,6,8 --out " + (dir / "run").string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  auto j = nlohmann::json::parse(octb_test::read_file(dir / "run" / "metrics.json"));
  REQUIRE(j["status"] == "ok");
  REQUIRE(std::isfinite(j["metrics"]["nmse"].get<double>()));
  REQUIRE(j["metrics"]["failures"].get<int64_t>() >= 0);
  REQUIRE(j["prediction"]["volumes"].get<int64_t>() == j["metrics"]["n"].get<int64_t>());
  REQUIRE(j["summary"]["reference"] == "scan");  // auto: no model of a needle
  // asking for the model on a marker without one names the marker and the fix
  r = octbench(
      "--threads 2 train --dataset " + (dir / "needle.h5").string() +
      " --method zhang_woern --method-param reference=model --label-max 1,1,0.6,6,6,8 --out " +
      (dir / "run-model").string());
  REQUIRE(r.rc != 0);
  INFO(r.output);
  REQUIRE(r.output.find("needs a marker with a built-in model (A, B)") != std::string::npos);
  REQUIRE(r.output.find("use reference = \"scan\"") != std::string::npos);
}

TEST_CASE("suite cells for the baseline are validated", "[baseline][suites]") {
  auto dir = octb_test::scratch_dir("zw-suite");
  std::ofstream(dir / "s.toml") << std::string(
      "name = \"zw\"\n"
      "[datasets.b]\n"
      "simulate = { marker = \"B\", count = 20, split = [10, 0, 10], size = 32 }\n"
      "[[cells]]\n"
      "dataset = \"b\"\n"
      "method = \"zhang_woern\"\n"
      "architecture = \"inception\"\n"
      "method_params = { trim = 0.5 }\n");
  auto r = octbench("run " + (dir / "s.toml").string());
  REQUIRE(r.rc == 2);
  REQUIRE(r.output.find("s.toml:7:16: 'architecture' does not apply to method 'zhang_woern'") !=
          std::string::npos);
  REQUIRE(r.output.find("s.toml:8:") != std::string::npos);
  REQUIRE(r.output.find("unknown parameter 'trim'") != std::string::npos);
}
