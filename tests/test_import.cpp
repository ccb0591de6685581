#include <algorithm>
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "octbench/dataset.h"
#include "octbench/error.h"
#include "octbench/npz.h"
#include "test_util.h"

namespace fs = std::filesystem;
using namespace octb;

static std::string needle_dir() {
  return octb_test::shared_dir() + "/data/oct-needle-laves2020/volumes";
}

TEST_CASE("import npz reads real needle volumes", "[import]") {
  if (!fs::exists(needle_dir())) {
    WARN("needle data not found at " << needle_dir());
    return;
  }
  auto d = octb_test::scratch_dir("import-needle");
  auto r = octb_test::octbench("import npz " + needle_dir() + " --limit 10 --size 32x32x32 --out " +
                               (d / "n.h5").string());
  REQUIRE(r.rc == 0);
  auto ds = Dataset::open((d / "n.h5").string());
  CHECK(ds->size() == 10);
  CHECK(ds->meta().shape == std::array<int64_t, 3>{32, 32, 32});
  CHECK(ds->split("train").size() == 6);
  CHECK(ds->split("val").size() == 2);
  CHECK(ds->split("test").size() == 2);
  // The first file (sorted by name) is the zero pose.
  CHECK(ds->poses().row(0).norm() == 0.0);
  CHECK(ds->poses().rightCols(3).maxCoeff() <= 8.0);
  CHECK(ds->volume(0).max().item<int>() > 100);  // the needle is bright
  CHECK(ds->meta().source.at("crop_depth") == 8);
  // every volume's source file, in the sorted order of the directory
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(needle_dir()))
    if (e.path().extension() == ".npz") names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  names.resize(10);
  CHECK(ds->source_files() == names);

  SECTION("a run records the split and every volume's source file (files.csv, metrics.json)") {
    auto r2 = octb_test::octbench(
        "--threads 2 train --dataset " + (d / "n.h5").string() +
        " --representation vol --architecture inception --arch-param width=0.25 --split 3d "
        "--epochs 1 --out " +
        (d / "run").string());
    REQUIRE(r2.rc == 0);
    const auto text = octb_test::read_file(d / "run" / "files.csv");
    CHECK(text.rfind("index,split,source_file\n", 0) == 0);
    auto rows = octb_test::csv_rows(text);  // without the header
    REQUIRE(rows.size() == 10);
    std::map<std::string, size_t> per_split;
    for (size_t i = 0; i < rows.size(); ++i) {
      CHECK(rows[i][0] == std::to_string(i));
      CHECK(rows[i][2] == names[i]);
      ++per_split[rows[i][1]];
    }
    CHECK(per_split == std::map<std::string, size_t>{{"test", 2}, {"train", 6}, {"val", 2}});
    for (auto i : ds->split("test")) CHECK(rows[static_cast<size_t>(i)][1] == "test");
    auto m = nlohmann::json::parse(octb_test::read_file(d / "run" / "metrics.json"));
    const auto& rec = m.at("dataset");
    CHECK(rec.at("split") == nlohmann::json{{"train", 6}, {"val", 2}, {"test", 2}});
    CHECK(rec.at("source").at("split_seed") == 1);
    CHECK(rec.at("first_file") == names.front());
    CHECK(rec.at("files").at("file") == "files.csv");
    CHECK(rec.at("files").at("names_recorded") == true);
    CHECK(rec.at("content_hash").get<std::string>().size() == 16);
  }
}

TEST_CASE("malformed npz input is refused with the file named", "[import]") {
  auto d = octb_test::scratch_dir("import-bad");
  fs::create_directories(d / "in");
  std::ofstream(d / "in" / "x.npz") << "not a zip";
  auto r =
      octb_test::octbench("import npz " + (d / "in").string() + " --out " + (d / "o.h5").string());
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("x.npz': not a readable .npz archive"));
  CHECK_FALSE(fs::exists(d / "o.h5"));
  r = octb_test::octbench("import npz " + (d / "nothing").string() + " --out " +
                          (d / "o.h5").string());
  CHECK_THAT(r.output, Catch::Contains("is not a directory"));
}

TEST_CASE("the .npy header parser is strict", "[import]") {
  auto npy = [](const std::string& header, size_t data) {
    std::vector<uint8_t> b = {
        0x93, 'N', 'U', 'M', 'P', 'Y', 1, 0, static_cast<uint8_t>(header.size()), 0};
    // byte by byte: gcc 12's -Wstringop-overread misreads vector::insert from a string here
    for (const char c : header) b.push_back(static_cast<uint8_t>(c));
    b.resize(b.size() + data, 7);
    return b;
  };
  auto a = parse_npy(npy("{'descr': '|u1', 'fortran_order': False, 'shape': (2, 3), }", 6), "t");
  CHECK(a.shape == std::vector<int64_t>{2, 3});
  CHECK_THROWS_WITH(
      parse_npy(npy("{'descr': '|u1', 'fortran_order': False, 'shape': (2, 3), }", 5), "t"),
      "t: holds 5 data bytes, its header says 6");
  CHECK_THROWS_WITH(parse_npy(npy("{'descr': '|u1', 'shape': (2, 3), }", 6), "t"),
                    Catch::StartsWith("t: malformed .npy header"));
  std::vector<uint8_t> junk = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11};
  CHECK_THROWS_WITH(parse_npy(junk, "t"), "t: not a .npy array (bad magic)");
}

TEST_CASE("import npz takes pos as big-endian float64 and one number as a cubic --size",
          "[import]") {
  auto d = octb_test::scratch_dir("import-big-endian");
  fs::create_directories(d / "in");
  // numpy (Debian's python3-numpy, in /usr/bin/python3) writes '>f8' for a big-endian array; the
  // pose must read back the same
  auto py = octb_test::run(
      "/usr/bin/python3 -c \"import numpy as np; rng = np.random.default_rng(3)\n"
      "for i in range(3):\n"
      "  np.savez('" +
      (d / "in").string() +
      "/v%d.npz' % i, data=rng.integers(0, 255, (16, 16, 16), dtype=np.uint8), "
      "pos=(np.arange(6) + 0.25 * i).astype('>f8'))\"");
  INFO(py.output);
  REQUIRE(py.rc == 0);
  auto r = octb_test::octbench("import npz " + (d / "in").string() +
                               " --crop-depth 0 --size 16 --split 0.34,0.33,0.33 --out " +
                               (d / "n.h5").string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  auto ds = Dataset::open((d / "n.h5").string());
  CHECK(ds->meta().shape == std::array<int64_t, 3>{16, 16, 16});
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < 6; ++k) CHECK(ds->poses()(i, k) == k + 0.25 * i);
  // float32 is still refused, with what it is
  fs::remove_all(d / "in");
  fs::create_directories(d / "in");
  py = octb_test::run("/usr/bin/python3 -c \"import numpy as np; np.savez('" + (d / "in").string() +
                      "/v.npz', data=np.zeros((16, 16, 16), np.uint8), pos=np.zeros(6, "
                      "'<f4'))\"");
  REQUIRE(py.rc == 0);
  r = octb_test::octbench("import npz " + (d / "in").string() + " --crop-depth 0 --size 16 --out " +
                          (d / "f.h5").string());
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("'pos' must be 6 float64 values (little- or big-endian), "
                                       "is 6 values of <f4"));
  r = octb_test::octbench("import npz " + (d / "in").string() + " --size 16x0 --out " +
                          (d / "f.h5").string());
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("must be written XxYxZ or N (a cube)"));
}
