// Files from other people (docs/security.md): each case here was accepted,
// crashed or read outside the named file before the readers were hardened.
#include <fmt/format.h>
#include <hdf5.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zip.h>
#include <zlib.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <functional>

#include "octbench/dataset.h"
#include "octbench/error.h"
#include "octbench/npz.h"
#include "octbench/results.h"
#include "octbench/safe_path.h"
#include "octbench/utf8.h"
#include "test_util.h"

using namespace octb;
namespace fs = std::filesystem;
using octb_test::octbench;

namespace {

// ---- hand-made HDF5 datasets -------------------------------------------------

enum class VolumeStorage {
  plain,
  external,
  virtual_map,
  external_link,
  never_written,
  nbit_filter,
  huge_volume,
  compact
};

// other.h5 beside `p`, holding one uint8 dataset `name` of `space`: the far
// end of a virtual dataset or an external link.
fs::path write_other_file(const fs::path& p, const char* name, hid_t space,
                          const std::vector<uint8_t>& data) {
  const fs::path other = p.parent_path() / "other.h5";
  hid_t of = H5Fcreate(other.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  hid_t od = H5Dcreate2(of, name, H5T_STD_U8LE, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  H5Dwrite(od, H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data());
  H5Dclose(od);
  H5Fclose(of);
  return other;
}

void put_attr_string(hid_t obj, const char* name, const std::string& v, bool variable = false) {
  hid_t t = H5Tcopy(H5T_C_S1);
  H5Tset_size(t, variable ? H5T_VARIABLE : v.size());
  hid_t s = H5Screate(H5S_SCALAR);
  hid_t a = H5Acreate2(obj, name, t, s, H5P_DEFAULT, H5P_DEFAULT);
  const char* p = v.c_str();
  H5Awrite(a, t, variable ? static_cast<const void*>(&p) : static_cast<const void*>(v.data()));
  H5Aclose(a);
  H5Sclose(s);
  H5Tclose(t);
}

void put_attr_doubles(hid_t obj, const char* name, std::vector<double> v) {
  hsize_t n = v.size();
  hid_t s = H5Screate_simple(1, &n, nullptr);
  hid_t a = H5Acreate2(obj, name, H5T_IEEE_F64LE, s, H5P_DEFAULT, H5P_DEFAULT);
  H5Awrite(a, H5T_NATIVE_DOUBLE, v.data());
  H5Aclose(a);
  H5Sclose(s);
}

// An octbench-shaped file (schema 2, 4 volumes of 8x4x4 unless `huge_volume`)
// whose /volumes is stored as `how` says.
std::string hostile_h5(const fs::path& p, VolumeStorage how, const std::string& marker = "B",
                       hsize_t n = 4, bool variable_strings = false) {
  hid_t f = H5Fcreate(p.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  hid_t root = H5Gopen2(f, "/", H5P_DEFAULT);
  int64_t schema = 2;
  hid_t ss = H5Screate(H5S_SCALAR);
  hid_t sa = H5Acreate2(root, "schema_version", H5T_STD_I64LE, ss, H5P_DEFAULT, H5P_DEFAULT);
  H5Awrite(sa, H5T_NATIVE_INT64, &schema);
  H5Aclose(sa);
  H5Sclose(ss);
  put_attr_doubles(root, "spacing_mm", {0.1, 0.1, 0.1});
  put_attr_doubles(root, "fov_mm", {0.8, 0.4, 0.4});
  put_attr_string(root, "marker", marker, variable_strings);
  put_attr_string(root, "source", "{}", variable_strings);
  hsize_t dims[4] = {n, 8, 4, 4};
  if (how == VolumeStorage::huge_volume) {
    dims[0] = 3;
    dims[1] = 1024;
    dims[2] = 2048;
    dims[3] = 2048;
  }
  hid_t space = H5Screate_simple(4, dims, nullptr);
  hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
  std::vector<uint8_t> data(static_cast<size_t>(n * 8 * 4 * 4), 7);
  const fs::path outside = p.parent_path() / "outside.bin";
  if (how == VolumeStorage::external || how == VolumeStorage::virtual_map ||
      how == VolumeStorage::external_link) {
    std::ofstream(outside, std::ios::binary)
        << std::string(data.size(), 'S');  // "someone else's file"
  }
  if (how == VolumeStorage::external) H5Pset_external(dcpl, outside.c_str(), 0, H5F_UNLIMITED);
  if (how == VolumeStorage::compact) H5Pset_layout(dcpl, H5D_COMPACT);
  if (how == VolumeStorage::never_written || how == VolumeStorage::nbit_filter ||
      how == VolumeStorage::huge_volume) {
    hsize_t chunk[4] = {1, dims[1], dims[2], dims[3]};
    H5Pset_chunk(dcpl, 4, chunk);
    if (how == VolumeStorage::nbit_filter) H5Pset_nbit(dcpl);
  }
  if (how == VolumeStorage::virtual_map) {
    // /volumes maps onto dataset /src of another file
    const fs::path other = write_other_file(p, "src", space, data);
    hid_t src = H5Screate_simple(4, dims, nullptr);
    H5Pset_virtual(dcpl, space, other.c_str(), "src", src);
    H5Sclose(src);
  }
  if (how == VolumeStorage::external_link) {
    const fs::path other = write_other_file(p, "volumes", space, data);
    H5Lcreate_external(other.c_str(), "volumes", f, "volumes", H5P_DEFAULT, H5P_DEFAULT);
  } else {
    hid_t d = H5Dcreate2(f, "volumes", H5T_STD_U8LE, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
    if (how != VolumeStorage::never_written && how != VolumeStorage::virtual_map &&
        how != VolumeStorage::huge_volume)
      H5Dwrite(d, H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data());
    H5Dclose(d);
  }
  H5Pclose(dcpl);
  H5Sclose(space);
  hsize_t pd[2] = {dims[0], 6};
  hid_t ps = H5Screate_simple(2, pd, nullptr);
  hid_t pds = H5Dcreate2(f, "poses", H5T_IEEE_F64LE, ps, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  std::vector<double> poses(static_cast<size_t>(dims[0] * 6), 0.5);
  if (how != VolumeStorage::never_written)
    H5Dwrite(pds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, poses.data());
  H5Dclose(pds);
  H5Sclose(ps);
  hid_t g = H5Gcreate2(f, "splits", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  H5Gclose(g);
  for (const char* name : {"splits/train", "splits/test"}) {
    std::vector<int64_t> idx =
        std::string(name) == "splits/train" ? std::vector<int64_t>{0, 1} : std::vector<int64_t>{2};
    hsize_t k = idx.size();
    hid_t s = H5Screate_simple(1, &k, nullptr);
    hid_t d = H5Dcreate2(f, name, H5T_STD_I64LE, s, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    H5Dwrite(d, H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, idx.data());
    H5Dclose(d);
    H5Sclose(s);
  }
  {
    std::vector<uint32_t> crc(
        static_cast<size_t>(dims[0]),
        static_cast<uint32_t>(crc32(0, reinterpret_cast<const Bytef*>(data.data()), 8 * 4 * 4)));
    hsize_t k = crc.size();
    hid_t s = H5Screate_simple(1, &k, nullptr);
    hid_t d =
        H5Dcreate2(f, "volume_crc32", H5T_STD_U32LE, s, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    if (how != VolumeStorage::never_written)
      H5Dwrite(d, H5T_NATIVE_UINT32, H5S_ALL, H5S_ALL, H5P_DEFAULT, crc.data());
    H5Dclose(d);
    H5Sclose(s);
  }
  H5Gclose(root);
  H5Fclose(f);
  return p.string();
}

std::string open_error(const std::string& path) {
  try {
    auto d = Dataset::open(path);
    for (int64_t i = 0; i < d->size(); ++i) d->volume(i);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

// ---- hand-made .npz archives --------------------------------------------------

std::string npy(const std::string& descr, const std::string& shape, const std::string& data,
                size_t pad = 0) {
  std::string h = "{'descr': '" + descr + "', 'fortran_order': False, 'shape': " + shape + ", }" +
                  std::string(pad, ' ');
  while ((10 + h.size() + 1) % 64) h += ' ';
  h += '\n';
  std::string out("\x93NUMPY\x01\x00", 8);
  out += static_cast<char>(h.size() & 0xff);
  out += static_cast<char>((h.size() >> 8) & 0xff);
  return out + h + data;
}

// data.npy (and pos.npy) in a zip; `store` keeps data.npy uncompressed.
void write_npz(const fs::path& p, const std::string& data_npy, bool store = false) {
  int err = 0;
  zip_t* z = zip_open(p.c_str(), ZIP_CREATE | ZIP_TRUNCATE, &err);
  REQUIRE(z);
  std::string pos(6 * sizeof(double), '\0');
  for (int k = 0; k < 6; ++k) {
    double v = 0.1 * k;
    std::memcpy(pos.data() + k * sizeof(double), &v, sizeof v);
  }
  static std::vector<std::string> keep;  // libzip reads the buffers at close
  keep.push_back(data_npy);
  keep.push_back(npy("<f8", "(6,)", pos));
  zip_source_t* s1 =
      zip_source_buffer(z, keep[keep.size() - 2].data(), keep[keep.size() - 2].size(), 0);
  const zip_int64_t i1 = zip_file_add(z, "data.npy", s1, ZIP_FL_OVERWRITE);
  if (store) zip_set_file_compression(z, static_cast<zip_uint64_t>(i1), ZIP_CM_STORE, 0);
  zip_source_t* s2 = zip_source_buffer(z, keep.back().data(), keep.back().size(), 0);
  zip_file_add(z, "pos.npy", s2, ZIP_FL_OVERWRITE);
  REQUIRE(zip_close(z) == 0);
}

std::string volume_bytes(size_t n, uint8_t seed) {
  std::string v(n, '\0');
  for (size_t i = 0; i < n; ++i) v[i] = static_cast<char>((i * 37 + seed) % 251);
  return v;
}

// A folder of .npz files that imports (16 x 8 x 8 volumes).
fs::path npz_folder(const std::string& name, int files = 6) {
  auto d = octb_test::scratch_dir(name);
  fs::create_directories(d / "in");
  for (int i = 0; i < files; ++i)
    write_npz(d / "in" / fmt::format("{:03d}.npz", i),
              npy("|u1", "(16, 8, 8)", volume_bytes(16 * 8 * 8, static_cast<uint8_t>(i))));
  return d;
}

// A valid two-volume 8^3 dataset (train {0}, test {1}), with source file names if given.
void write_two_volumes(const std::string& path, const std::vector<std::string>& source_files = {}) {
  DatasetMeta m;
  m.shape = {8, 8, 8};
  m.spacing_mm = {0.1, 0.1, 0.1};
  m.fov_mm = {0.8, 0.8, 0.8};
  m.marker = "B";
  DatasetWriter w(path, 2, m);
  auto v = volume_bytes(512, 3);
  w.write_volume(0, reinterpret_cast<const uint8_t*>(v.data()));
  w.write_volume(1, reinterpret_cast<const uint8_t*>(v.data()));
  w.set_poses(Eigen::MatrixXd::Zero(2, 6));
  w.set_split("train", {0});
  w.set_split("test", {1});
  if (!source_files.empty()) w.set_source_files(source_files);
  w.commit();
}

std::vector<std::string> files_under(const fs::path& d) {
  std::vector<std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(d))
    out.push_back(e.path().lexically_relative(d).string());
  std::sort(out.begin(), out.end());
  return out;
}

bool has_partial(const fs::path& d) {
  for (const auto& f : files_under(d))
    if (f.find(".partial") != std::string::npos) return true;
  return false;
}

}  // namespace

// ---- HDF5 ----------------------------------------------------------------------

TEST_CASE("hostile HDF5: external raw storage is refused, not read", "[security]") {
  auto d = octb_test::scratch_dir("hostile-h5-external");
  auto f = hostile_h5(d / "x.h5", VolumeStorage::external);
  CHECK_THAT(open_error(f), Catch::Contains("external file") && Catch::Contains("'/volumes'") &&
                                Catch::Contains("x.h5"));
  auto r = octbench("show " + f + " --out " + (d / "x.png").string());
  CHECK(r.rc == 2);
  CHECK_FALSE(fs::exists(d / "x.png"));
}

TEST_CASE("hostile HDF5: a virtual dataset and an external link are refused", "[security]") {
  auto d = octb_test::scratch_dir("hostile-h5-virtual");
  CHECK_THAT(open_error(hostile_h5(d / "v.h5", VolumeStorage::virtual_map)),
             Catch::Contains("virtual dataset"));
  CHECK_THAT(open_error(hostile_h5(d / "l.h5", VolumeStorage::external_link)),
             Catch::Contains("external link"));
}

TEST_CASE("hostile HDF5: the compact layout is refused (libhdf5 overflows on a damaged one)",
          "[security]") {
  auto d = octb_test::scratch_dir("hostile-h5-compact");
  CHECK_THAT(open_error(hostile_h5(d / "c.h5", VolumeStorage::compact)),
             Catch::Contains("'/volumes' uses the compact storage layout"));
}

TEST_CASE("hostile HDF5: filters other than the writer's are refused", "[security]") {
  auto d = octb_test::scratch_dir("hostile-h5-filter");
  CHECK_THAT(open_error(hostile_h5(d / "n.h5", VolumeStorage::nbit_filter)),
             Catch::Contains("uses HDF5 filter"));
}

TEST_CASE("hostile HDF5: chunks never written are not read as zeros", "[security]") {
  auto d = octb_test::scratch_dir("hostile-h5-unwritten");
  const auto f = hostile_h5(d / "u.h5", VolumeStorage::never_written, "test", 250000);
  CHECK(fs::file_size(f) < 64 * 1024);
  CHECK_THAT(open_error(f), Catch::Contains("stores 0 of its 250000 chunks"));
}

TEST_CASE("hostile HDF5: a volume too large to allocate is refused at open", "[security]") {
  auto d = octb_test::scratch_dir("hostile-h5-huge");
  const auto f = hostile_h5(d / "h.h5", VolumeStorage::huge_volume);
  CHECK_THAT(open_error(f), Catch::Contains("1024 MiB a single volume may take"));
}

TEST_CASE("hostile HDF5: variable-length strings (HDF5's global heap) are refused", "[security]") {
  auto d = octb_test::scratch_dir("hostile-h5-vlen");
  CHECK(open_error(hostile_h5(d / "ok.h5", VolumeStorage::plain)).empty());
  CHECK_THAT(open_error(hostile_h5(d / "v.h5", VolumeStorage::plain, "test", 4, true)),
             Catch::Contains("attribute 'marker' is a variable-length string"));
}

TEST_CASE("a dataset naming a marker octbench does not know is refused", "[security]") {
  auto d = octb_test::scratch_dir("hostile-h5-marker");
  CHECK(open_error(hostile_h5(d / "needle.h5", VolumeStorage::plain, "needle")).empty());
  CHECK_THAT(open_error(hostile_h5(d / "q.h5", VolumeStorage::plain, "Q")),
             Catch::Contains("q.h5") && Catch::Contains("attribute 'marker' is 'Q', not a marker "
                                                        "octbench knows (A, B, needle)"));
  octb::DatasetMeta m;
  m.shape = {4, 4, 4};
  m.marker = "test";
  CHECK_THROWS_WITH(octb::DatasetWriter((d / "w.h5").string(), 2, m),
                    Catch::Contains("marker 'test' is not one octbench knows (A, B, needle)"));
  CHECK_FALSE(fs::exists(d / "w.h5"));
}

TEST_CASE("hostile HDF5: invalid UTF-8 in an attribute is refused on read", "[security]") {
  auto d = octb_test::scratch_dir("hostile-h5-utf8");
  const auto f = hostile_h5(d / "b.h5", VolumeStorage::plain, std::string("needle\xff\xfe", 8));
  CHECK_THAT(open_error(f), Catch::Contains("attribute 'marker' is not valid UTF-8"));
  CHECK(is_valid_utf8("θ_x µm"));
  CHECK_FALSE(is_valid_utf8("\xc0\xaf"));      // overlong '/'
  CHECK_FALSE(is_valid_utf8("\xed\xa0\x80"));  // surrogate
  CHECK_FALSE(is_valid_utf8("\xe2\x82"));      // truncated
}

TEST_CASE("a change to a stored volume that Fletcher-32 cannot see fails the volume's CRC-32",
          "[security]") {
  auto d = octb_test::scratch_dir("hostile-h5-fletcher");
  const auto path = (d / "x.h5").string();
  write_two_volumes(path);
  REQUIRE(open_error(path).empty());
  // Rewrite chunk 0 as stored: inflate, change bytes 1, 3, 5 by +1, -2, +1 (three
  // consecutive 16-bit words by +d, -2d, +d: both Fletcher sums unchanged), deflate,
  // keep the stored Fletcher-32.
  hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  hid_t ds = H5Dopen2(f, "volumes", H5P_DEFAULT);
  hsize_t off[4] = {0, 0, 0, 0}, stored = 0;
  REQUIRE(H5Dget_chunk_storage_size(ds, off, &stored) >= 0);
  std::vector<uint8_t> chunk(stored), raw(512 + 4);
  uint32_t mask = 0;
  REQUIRE(H5Dread_chunk(ds, H5P_DEFAULT, off, &mask, chunk.data()) >= 0);
  uLongf rawlen = raw.size();
  REQUIRE(uncompress(raw.data(), &rawlen, chunk.data(), chunk.size()) == Z_OK);
  REQUIRE(rawlen == 516);
  raw[1] += 1;
  raw[3] -= 2;
  raw[5] += 1;
  std::vector<uint8_t> re(compressBound(516));
  uLongf relen = re.size();
  REQUIRE(compress2(re.data(), &relen, raw.data(), 516, 4) == Z_OK);
  REQUIRE(H5Dwrite_chunk(ds, H5P_DEFAULT, mask, off, relen, re.data()) >= 0);
  H5Dclose(ds);
  H5Fclose(f);
  // HDF5's own pipeline accepts the changed chunk ...
  {
    hid_t f2 = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
    hid_t d2 = H5Dopen2(f2, "volumes", H5P_DEFAULT);
    std::vector<uint8_t> all(1024);
    CHECK(H5Dread(d2, H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, all.data()) >= 0);
    H5Dclose(d2);
    H5Fclose(f2);
  }
  // ... octbench does not
  auto ds2 = Dataset::open(path);
  CHECK_NOTHROW(ds2->volume(1));
  CHECK_THROWS_WITH(ds2->volume(0), Catch::Contains("volume 0 fails its CRC-32"));
}

TEST_CASE("hostile HDF5: /source_files of the wrong kind or count is refused", "[security]") {
  auto d = octb_test::scratch_dir("hostile-h5-source-files");
  auto make = [&](const std::string& name) {
    const auto path = (d / name).string();
    write_two_volumes(path, {"a.npz", "b.npz"});
    return path;
  };
  const auto good = make("good.h5");
  REQUIRE(open_error(good).empty());
  CHECK(Dataset::open(good)->source_files() == std::vector<std::string>{"a.npz", "b.npz"});
  // replace /source_files by `n` strings of type `t` holding `bytes`
  auto replace = [&](const std::string& name, hid_t t, hsize_t n, const void* bytes) {
    const auto path = make(name);
    hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    REQUIRE(H5Ldelete(f, "source_files", H5P_DEFAULT) >= 0);
    hid_t s = H5Screate_simple(1, &n, nullptr);
    hid_t ds = H5Dcreate2(f, "source_files", t, s, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    REQUIRE(H5Dwrite(ds, t, H5S_ALL, H5S_ALL, H5P_DEFAULT, bytes) >= 0);
    H5Dclose(ds);
    H5Sclose(s);
    H5Fclose(f);
    return open_error(path);
  };
  hid_t fixed = H5Tcopy(H5T_C_S1);
  H5Tset_size(fixed, 4);
  CHECK_THAT(replace("three.h5", fixed, 3, "aaaabbbbcccc"),
             Catch::Contains("'/source_files' must hold one name per volume (2)"));
  CHECK_THAT(replace("empty.h5", fixed, 2, "aaaa\0\0\0\0"),
             Catch::Contains("'/source_files' entry 1 is empty or not valid UTF-8"));
  CHECK_THAT(replace("utf8.h5", fixed, 2, "aaaa\xff\xfe\0\0"),
             Catch::Contains("'/source_files' entry 1 is empty or not valid UTF-8"));
  hid_t vlen = H5Tcopy(H5T_C_S1);
  H5Tset_size(vlen, H5T_VARIABLE);
  const char* names[2] = {"a.npz", "b.npz"};
  CHECK_THAT(replace("vlen.h5", vlen, 2, names),
             Catch::Contains("'/source_files' must hold fixed-length strings"));
  hid_t big = H5Tcopy(H5T_C_S1);
  H5Tset_size(big, 5000);
  std::string huge(10000, 'x');
  CHECK_THAT(replace("long.h5", big, 2, huge.data()),
             Catch::Contains("'/source_files' names of 5000 bytes: must be 1 to 1024"));
  H5Tclose(fixed);
  H5Tclose(vlen);
  H5Tclose(big);
}

// ---- .npz --------------------------------------------------------------------------

TEST_CASE("an .npy header padded with 40,000 spaces is parsed without deep recursion",
          "[security]") {
  const std::string a = npy("|u1", "(4, 2, 2)", std::string(16, '\x05'), 40000);
  NpyArray out;
  std::vector<uint8_t> buf(a.begin(), a.end());
  auto parsed = parse_npy(buf, "padded");
  CHECK(parsed.shape == std::vector<int64_t>{4, 2, 2});
  CHECK(parsed.bytes.size() == 16);
  auto d = npz_folder("hostile-npz-padded", 5);
  write_npz(d / "in" / "zz.npz", npy("|u1", "(16, 8, 8)", volume_bytes(1024, 9), 40000));
  auto r = octbench("import npz " + (d / "in").string() + " --out " + (d / "x.h5").string() +
                    " --size 8x8x8 --crop-depth 0");
  CHECK(r.rc == 0);
  CHECK(r.output.find("Segmentation") == std::string::npos);
}

TEST_CASE("malformed .npy headers are refused with the file named", "[security]") {
  auto bad = [](const std::string& header) {
    std::string h = header;
    std::string out("\x93NUMPY\x01\x00", 8);
    out += static_cast<char>(h.size() & 0xff);
    out += static_cast<char>((h.size() >> 8) & 0xff);
    out += h;
    std::vector<uint8_t> buf(out.begin(), out.end());
    try {
      parse_npy(buf, "f.npz array 'data'");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  CHECK_THAT(bad("{'descr': '|u1', 'fortran_order': False, 'shape': (2,), 'x': 1}"),
             Catch::Contains("unexpected or repeated key 'x'"));
  CHECK_THAT(bad("{'descr': '|u1', 'fortran_order': Maybe, 'shape': (2,), }"),
             Catch::Contains("expected True or False"));
  CHECK_THAT(bad("{'descr': '|u1', 'fortran_order': False, 'shape': (2,"),
             Catch::Contains("f.npz array 'data'"));
  CHECK_THAT(bad("{'descr': '|u1', 'fortran_order': False, 'shape': (99999999999,), }"),
             Catch::Contains("implausible"));
  CHECK_THAT(bad("{'descr': 'O', 'fortran_order': False, 'shape': (2,), }"),
             Catch::Contains("unsupported dtype"));
}

TEST_CASE("a bit flip in an .npz member fails its CRC-32", "[security]") {
  auto d = npz_folder("hostile-npz-crc", 5);
  const auto f = d / "in" / "zz.npz";
  write_npz(f, npy("|u1", "(16, 8, 8)", volume_bytes(1024, 11)),
            true);  // stored: inflate cannot notice
  std::string bytes = octb_test::read_file(f);
  const auto at = bytes.find(volume_bytes(1024, 11).substr(0, 64));
  REQUIRE(at != std::string::npos);
  bytes[at + 500] ^= 0x10;
  std::ofstream(f, std::ios::binary | std::ios::trunc) << bytes;
  CHECK_THROWS_WITH(read_npz(f.string(), {"data", "pos"}),
                    Catch::Contains("CRC") && Catch::Contains("zz.npz"));
  auto r = octbench("import npz " + (d / "in").string() + " --out " + (d / "x.h5").string() +
                    " --size 8x8x8 --crop-depth 0");
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("zz.npz"));
  CHECK_FALSE(fs::exists(d / "x.h5"));
  CHECK_FALSE(has_partial(d));
}

TEST_CASE("an .npz bomb is refused from its header, before it is inflated", "[security]") {
  auto d = npz_folder("hostile-npz-bomb", 0);
  // 640 MiB of zeros compress to under 1 MiB: the header declares them honestly.
  write_npz(d / "in" / "bomb.npz",
            npy("|u1", "(640, 1024, 1024)", std::string(size_t{640} << 20, '\0')));
  CHECK(fs::file_size(d / "in" / "bomb.npz") < (size_t{4} << 20));
  auto r = octb_test::run("/usr/bin/time -f 'peak-kib %M' env -u OCTBENCH_PLUGIN_PATH " +
                          std::string(OCTB_BINARY) + " import npz " + (d / "in").string() +
                          " --out " + (d / "x.h5").string() + " --size 8x8x8");
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("larger than 512 MiB") && Catch::Contains("bomb.npz"));
  const auto k = r.output.find("peak-kib ");
  REQUIRE(k != std::string::npos);
  CHECK(std::stol(r.output.substr(k + 9)) <
        1024 * 1024);  // well under the 640 MiB it would inflate to
}

// ---- suites ------------------------------------------------------------------------

TEST_CASE("suite names and dataset keys cannot leave results/", "[security]") {
  auto d = octb_test::scratch_dir("hostile-suite-paths");
  const auto probe = d / "escaped";
  auto suite =
      [&](const std::string& name, const std::string& key) {
        std::ofstream(d / "s.toml")
            << "name = \"" << name << "\"\n[datasets.\"" << key
            << "\"]\nsimulate = {marker = \"B\", split = [8, 2, 4], size = 32}\n"
               "[[cells]]\ndataset = \""
            << key << "\"\narchitecture = \"resnet_a\"\n";
        return octbench("run " + (d / "s.toml").string() + " --scale smoke --out " +
                        (d / "out").string());
      };
  auto r = suite(probe.string(), "b");
  CHECK(r.rc == 2);
  CHECK_THAT(r.output,
             Catch::Contains("s.toml:1:8: suite name") && Catch::Contains("not a plain name"));
  r = suite("ok", "../../escaped");
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("s.toml:2:11: dataset key '../../escaped'"));
  CHECK_FALSE(fs::exists(probe));
  CHECK_FALSE(fs::exists(d / "out"));
  CHECK(is_identifier("markerB-lite_2"));
  CHECK_FALSE(is_identifier(".."));
  CHECK_FALSE(is_identifier("a/b"));
  CHECK_THROWS_WITH(join_inside("/r/cells", "../x", "cell name"),
                    Catch::Contains("leaves '/r/cells'"));
  CHECK_THROWS_WITH(join_inside("/r/cells", "/etc", "cell name"), Catch::Contains("absolute"));
  CHECK(join_inside("/r/cells", "a-b", "cell name") == fs::path("/r/cells/a-b"));
}

TEST_CASE("NaN and out-of-range numbers in training settings and scales are refused",
          "[security]") {
  auto d = octb_test::scratch_dir("hostile-suite-nan");
  auto check =
      [&](const std::string& extra, const std::string& expect) {
        std::ofstream(d / "s.toml")
            << extra
            << "\n[datasets.b]\nsimulate = {marker = \"B\", split = [8, 2, 4], size = 32}\n"
               "[[cells]]\ndataset = \"b\"\n";
        auto r = octbench("run " + (d / "s.toml").string() + " --scale tiny --out " +
                          (d / "out").string());
        CHECK(r.rc == 2);
        CHECK_THAT(r.output, Catch::Contains(expect));
      };
  check("[training]\nepochs = nan\n[scales.tiny]\ncount = 14",
        "s.toml:2:10: 'training.epochs' = nan is out of range");
  check("[training]\nbatch = nan\n[scales.tiny]\ncount = 14",
        "'training.batch' = nan is out of range");
  check("[scales.tiny]\ncount = -5", "'scales.tiny.count' must be an integer in [1");
  check("[scales.tiny]\nwidth = nan", "'scales.tiny.width' must be a number in (0, 8]");
  check("[scales.tiny]\nepochs = 2.5", "'scales.tiny.epochs' must be an integer");
}

TEST_CASE("a scale that leaves the training split empty is refused before any work", "[security]") {
  auto d = octb_test::scratch_dir("hostile-suite-empty-train");
  std::ofstream(d / "s.toml")
      << "[datasets.b]\nsimulate = {marker = \"B\", split = [4, 0, 296], size = 32}\n"
         "[[cells]]\ndataset = \"b\"\n";
  auto r =
      octbench("run " + (d / "s.toml").string() + " --scale smoke --out " + (d / "out").string());
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("s.toml:2:35") && Catch::Contains("leaves 0 training"));
  CHECK_FALSE(fs::exists(d / "out"));
}

TEST_CASE("an empty training split fails its cell with a clear error and keeps the other cells",
          "[security]") {
  auto d = octb_test::scratch_dir("hostile-empty-train");
  auto r = octbench(
      "--threads 2 simulate --marker B --size 32x32x32 --count 20 --split 0,4,16 --seed 3 --out " +
      (d / "empty.h5").string());
  REQUIRE(r.rc == 0);
  r = octbench("--threads 2 train --dataset " + (d / "empty.h5").string() + " --out " +
               (d / "t").string() + " --architecture resnet_a --epochs 1");
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("empty training split"));
  const auto good = octb_test::small_dataset("b32-hostile", 24, "16,4,4");
  std::ofstream(d / "s.toml")
      << "[datasets.empty]\nfile = \"" << (d / "empty.h5").string()
      << "\"\n[datasets.good]\nfile = \"" << good
      << "\"\n[[cells]]\ndataset = [\"empty\", \"good\"]\narchitecture = \"resnet_a\"\n"
         "architecture_params = {width = 0.25}\ntraining = {epochs = 1}\n";
  r = octbench("--threads 2 run " + (d / "s.toml").string() + " --out " + (d / "run").string());
  CHECK(r.rc == 1);
  CHECK_THAT(r.output, Catch::Contains("empty training split"));
  auto run = nlohmann::json::parse(octb_test::read_file(d / "run" / "run.json"));
  REQUIRE(run["cells"].size() == 2);
  CHECK(run["cells"][0]["status"] == "failed");
  CHECK(run["cells"][1]["status"] == "ok");
}

// ---- run folders ----------------------------------------------------------------------

TEST_CASE("a run folder belongs to one suite and one process", "[security]") {
  auto d = octb_test::scratch_dir("hostile-run-owner");
  const auto good = octb_test::small_dataset("b32-hostile", 24, "16,4,4");
  auto suite = [&](const std::string& file, const std::string& name) {
    std::ofstream(d / file) << "name = \"" << name << "\"\n[datasets.good]\nfile = \"" << good
                            << "\"\n[[cells]]\ndataset = \"good\"\nmethod = "
                               "\"zhang_woern\"\nmethod_params = {reference = \"scan\"}\n";
    return (d / file).string();
  };
  const auto a = suite("a.toml", "alpha"), b = suite("b.toml", "beta");
  auto r = octbench("--threads 2 run " + a + " --out " + (d / "run").string());
  REQUIRE(r.rc == 0);
  const std::string before = octb_test::read_file(d / "run" / "run.json");
  r = octbench("--threads 2 run " + b + " --out " + (d / "run").string() + " --resume");
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("belongs to suite 'alpha'") &&
                           Catch::Contains("this run is suite 'beta'"));
  CHECK(octb_test::read_file(d / "run" / "run.json") == before);
  // another process holds the folder
  const int fd = ::open((d / "run" / ".lock").c_str(), O_RDWR);
  REQUIRE(fd >= 0);
  REQUIRE(::flock(fd, LOCK_EX | LOCK_NB) == 0);
  r = octbench("--threads 2 run " + a + " --out " + (d / "run").string() + " --resume");
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("is in use by another octbench process"));
  ::close(fd);
  r = octbench("--threads 2 run " + a + " --out " + (d / "run").string() + " --resume");
  CHECK(r.rc == 0);
}

TEST_CASE(
    "run.json reads into the typed record and back unchanged, a field of the wrong type is refused "
    "with its path",
    "[security]") {
  auto d = octb_test::scratch_dir("hostile-run-json");
  const auto good = octb_test::small_dataset("b32-hostile", 24, "16,4,4");
  std::ofstream(d / "z.toml") << "name = \"z\"\n[datasets.good]\nfile = \"" << good
                              << "\"\n[[cells]]\ndataset = \"good\"\nmethod = "
                                 "\"zhang_woern\"\nmethod_params = {reference = \"scan\"}\n";
  auto r =
      octbench("--threads 2 run " + (d / "z.toml").string() + " --out " + (d / "run").string());
  REQUIRE(r.rc == 0);
  const auto j = nlohmann::json::parse(octb_test::read_file(d / "run" / "run.json"));
  CHECK(octb::to_json(octb::run_from_json(j, "run.json")) == j);
  REQUIRE(j["cells"][0]["metrics"]["position"].contains("mae"));
  auto bad = j;
  bad["cells"][0]["metrics"]["position"]["mae"]["mean"] = "12";
  fs::create_directories(d / "bad");
  std::ofstream(d / "bad" / "run.json") << bad.dump(2);
  const std::string before = octb_test::read_file(d / "bad" / "run.json");
  r = octbench("report " + (d / "bad").string());
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("run.json: cells[0].metrics.position.mae.mean must be a "
                                       "number"));
  CHECK(octb_test::read_file(d / "bad" / "run.json") == before);
  CHECK_FALSE(fs::exists(d / "bad" / "report.html"));
  bad = j;
  bad["cells"] = "none";
  std::ofstream(d / "bad" / "run.json") << bad.dump(2);
  r = octbench("report " + (d / "bad").string());
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("is not a run.json"));
  // the suite's declarations and the cell names are checked too: the tables index into them,
  // and a cell's files are read from RUN/cells/NAME
  const std::vector<std::pair<std::function<void(nlohmann::json&)>, std::string>> cases{
      {[](nlohmann::json& x) {
         x["tables"] = {{{"columns", 5}}};
       },
       "run.json: tables[0].columns must be a string"},
      {[](nlohmann::json& x) {
         x["tables"] = {{{"columns", "split"}, {"labels", {"a", "b"}}, {"order", {"6d"}}}};
       },
       "run.json: tables[0].labels must have as many entries as order"},
      {[](nlohmann::json& x) {
         x["claims"] = {{{"text", "t"}, {"better", {{"a", 1}}}}};
       },
       "run.json: claims[0].better.a must be a string"},
      {[](nlohmann::json& x) { x["cells"][0]["name"] = "../../elsewhere"; },
       "'../../elsewhere' is not a cell name"},
      // found by the run_json fuzzer: an object field left out was read with json::at,
      // whose out_of_range ended octbench report with std::terminate
      {[](nlohmann::json& x) {
         x["findings"] = {
             {"findings",
              {{{"text", "t"},
                {"seeds", {{{"training", {{"better", nlohmann::json::object()}}}}}}}}}};
       },
       "run.json: findings.findings[0].seeds[0].training.worse is missing (it must be an object)"},
      {[](nlohmann::json& x) {
         x["findings"] = {{"findings", nlohmann::json::array()},
                          {"summary", {{"reproduced", 1e300}}}};
       },
       "run.json: findings.summary.reproduced must be a count"},
      // found by the run_json fuzzer too: the schema upgrade read the version with
      // json::value, whose type_error ended octbench report with std::terminate
      {[](nlohmann::json& x) { x["schema_version"] = "2"; },
       "run.json: schema_version must be an integer"},
  };
  for (const auto& [tamper, message] : cases) {
    bad = j;
    tamper(bad);
    std::ofstream(d / "bad" / "run.json") << bad.dump(2);
    r = octbench("report " + (d / "bad").string());
    INFO(message);
    CHECK(r.rc == 2);
    CHECK_THAT(r.output, Catch::Contains(message));
  }
  CHECK_FALSE(fs::exists(d / "bad" / "report.html"));
}

// ---- model folders -------------------------------------------------------------------

TEST_CASE("a tampered model folder is refused, tensor by tensor", "[security]") {
  auto d = octb_test::scratch_dir("hostile-model");
  const auto data = octb_test::small_dataset("b32-hostile", 24, "16,4,4");
  auto r = octbench("--threads 2 train --dataset " + data + " --out " + (d / "m").string() +
                    " --architecture resnet_a --arch-param width=0.25 --repr-param size=32 "
                    "--epochs 1 --split 3d");
  REQUIRE(r.rc == 0);
  const auto mj = d / "m" / "model" / "method.json";
  const std::string original = octb_test::read_file(mj);
  auto j = nlohmann::json::parse(original);
  j["params"]["split"] = "6d";
  j.erase("networks");
  std::ofstream(mj, std::ios::trunc) << j.dump(2);
  r = octbench("--threads 2 evaluate --model " + (d / "m").string() + " --dataset " + data);
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("network-0.pt': tensor") && Catch::Contains("split 6d"));
  j["params"]["split"] = "3d";
  j["target_min"][0] = "x";
  std::ofstream(mj, std::ios::trunc) << j.dump(2);
  r = octbench("--threads 2 evaluate --model " + (d / "m").string() + " --dataset " + data);
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("method.json is malformed"));
  std::ofstream(mj, std::ios::trunc) << original;
  std::ofstream(d / "m" / "model" / "mean.pt", std::ios::trunc) << "not a tensor";
  r = octbench("--threads 2 evaluate --model " + (d / "m").string() + " --dataset " + data);
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("'mean.pt' cannot be read"));
}

