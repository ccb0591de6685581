#include <omp.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>

#include "octbench/dataset.h"
#include "octbench/error.h"
#include "plugins/datasets/simulator/simulator.h"
#include "test_util.h"

using namespace octb;
namespace fs = std::filesystem;

static DatasetMeta small_meta() {
  DatasetMeta m;
  m.shape = {8, 4, 4};
  m.spacing_mm = {0.1, 0.1, 0.1};
  m.fov_mm = {0.8, 0.4, 0.4};
  m.marker = "B";
  return m;
}

static std::string write_small(const fs::path& p, bool overlap = false) {
  DatasetWriter w(p.string(), 4, small_meta());
  std::vector<uint8_t> v(8 * 4 * 4);
  for (int i = 0; i < 4; ++i) {
    std::fill(v.begin(), v.end(), static_cast<uint8_t>(10 * i));
    w.write_volume(i, v.data());
  }
  Eigen::MatrixXd poses = Eigen::MatrixXd::Random(4, 6);
  w.set_poses(poses);
  w.set_split("train", {0, 1});
  w.set_split("val", {2});
  w.set_split("test", overlap ? std::vector<int64_t>{2, 3} : std::vector<int64_t>{3});
  w.commit();
  return p.string();
}

TEST_CASE("dataset round trip", "[datasets]") {
  auto d = octb_test::scratch_dir("ds-roundtrip");
  auto ds = Dataset::open(write_small(d / "x.h5"));
  CHECK(ds->size() == 4);
  CHECK(ds->meta().shape == std::array<int64_t, 3>{8, 4, 4});
  CHECK(ds->volume(2).max().item<int>() == 20);
  CHECK(ds->split("train") == std::vector<int64_t>{0, 1});
  CHECK(ds->split("test") == std::vector<int64_t>{3});
  CHECK(ds->meta().marker == "B");
  CHECK_THROWS_WITH(ds->volume(4), Catch::Contains("volume index 4 outside [0, 4)"));
}

TEST_CASE("an unfinished writer leaves nothing under the target name", "[datasets]") {
  auto d = octb_test::scratch_dir("ds-interrupted");
  {
    DatasetWriter w((d / "x.h5").string(), 2, small_meta());
    std::vector<uint8_t> v(8 * 4 * 4, 1);
    w.write_volume(0, v.data());
    CHECK_THROWS_WITH(w.commit(), Catch::Contains("volume 1 was never written"));
  }
  CHECK_FALSE(fs::exists(d / "x.h5"));
  CHECK(fs::is_empty(d));
}

TEST_CASE("bad dataset files give clear errors naming the file", "[datasets]") {
  auto d = octb_test::scratch_dir("ds-bad");
  auto good = write_small(d / "good.h5");
  SECTION("missing") {
    CHECK_THROWS_WITH(Dataset::open((d / "nope.h5").string()),
                      Catch::Contains("nope.h5': no such file"));
  }
  SECTION("not HDF5") {
    std::ofstream(d / "text.h5") << "hello";
    CHECK_THROWS_WITH(Dataset::open((d / "text.h5").string()),
                      Catch::Contains("text.h5': not an HDF5 file"));
  }
  SECTION("truncated") {
    fs::copy_file(good, d / "trunc.h5");
    fs::resize_file(d / "trunc.h5", fs::file_size(good) / 2);
    CHECK_THROWS_AS(Dataset::open((d / "trunc.h5").string()), InputError);
  }
  SECTION("bit-flipped: every byte position either opens and reads or fails with InputError") {
    std::ifstream in(good, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), {});
    int errors = 0;
    for (size_t pos = 0; pos < bytes.size(); pos += std::max<size_t>(1, bytes.size() / 97)) {
      std::string b = bytes;
      b[pos] ^= 0x5A;
      auto p = d / "flip.h5";
      std::ofstream(p, std::ios::binary).write(b.data(), static_cast<std::streamsize>(b.size()));
      try {
        auto ds = Dataset::open(p.string());
        for (int64_t i = 0; i < ds->size(); ++i) ds->volume(i);
      } catch (const InputError& e) {
        ++errors;
        CHECK_THAT(e.what(), Catch::Contains("flip.h5"));
      }
    }
    CHECK(errors > 0);
  }
  SECTION("overlapping splits") {
    CHECK_THROWS_WITH(Dataset::open(write_small(d / "overlap.h5", true)),
                      Catch::Contains("index 2 is also in another split"));
  }
}

static SimulatorOptions quiet(const std::string& marker) {
  SimulatorOptions o(marker);
  o.speckle = false;
  o.seed = 7;
  return o;
}

TEST_CASE("simulator is deterministic by seed, whatever the thread count", "[simulator]") {
  SimulatorOptions o("B");
  o.seed = 11;
  Simulator s(o);
  std::vector<uint8_t> a, b, c;
  omp_set_num_threads(1);
  s.render(3, a);
  omp_set_num_threads(2);
  s.render(3, b);
  CHECK(a == b);
  SimulatorOptions o2 = o;
  o2.seed = 12;
  Simulator(o2).render(3, c);
  CHECK(a != c);
}

