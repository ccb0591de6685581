// octbench track: relative transforms between predicted poses.
#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>
#include <random>

#include "octbench/pose.h"
#include "octbench/tracking.h"
#include "pose_util.h"
#include "test_util.h"

using namespace octb;
using octb_test::random_pose;

TEST_CASE("relative motion composes, inverts and round-trips", "[track]") {
  std::mt19937 g(7);
  for (int i = 0; i < 50; ++i) {
    const auto a = random_pose(g), b = random_pose(g), c = random_pose(g);
    const auto ab = relative_motion(a, b), ba = relative_motion(b, a), bc = relative_motion(b, c),
               ac = relative_motion(a, c);
    // T_ab · T_a = T_b
    REQUIRE((ab.matrix * pose_to_isometry(a).matrix() - pose_to_isometry(b).matrix())
                .cwiseAbs()
                .maxCoeff() < 1e-12);
    // round trip: T_ba · T_ab = I
    REQUIRE((ba.matrix * ab.matrix - Eigen::Matrix4d::Identity()).cwiseAbs().maxCoeff() < 1e-12);
    REQUIRE(std::abs(ab.angle_deg - ba.angle_deg) < 1e-9);
    // composition: T_ac = T_bc · T_ab
    REQUIRE((bc.matrix * ab.matrix - ac.matrix).cwiseAbs().maxCoeff() < 1e-12);
    // axis-angle reproduces the rotation block
    const Eigen::Matrix3d r =
        Eigen::AngleAxisd(ab.angle_deg * M_PI / 180, ab.axis).toRotationMatrix();
    REQUIRE((r - ab.matrix.block<3, 3>(0, 0)).cwiseAbs().maxCoeff() < 1e-9);
    REQUIRE((ab.translation_mm - ab.matrix.block<3, 1>(0, 3)).norm() == 0);
  }
  Eigen::Matrix<double, 6, 1> zero = Eigen::Matrix<double, 6, 1>::Zero(), z30 = zero;
  z30(5) = 30;
  z30(0) = 1.5;
  const auto m = relative_motion(zero, z30);
  REQUIRE(m.angle_deg == Approx(30));
  REQUIRE((m.axis - Eigen::Vector3d::UnitZ()).norm() < 1e-12);
  REQUIRE((m.translation_mm - Eigen::Vector3d(1.5, 0, 0)).norm() < 1e-12);
}

TEST_CASE("octbench track prints the relative transform of two volumes", "[track]") {
  const std::string data = octb_test::small_dataset("track-b32", 60, "40,0,20", 6);
  auto dir = octb_test::scratch_dir("track");
  auto r = octb_test::octbench("--threads 2 train --dataset " + data +
                               " --method zhang_woern --out " + (dir / "zw").string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  auto same = octb_test::octbench("track --json --model " + (dir / "zw").string() + " " + data +
                                  ":3 " + data + ":3");
  INFO(same.output);
  REQUIRE(same.rc == 0);
  auto j = nlohmann::json::parse(same.output);
  REQUIRE(j["angle_deg"].get<double>() < 1e-9);
  REQUIRE(std::abs(j["translation_mm"][0].get<double>()) < 1e-9);
  auto fwd =
      nlohmann::json::parse(octb_test::octbench("track --json --model " + (dir / "zw").string() +
                                                " " + data + ":3 " + data + ":7")
                                .output);
  auto back =
      nlohmann::json::parse(octb_test::octbench("track --json --model " + (dir / "zw").string() +
                                                " " + data + ":7 " + data + ":3")
                                .output);
  REQUIRE(fwd["angle_deg"].get<double>() == Approx(back["angle_deg"].get<double>()));
  // the reported matrix is T_to · T_from⁻¹ of the predicted poses
  Eigen::Matrix<double, 6, 1> pa, pb;
  for (int k = 0; k < 6; ++k) {
    pa(k) = fwd["from"]["pose"][k];
    pb(k) = fwd["to"]["pose"][k];
  }
  const auto m = relative_motion(pa, pb);
  for (int i = 0; i < 4; ++i)
    for (int k = 0; k < 4; ++k)
      REQUIRE(fwd["matrix"][i][k].get<double>() == Approx(m.matrix(i, k)).margin(1e-12));
  auto bad = octb_test::octbench("track --model " + (dir / "zw").string() + " " + data + ":x " +
                                 data + ":3");
  REQUIRE(bad.rc == 2);
  REQUIRE_THAT(bad.output, Catch::Contains("the volume index 'x' is not an integer"));
  auto range = octb_test::octbench("track --model " + (dir / "zw").string() + " " + data + ":999 " +
                                   data + ":3");
  REQUIRE(range.rc == 2);
  REQUIRE_THAT(range.output, Catch::Contains("volume index 999 outside [0, 60)"));
}
