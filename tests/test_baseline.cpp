// The classical baseline (method zhang_woern): pose conversions, the
// hexapod-to-OCT calibration, ICP, and end-to-end runs on simulated and real volumes.
#include <catch2/catch.hpp>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>

#include "octbench/dataset.h"
#include "octbench/evaluation.h"
#include "octbench/feature_registration.h"
#include "octbench/method.h"
#include "pose_util.h"
#include "test_util.h"

using namespace octb;
using octb_test::random_pose;
using octb_test::octbench;

namespace {


double angle_deg(const Eigen::Isometry3d& t) {
  return Eigen::AngleAxisd(t.linear()).angle() * 180 / M_PI;
}

std::string noise_free_dataset() {
  auto dir = std::filesystem::path(OCTB_TEST_BUILD_DIR) / "test-data";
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
  for (size_t i = 0; i < fc.normals().size(); i += 97) REQUIRE(fc.normals()[i].norm() == Approx(1).epsilon(1e-9));
}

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
  const auto& pred = j["prediction"];
  REQUIRE(pred["volumes"] == 40);
  REQUIRE(pred["failures"].get<int64_t>() == static_cast<int64_t>(pred["failed"].size()));
  REQUIRE(pred["failures"].get<int64_t>() <= 8);
  REQUIRE(j["summary"]["calibration_volumes"].get<int64_t>() >= 100);

  // per-volume accuracy against the labels, through the library
  auto data = Dataset::open(path);
  auto m = make_method("zhang_woern");
  m->load((dir / "run" / "model").string());
  const auto& test = data->split("test");
  Eigen::MatrixXd p = m->predict(*data, test), t = select_rows(data->poses(), test);
  std::vector<double> pos, ori;
  for (Eigen::Index i = 0; i < p.rows(); ++i) {
    pos.push_back((p.row(i).head<3>() - t.row(i).head<3>()).norm());
    ori.push_back((p.row(i).tail<3>() - t.row(i).tail<3>()).cwiseAbs().maxCoeff());
  }
  std::sort(pos.begin(), pos.end());
  std::sort(ori.begin(), ori.end());
  const double voxel = data->meta().spacing_mm[2];
  // Measured: the median volume is 2.0 lateral voxels off (316 µm at 64³), short of the
  // one-voxel goal; docs/baseline.md says why (weak in-plane constraints of a flat top face).
  REQUIRE(pos[pos.size() / 2] < 2.5 * voxel);
  REQUIRE(ori[ori.size() / 2] < 4.5);  // measured 3.6° (largest component), the goal is 0.2°
  // far better than predicting the training mean
  const Eigen::RowVectorXd mean = select_rows(data->poses(), data->split("train")).colwise().mean();
  double base = 0, ours = 0;
  for (Eigen::Index i = 0; i < p.rows(); ++i) {
    base += (t.row(i).head<3>() - mean.head<3>()).cwiseAbs().mean();
    ours += (t.row(i).head<3>() - p.row(i).head<3>()).cwiseAbs().mean();
  }
  REQUIRE(ours < 0.35 * base);
  // deterministic: a second predict gives the same numbers
  REQUIRE((m->predict(*data, test) - p).cwiseAbs().maxCoeff() == 0);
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