// ---- full disks -------------------------------------------------------------------------

// RLIMIT_FSIZE turns the next write past N KiB into EFBIG, as a full disk turns it into ENOSPC.
static octb_test::CommandResult with_file_limit(int kib, const std::string& args) {
  return octb_test::run("bash -c 'ulimit -f " + std::to_string(kib) +
                        "; trap \"\" XFSZ; exec env -u OCTBENCH_PLUGIN_PATH " + OCTB_BINARY + " " +
                        args + "'");
}

TEST_CASE("a full disk: every writer fails with one clear line and leaves no partial file",
          "[security]") {
  auto d = octb_test::scratch_dir("hostile-disk-full");
  auto r = with_file_limit(
      16, "--threads 2 simulate --marker B --size 32x32x32 --count 40 --split 30,5,5 --out " +
              (d / "s.h5").string());
  CHECK(r.rc == 1);
  CHECK_THAT(r.output, Catch::Contains("s.h5") && Catch::Contains("failed"));
  CHECK(r.output.find("Segmentation") == std::string::npos);
  CHECK_FALSE(fs::exists(d / "s.h5"));
  auto in = npz_folder("hostile-disk-full-npz", 30);
  r = with_file_limit(8, "import npz " + (in / "in").string() + " --out " + (d / "i.h5").string() +
                             " --size 16x8x8 --crop-depth 0");
  CHECK(r.rc == 1);
  CHECK_THAT(r.output, Catch::Contains("i.h5") && Catch::Contains("failed"));
  CHECK_FALSE(fs::exists(d / "i.h5"));
  const auto data = octb_test::small_dataset("b32-hostile", 24, "16,4,4");
  r = with_file_limit(64, "--threads 2 train --dataset " + data + " --out " + (d / "t").string() +
                              " --architecture inception --repr-param size=32 --epochs 1");
  CHECK(r.rc == 1);
  CHECK_THAT(r.output, Catch::Contains("writing '") && Catch::Contains("File too large"));
  CHECK(r.output.find("terminate called") == std::string::npos);
  CHECK_FALSE(has_partial(d));
  CHECK_FALSE(fs::exists(d / "t" / "model" / "method.json"));
  CHECK(octb_test::run("bash -c 'ulimit -f 0; trap \"\" XFSZ; exec true'").rc == 0);
}