TEST_CASE("the marker's surface sits where the pose puts it (within one voxel)", "[simulator]") {
  for (const char* marker : {"A", "B"}) {
    auto o = quiet(marker);
    Simulator s(o);
    for (int64_t i = 0; i < 6; ++i) {
      std::vector<uint8_t> v;
      auto info = s.render(i, v);
      // a point on the top face above the marker centre
      const double top = std::string(marker) == "A" ? 1.65 : 1.7;
      Eigen::Vector3d p = s.marker_to_oct(info.rendered, {0, 0, top});
      const double dz = o.fov_mm[0] / 64, dy = o.fov_mm[1] / 64, dx = o.fov_mm[2] / 64;
      const int64_t ix = static_cast<int64_t>((p.x() + o.fov_mm[2] / 2) / dx);
      const int64_t iy = static_cast<int64_t>((p.y() + o.fov_mm[1] / 2) / dy);
      if (ix < 1 || ix > 62 || iy < 1 || iy > 62 || p.z() < 0.1 || p.z() > 2.5) continue;
      // the surface: the first voxel of the A-scan above half its maximum
      int peak = 0;
      for (int64_t z = 0; z < 64; ++z) peak = std::max<int>(peak, v[(z * 64 + iy) * 64 + ix]);
      int64_t best = 0;
      while (best < 63 && v[(best * 64 + iy) * 64 + ix] < peak / 2) ++best;
      INFO("marker " << marker << " volume " << i << " expected depth voxel " << p.z() / dz);
      CHECK(std::abs(best - static_cast<int64_t>(std::floor(p.z() / dz))) <=
            1);  // voxel index within one
    }
  }
}

TEST_CASE("marker A shows only its surface, marker B its inner structure", "[simulator]") {
  // Mean intensity from 0.2 mm to 0.8 mm below the top surface, through the marker centre.
  auto inside = [](const char* marker) {
    auto o = quiet(marker);
    o.t_xy_mm = 0.5;
    o.t_z_mm = 0.2;
    o.theta_deg = 3;
    Simulator s(o);
    double sum = 0;
    int n = 0;
    for (int64_t i = 0; i < 4; ++i) {
      std::vector<uint8_t> v;
      auto info = s.render(i, v);
      Eigen::Vector3d p = s.marker_to_oct(info.rendered, {0.0, 0.8, 1.55});
      const int64_t ix = static_cast<int64_t>((p.x() + 5) / (10.0 / 64)),
                    iy = static_cast<int64_t>((p.y() + 5) / (10.0 / 64));
      for (double z = p.z() + 0.2; z < p.z() + 0.8 && z < 2.6; z += 2.66 / 64) {
        sum += v[(static_cast<int64_t>(z / (2.66 / 64)) * 64 + iy) * 64 + ix];
        ++n;
      }
    }
    return sum / n;
  };
  const double a = inside("A"), b = inside("B");
  INFO("A inside " << a << ", B inside " << b);
  CHECK(a < 20);      // at the noise floor: POM attenuates within tens of µm
  CHECK(b > a + 40);  // resin: bulk scattering and cavity interfaces below the surface
}

TEST_CASE("label noise: rendered poses differ from labels by the hexapod's repeatability",
          "[simulator]") {
  SimulatorOptions o("A");
  Simulator s(o);
  std::vector<uint8_t> v;
  double max_t = 0, max_r = 0, sum2 = 0;
  const int n = 40;
  o.stored = {8, 8, 8};
  o.acquisition = {64, 16, 16};
  Simulator small(o);
  for (int i = 0; i < n; ++i) {
    auto info = small.render(i, v);
    auto dt = (info.rendered.t - info.commanded.t).cwiseAbs();
    auto dr = (info.rendered.theta_deg - info.commanded.theta_deg).cwiseAbs();
    max_t = std::max(max_t, dt.maxCoeff());
    max_r = std::max(max_r, dr.maxCoeff());
    sum2 += (info.rendered.t - info.commanded.t).squaredNorm();
  }
  CHECK(max_t <= 0.020);
  CHECK(max_r <= 0.01146);
  CHECK(max_t > 0.010);  // uniform on ±20 µm: the largest of 120 draws is near the bound
  CHECK(std::sqrt(sum2 / (3 * n)) == Approx(0.020 / std::sqrt(3.0)).epsilon(0.25));
}