// ---- plugin search path ------------------------------------------------------------------

TEST_CASE("OCTBENCH_PLUGIN_PATH refuses relative entries and world-writable folders",
          "[security]") {
  auto d = octb_test::scratch_dir("hostile-plugin-path");
  auto r =
      octb_test::run("cd " + d.string() + " && OCTBENCH_PLUGIN_PATH=. " + OCTB_BINARY + " list");
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("'.' is a relative entry"));
  fs::create_directories(d / "open");
  ::chmod((d / "open").c_str(), 0777);
  r = octb_test::run("OCTBENCH_PLUGIN_PATH=" + (d / "open").string() + " " + OCTB_BINARY + " list");
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("writable by every user"));
  ::chmod((d / "open").c_str(), 0755);
  r = octb_test::run("OCTBENCH_PLUGIN_PATH=" + (d / "open").string() + " " + OCTB_BINARY + " list");
  CHECK(r.rc == 0);
}

TEST_CASE("a file that crashes libhdf5 is refused: the check runs in a child process",
          "[security]") {
  auto d = octb_test::scratch_dir("hostile-h5-crash");
  const auto good = hostile_h5(d / "x.h5", VolumeStorage::plain);
  REQUIRE(open_error(good).empty());
  auto r = octb_test::run("OCTBENCH_FAULT_INJECT=hdf5-crash " + std::string(OCTB_BINARY) +
                          " show " + good + " --out " + (d / "x.png").string());
  CHECK(r.rc == 2);
  CHECK_THAT(
      r.output,
      Catch::Contains("x.h5': the file crashed the HDF5 library while its structure was checked") &&
          Catch::Contains("Segmentation fault"));
  CHECK_FALSE(fs::exists(d / "x.png"));
  r = octbench("show " + good + " --out " + (d / "x.png").string());
  CHECK(r.rc == 0);
}

// Under ASan each of these crashed libhdf5 1.10.8; here (no ASan) a memory error
// may pass unseen, so the property is: no crash, and a refusal is exit 2.
TEST_CASE("the inputs that crashed libhdf5 under the fuzzer do not crash octbench", "[security]") {
  const fs::path dir = fs::path(OCTB_TEST_SOURCE_DIR) / "fuzz" / "corpus" / "h5-libhdf5-crashes";
  auto d = octb_test::scratch_dir("hostile-h5-fuzz-crashes");
  int n = 0;
  for (const auto& e : fs::directory_iterator(dir)) {
    auto r = octbench("show " + e.path().string() + " --out " + (d / "x.png").string());
    INFO(e.path().filename().string() << ": " << r.output);
    CHECK((r.rc == 2 || r.rc == 0));
    if (r.rc == 2) CHECK_THAT(r.output, Catch::Contains(e.path().filename().string()));
    fs::remove(d / "x.png");
    ++n;
  }
  CHECK(n >= 4);
}

TEST_CASE("files that make libhdf5 allocate gigabytes are refused with little memory",
          "[security]") {
  // The h5 fuzzer's out-of-memory inputs: each made libhdf5 ask for 4.3 GB under
  // H5Dread (a type-conversion buffer sized from the file's datatype).
  const fs::path dir = fs::path(OCTB_TEST_SOURCE_DIR) / "fuzz" / "corpus" / "h5-libhdf5-crashes";
  auto d = octb_test::scratch_dir("hostile-h5-fuzz-oom");
  int n = 0;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.path().filename().string().rfind("h5-oom-", 0) != 0) continue;
    auto r = octb_test::run(std::string("/usr/bin/time -f 'peak-rss-kib %M' ") + OCTB_BINARY +
                            " show " + e.path().string() + " --out " + (d / "x.png").string());
    INFO(e.path().filename().string() << ": " << r.output);
    CHECK(r.rc == 2);
    CHECK_THAT(r.output, Catch::Contains(e.path().filename().string()));
    const auto at = r.output.find("peak-rss-kib ");
    REQUIRE(at != std::string::npos);
    CHECK(std::stoll(r.output.substr(at + 13)) < 1024 * 1024);  // under 1 GiB
    CHECK_FALSE(fs::exists(d / "x.png"));
    ++n;
  }
  CHECK(n >= 4);
}