TEST_CASE("occlusion sets: test objects appear nowhere in training", "[simulator]") {
  auto d = octb_test::scratch_dir("ds-occlusion");
  SimulatorOptions o("B");
  o.occlusion = true;
  o.stored = {16, 16, 16};
  o.acquisition = {128, 32, 32};
  simulate_dataset(o, 24, {16, 0, 8}, (d / "occ.h5").string());
  auto ds = Dataset::open((d / "occ.h5").string());
  const auto& names = ds->meta().object_names;
  const auto& obj = ds->objects();
  REQUIRE(obj.rows() == 24);
  auto is_test_type = [&](size_t k) {
    for (const auto& t : Simulator::test_object_types())
      if (t == names[k]) return true;
    return false;
  };
  int train_objects = 0, test_objects = 0;
  for (int64_t i = 0; i < 24; ++i)
    for (size_t k = 0; k < names.size(); ++k)
      if (obj(i, static_cast<Eigen::Index>(k))) {
        const bool in_test = i >= 16;
        CHECK(is_test_type(k) == in_test);
        (in_test ? test_objects : train_objects)++;
      }
  CHECK(train_objects >= 16);
  CHECK(test_objects >= 8);
}

TEST_CASE("simulate CLI writes a dataset and show writes a PNG", "[simulator][cli]") {
  auto d = octb_test::scratch_dir("cli-simulate");
  auto r = octb_test::octbench(
      "--threads 2 simulate --marker A --count 6 --split 4,1,1 --size 32x32x32 --out " +
      (d / "a.h5").string());
  REQUIRE(r.rc == 0);
  CHECK_THAT(r.output, Catch::Contains("acquisitions/s"));
  r = octb_test::octbench("show " + (d / "a.h5").string() + " --index 1 --out " +
                          (d / "a.png").string());
  REQUIRE(r.rc == 0);
  CHECK(fs::file_size(d / "a.png") > 100);
  r = octb_test::octbench("show " + (d / "a.h5").string() +
                          " --representation m3 --param size=32 --out " + (d / "m3.png").string());
  CHECK(r.rc == 0);
  r = octb_test::octbench("simulate --marker A --count 6 --split 4,1,2 --out " +
                          (d / "b.h5").string());
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("must be whole numbers summing to --count 6"));
  CHECK_FALSE(fs::exists(d / "b.h5"));

  // a smaller task: field of view, hexapod ranges and the rendered acquisition
  r = octb_test::octbench(
      "simulate --marker B --count 6 --split 4,1,1 --size 16x16x16 --acquisition 32x32x128 "
      "--lateral-fov 4 --t-xy 0.5 --t-z 0.2 --theta 3 --out " +
      (d / "c.h5").string());
  REQUIRE(r.rc == 0);
  const auto c = Dataset::open((d / "c.h5").string());
  CHECK(c->meta().fov_mm[1] == Approx(4.0));
  CHECK(c->meta().spacing_mm[2] == Approx(0.25));
  CHECK(c->poses().leftCols(2).cwiseAbs().maxCoeff() <= 0.5 + 0.021);
  CHECK(c->poses().col(2).cwiseAbs().maxCoeff() <= 0.2 + 0.021);
  CHECK(c->poses().rightCols(3).cwiseAbs().maxCoeff() <= 3 + 0.012);
  r = octb_test::octbench(
      "simulate --marker B --count 6 --size 32x32x32 --acquisition 48x48x128 "
      "--out " +
      (d / "e.h5").string());
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("stored size 32 must divide the acquisition size 48"));
  CHECK_FALSE(fs::exists(d / "e.h5"));
}

TEST_CASE("marker B's inner cavity shows as dark air between bright interfaces", "[simulator]") {
  auto o = quiet("B");
  o.t_xy_mm = 0.3;
  o.t_z_mm = 0.1;
  o.theta_deg = 2;
  Simulator s(o);
  const double dz = o.fov_mm[0] / 64;
  for (int64_t i = 0; i < 3; ++i) {
    std::vector<uint8_t> v;
    auto info = s.render(i, v);
    // the spherical cavity (centre (-0.6, 0.3, 1.15) mm, radius 0.35) along its vertical axis
    Eigen::Vector3d top = s.marker_to_oct(info.rendered, {-0.6, 0.3, 1.5});
    Eigen::Vector3d bottom = s.marker_to_oct(info.rendered, {-0.6, 0.3, 0.8});
    const int64_t ix = static_cast<int64_t>((top.x() + 5) / (10.0 / 64)),
                  iy = static_cast<int64_t>((top.y() + 5) / (10.0 / 64));
    auto at = [&](double z) {
      return static_cast<double>(v[(static_cast<int64_t>(z / dz) * 64 + iy) * 64 + ix]);
    };
    const double resin_above = (at(top.z() - 0.12) + at(top.z() - 0.08)) / 2;
    const double air_inside = (at(top.z() + 0.2) + at(top.z() + 0.3) + at(bottom.z() - 0.2)) / 3;
    INFO("volume " << i << ": resin above " << resin_above << ", cavity " << air_inside);
    CHECK(air_inside < 0.7 * resin_above);
  }
}
