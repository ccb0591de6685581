#include "octbench/dataset.h"

#include <hdf5.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <mutex>
#include <numeric>
#include <random>
#include <set>

#include <fmt/format.h>

#include "octbench/error.h"
#include "octbench/provenance.h"

namespace octb {

namespace {

// The Debian HDF5 build is not thread-safe: serialise every call.
std::recursive_mutex& h5_mutex() {
  static std::recursive_mutex m;
  return m;
}

void quiet_hdf5() {
  static bool done = false;
  if (!done) { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); done = true; }
}

struct H5Handle {
  hid_t id = -1;
  herr_t (*close)(hid_t) = nullptr;
  H5Handle(hid_t i, herr_t (*c)(hid_t)) : id(i), close(c) {}
  ~H5Handle() { if (id >= 0 && close) close(id); }
  H5Handle(const H5Handle&) = delete;
  operator hid_t() const { return id; }
  bool ok() const { return id >= 0; }
};

[[noreturn]] void fail(const std::string& path, const std::string& what) {
  throw InputError(fmt::format("dataset '{}': {}", path, what));
}

std::vector<hsize_t> dims_of(hid_t ds) {
  H5Handle space(H5Dget_space(ds), H5Sclose);
  int rank = H5Sget_simple_extent_ndims(space);
  if (rank < 0 || rank > 8) return {};
  std::vector<hsize_t> d(static_cast<size_t>(rank));
  H5Sget_simple_extent_dims(space, d.data(), nullptr);
  return d;
}

bool has_link(hid_t loc, const char* name) { return H5Lexists(loc, name, H5P_DEFAULT) > 0; }

std::string read_string_attr(hid_t obj, const char* name, const std::string& path, bool required = true) {
  if (H5Aexists(obj, name) <= 0) {
    if (required) fail(path, fmt::format("attribute '{}' is missing (not an octbench dataset, or an older schema)", name));
    return "";
  }
  H5Handle a(H5Aopen(obj, name, H5P_DEFAULT), H5Aclose);
  H5Handle t(H5Aget_type(a), H5Tclose);
  if (H5Tget_class(t) != H5T_STRING) fail(path, fmt::format("attribute '{}' must be a string", name));
  if (H5Tis_variable_str(t) > 0) {
    H5Handle mt(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(mt, H5T_VARIABLE);
    H5Tset_cset(mt, H5T_CSET_UTF8);
    char* s = nullptr;
    if (H5Aread(a, mt, &s) < 0 || !s) fail(path, fmt::format("attribute '{}' cannot be read", name));
    std::string out(s);
    H5free_memory(s);
    return out;
  }
  size_t n = H5Tget_size(t);
  if (n > (1u << 24)) fail(path, fmt::format("attribute '{}' is implausibly large", name));
  std::string out(n, '\0');
  if (H5Aread(a, t, out.data()) < 0) fail(path, fmt::format("attribute '{}' cannot be read", name));
  out.resize(strnlen(out.c_str(), n));
  return out;
}

std::vector<double> read_double_attr(hid_t obj, const char* name, size_t n, const std::string& path) {
  if (H5Aexists(obj, name) <= 0) fail(path, fmt::format("attribute '{}' is missing", name));
  H5Handle a(H5Aopen(obj, name, H5P_DEFAULT), H5Aclose);
  H5Handle space(H5Aget_space(a), H5Sclose);
  if (H5Sget_simple_extent_npoints(space) != static_cast<hssize_t>(n))
    fail(path, fmt::format("attribute '{}' must have {} values", name, n));
  std::vector<double> v(n);
  if (H5Aread(a, H5T_NATIVE_DOUBLE, v.data()) < 0) fail(path, fmt::format("attribute '{}' cannot be read", name));
  return v;
}

void write_string_attr(hid_t obj, const char* name, const std::string& value) {
  H5Handle t(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(t, H5T_VARIABLE);
  H5Tset_cset(t, H5T_CSET_UTF8);
  H5Handle s(H5Screate(H5S_SCALAR), H5Sclose);
  H5Handle a(H5Acreate2(obj, name, t, s, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  const char* p = value.c_str();
  H5Awrite(a, t, &p);
}

void write_double_attr(hid_t obj, const char* name, const double* v, hsize_t n) {
  H5Handle s(H5Screate_simple(1, &n, nullptr), H5Sclose);
  H5Handle a(H5Acreate2(obj, name, H5T_IEEE_F64LE, s, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  H5Awrite(a, H5T_NATIVE_DOUBLE, v);
}

void write_int_attr(hid_t obj, const char* name, int64_t v) {
  H5Handle s(H5Screate(H5S_SCALAR), H5Sclose);
  H5Handle a(H5Acreate2(obj, name, H5T_STD_I64LE, s, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  H5Awrite(a, H5T_NATIVE_INT64, &v);
}

// The file and memory dataspaces of volume `index` in /volumes.
struct VolumeSlab {
  H5Handle file, memory;
  VolumeSlab(hid_t volumes, int64_t index, const std::array<int64_t, 3>& shape)
      : file(H5Dget_space(volumes), H5Sclose), memory(-1, H5Sclose) {
    const hsize_t start[4] = {static_cast<hsize_t>(index), 0, 0, 0};
    const hsize_t count[4] = {1, static_cast<hsize_t>(shape[0]), static_cast<hsize_t>(shape[1]),
                              static_cast<hsize_t>(shape[2])};
    H5Sselect_hyperslab(file, H5S_SELECT_SET, start, nullptr, count, nullptr);
    memory.id = H5Screate_simple(4, count, nullptr);
  }
};

}  // namespace

// ---- reader ------------------------------------------------------------------

std::shared_ptr<Dataset> Dataset::open(const std::string& path) {
  std::lock_guard<std::recursive_mutex> lock(h5_mutex());
  quiet_hdf5();
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) fail(path, "no such file");
  if (H5Fis_hdf5(path.c_str()) <= 0)
    fail(path, "not an HDF5 file (or its header is truncated or corrupted)");
  std::shared_ptr<Dataset> d(new Dataset());
  d->path_ = path;
  d->file_ = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (d->file_ < 0) fail(path, "cannot be opened as HDF5 (truncated or corrupted?)");
  const hid_t f = d->file_;
  H5Handle root(H5Gopen2(f, "/", H5P_DEFAULT), H5Gclose);
  if (!root.ok()) fail(path, "root group cannot be read (corrupted file)");

  // schema
  if (H5Aexists(root, "schema_version") <= 0)
    fail(path, "attribute 'schema_version' is missing: not an octbench dataset (make one with `octbench simulate` or `octbench import`)");
  int64_t schema = 0;
  {
    H5Handle a(H5Aopen(root, "schema_version", H5P_DEFAULT), H5Aclose);
    if (H5Aread(a, H5T_NATIVE_INT64, &schema) < 0) fail(path, "attribute 'schema_version' cannot be read");
  }
  if (schema != kDatasetSchemaVersion)
    fail(path, fmt::format("schema version {} is not supported (this octbench reads version {})", schema,
                           kDatasetSchemaVersion));

  // volumes
  if (!has_link(f, "volumes")) fail(path, "dataset '/volumes' is missing");
  d->volumes_ = H5Dopen2(f, "volumes", H5P_DEFAULT);
  if (d->volumes_ < 0) fail(path, "'/volumes' cannot be opened (corrupted file)");
  {
    H5Handle t(H5Dget_type(d->volumes_), H5Tclose);
    if (H5Tget_class(t) != H5T_INTEGER || H5Tget_size(t) != 1 || H5Tget_sign(t) != H5T_SGN_NONE)
      fail(path, "'/volumes' must be uint8");
  }
  auto vd = dims_of(d->volumes_);
  if (vd.size() != 4) fail(path, fmt::format("'/volumes' must have rank 4 [N, Z, Y, X], has rank {}", vd.size()));
  for (int i = 0; i < 4; ++i)
    if (vd[i] == 0 || vd[i] > (i == 0 ? (1u << 24) : 4096u))
      fail(path, fmt::format("'/volumes' has an implausible dimension {} = {}", i, vd[i]));
  const double bytes = static_cast<double>(vd[1]) * vd[2] * vd[3];
  if (bytes * vd[0] > static_cast<double>(kMaxDatasetBytes))
    fail(path, fmt::format("'/volumes' claims {:.1f} GiB, over the {} GiB limit", bytes * vd[0] / (1 << 30),
                           kMaxDatasetBytes >> 30));
  d->n_ = static_cast<int64_t>(vd[0]);
  d->meta_.shape = {static_cast<int64_t>(vd[1]), static_cast<int64_t>(vd[2]), static_cast<int64_t>(vd[3])};

  // poses
  if (!has_link(f, "poses")) fail(path, "dataset '/poses' is missing");
  {
    H5Handle p(H5Dopen2(f, "poses", H5P_DEFAULT), H5Dclose);
    if (!p.ok()) fail(path, "'/poses' cannot be opened");
    auto pd = dims_of(p);
    if (pd.size() != 2 || pd[1] != 6) fail(path, "'/poses' must be [N, 6] (t_x, t_y, t_z, θ_x, θ_y, θ_z)");
    if (static_cast<int64_t>(pd[0]) != d->n_)
      fail(path, fmt::format("'/poses' has {} rows but '/volumes' has {} volumes", pd[0], d->n_));
    H5Handle t(H5Dget_type(p), H5Tclose);
    if (H5Tget_class(t) != H5T_FLOAT) fail(path, "'/poses' must be floating point");
    Eigen::Matrix<double, Eigen::Dynamic, 6, Eigen::RowMajor> rows(d->n_, 6);
    if (H5Dread(p, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, rows.data()) < 0)
      fail(path, "'/poses' cannot be read (corrupted file)");
    for (int64_t i = 0; i < d->n_; ++i)
      for (int k = 0; k < 6; ++k)
        if (!std::isfinite(rows(i, k)))
          fail(path, fmt::format("'/poses' row {} column {} is not finite", i, k));
    d->poses_ = rows;
  }

  // splits
  std::set<int64_t> seen;
  for (const char* name : {"train", "val", "test"}) {
    std::string link = std::string("splits/") + name;
    auto& v = d->splits_[name];
    if (!has_link(f, "splits") || !has_link(f, link.c_str())) continue;
    H5Handle s(H5Dopen2(f, link.c_str(), H5P_DEFAULT), H5Dclose);
    if (!s.ok()) fail(path, fmt::format("'/{}' cannot be opened", link));
    auto sd = dims_of(s);
    if (sd.size() != 1 || static_cast<int64_t>(sd[0]) > d->n_)
      fail(path, fmt::format("'/{}' must be a 1-D index list of at most N entries", link));
    v.resize(sd[0]);
    if (sd[0] && H5Dread(s, H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()) < 0)
      fail(path, fmt::format("'/{}' cannot be read", link));
    for (auto i : v) {
      if (i < 0 || i >= d->n_) fail(path, fmt::format("'/{}' holds index {} outside [0, {})", link, i, d->n_));
      if (!seen.insert(i).second)
        fail(path, fmt::format("'/{}': index {} is also in another split (splits must be disjoint)", link, i));
    }
  }

  // attributes
  auto sp = read_double_attr(root, "spacing_mm", 3, path);
  auto fov = read_double_attr(root, "fov_mm", 3, path);
  for (int i = 0; i < 3; ++i) {
    if (!(sp[i] > 0) || !std::isfinite(sp[i])) fail(path, "attribute 'spacing_mm' must be positive");
    d->meta_.spacing_mm[i] = sp[i];
    d->meta_.fov_mm[i] = fov[i];
  }
  d->meta_.marker = read_string_attr(root, "marker", path);
  std::string src = read_string_attr(root, "source", path);
  d->meta_.source = nlohmann::json::parse(src, nullptr, false);
  if (d->meta_.source.is_discarded()) fail(path, "attribute 'source' is not valid JSON");
  d->meta_.created = read_string_attr(root, "created", path, false);
  d->meta_.octbench_version = read_string_attr(root, "octbench_version", path, false);

  // objects (occlusion)
  if (has_link(f, "objects")) {
    H5Handle o(H5Dopen2(f, "objects", H5P_DEFAULT), H5Dclose);
    auto od = dims_of(o);
    if (od.size() != 2 || static_cast<int64_t>(od[0]) != d->n_ || od[1] > 256)
      fail(path, "'/objects' must be uint8 [N, K]");
    std::string names = read_string_attr(o, "names", path);
    auto j = nlohmann::json::parse(names, nullptr, false);
    if (!j.is_array() || j.size() != od[1]) fail(path, "'/objects' attribute 'names' must list K names (JSON)");
    for (const auto& x : j) d->meta_.object_names.push_back(x.get<std::string>());
    Eigen::Matrix<uint8_t, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> m(d->n_, od[1]);
    if (od[1] && H5Dread(o, H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, m.data()) < 0)
      fail(path, "'/objects' cannot be read");
    d->objects_ = m;
  }
  return d;
}

Dataset::~Dataset() {
  std::lock_guard<std::recursive_mutex> lock(h5_mutex());
  if (volumes_ >= 0) H5Dclose(volumes_);
  if (file_ >= 0) H5Fclose(file_);
}

const std::vector<int64_t>& Dataset::split(const std::string& name) const {
  static const std::vector<int64_t> empty;
  auto it = splits_.find(name);
  if (name != "train" && name != "val" && name != "test")
    throw InputError(fmt::format("unknown split '{}' (splits: train, val, test)", name));
  return it == splits_.end() ? empty : it->second;
}

torch::Tensor Dataset::volume(int64_t index) const {
  if (index < 0 || index >= n_)
    throw InputError(fmt::format("dataset '{}': volume index {} outside [0, {})", path_, index, n_));
  auto out = torch::empty({meta_.shape[0], meta_.shape[1], meta_.shape[2]}, torch::kUInt8);
  std::lock_guard<std::recursive_mutex> lock(h5_mutex());
  VolumeSlab slab(volumes_, index, meta_.shape);
  if (H5Dread(volumes_, H5T_NATIVE_UINT8, slab.memory, slab.file, H5P_DEFAULT, out.data_ptr<uint8_t>()) < 0)
    fail(path_, fmt::format("volume {} cannot be read: its chunk is truncated or fails its checksum", index));
  return out;
}

// ---- writer ------------------------------------------------------------------

DatasetWriter::DatasetWriter(std::string path, int64_t count, const DatasetMeta& meta)
    : path_(std::move(path)), n_(count), meta_(meta), written_(static_cast<size_t>(count), false) {
  if (count <= 0) throw InputError(fmt::format("dataset '{}': count must be positive", path_));
  for (auto s : meta.shape)
    if (s <= 0) throw InputError(fmt::format("dataset '{}': volume shape must be positive", path_));
  std::lock_guard<std::recursive_mutex> lock(h5_mutex());
  quiet_hdf5();
  auto parent = std::filesystem::path(path_).parent_path();
  if (!parent.empty()) std::filesystem::create_directories(parent);
  tmp_ = fmt::format("{}.partial-{}", path_, getpid());
  file_ = H5Fcreate(tmp_.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  if (file_ < 0) throw InputError(fmt::format("dataset '{}': cannot create '{}'", path_, tmp_));
  hsize_t dims[4] = {static_cast<hsize_t>(count), static_cast<hsize_t>(meta.shape[0]),
                     static_cast<hsize_t>(meta.shape[1]), static_cast<hsize_t>(meta.shape[2])};
  hsize_t chunk[4] = {1, dims[1], dims[2], dims[3]};
  H5Handle space(H5Screate_simple(4, dims, nullptr), H5Sclose);
  H5Handle dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
  H5Pset_chunk(dcpl, 4, chunk);
  H5Pset_fletcher32(dcpl);
  H5Pset_shuffle(dcpl);
  H5Pset_deflate(dcpl, 4);
  volumes_ = H5Dcreate2(file_, "volumes", H5T_STD_U8LE, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
  if (volumes_ < 0) throw InputError(fmt::format("dataset '{}': cannot create '/volumes'", path_));
  H5Handle root(H5Gopen2(file_, "/", H5P_DEFAULT), H5Gclose);
  write_int_attr(root, "schema_version", kDatasetSchemaVersion);
  write_double_attr(root, "spacing_mm", meta.spacing_mm.data(), 3);
  write_double_attr(root, "fov_mm", meta.fov_mm.data(), 3);
  write_string_attr(root, "marker", meta.marker);
  write_string_attr(root, "source", meta.source.dump());
  write_string_attr(root, "created", meta.created.empty() ? iso_time_now() : meta.created);
  write_string_attr(root, "octbench_version", octbench_version());
  H5Handle g(H5Gcreate2(file_, "splits", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
}

void DatasetWriter::close() {
  if (volumes_ >= 0) { H5Dclose(volumes_); volumes_ = -1; }
  if (file_ >= 0) { H5Fclose(file_); file_ = -1; }
}

DatasetWriter::~DatasetWriter() {
  std::lock_guard<std::recursive_mutex> lock(h5_mutex());
  close();
  if (!committed_) {
    std::error_code ec;
    std::filesystem::remove(tmp_, ec);
  }
}

void DatasetWriter::write_volume(int64_t index, const uint8_t* data) {
  if (index < 0 || index >= n_) throw Error(fmt::format("dataset writer: index {} out of range", index));
  std::lock_guard<std::recursive_mutex> lock(h5_mutex());
  VolumeSlab slab(volumes_, index, meta_.shape);
  if (H5Dwrite(volumes_, H5T_NATIVE_UINT8, slab.memory, slab.file, H5P_DEFAULT, data) < 0)
    throw Error(fmt::format("dataset '{}': writing volume {} failed (disk full?)", path_, index));
  written_[static_cast<size_t>(index)] = true;
}

void DatasetWriter::set_poses(const Eigen::MatrixXd& poses) {
  if (poses.rows() != n_ || poses.cols() != 6) throw Error("dataset writer: poses must be [N, 6]");
  Eigen::Matrix<double, Eigen::Dynamic, 6, Eigen::RowMajor> rows = poses;
  std::lock_guard<std::recursive_mutex> lock(h5_mutex());
  hsize_t dims[2] = {static_cast<hsize_t>(n_), 6};
  H5Handle s(H5Screate_simple(2, dims, nullptr), H5Sclose);
  H5Handle d(H5Dcreate2(file_, "poses", H5T_IEEE_F64LE, s, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Dclose);
  H5Dwrite(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, rows.data());
}

void DatasetWriter::set_split(const std::string& name, const std::vector<int64_t>& idx) {
  std::lock_guard<std::recursive_mutex> lock(h5_mutex());
  hsize_t dims[1] = {idx.size()};
  H5Handle s(H5Screate_simple(1, dims, nullptr), H5Sclose);
  std::string link = "splits/" + name;
  H5Handle d(H5Dcreate2(file_, link.c_str(), H5T_STD_I64LE, s, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Dclose);
  if (!idx.empty()) H5Dwrite(d, H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, idx.data());
}

void DatasetWriter::set_objects(const Eigen::Matrix<uint8_t, Eigen::Dynamic, Eigen::Dynamic>& present) {
  Eigen::Matrix<uint8_t, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> m = present;
  std::lock_guard<std::recursive_mutex> lock(h5_mutex());
  hsize_t dims[2] = {static_cast<hsize_t>(m.rows()), static_cast<hsize_t>(m.cols())};
  H5Handle s(H5Screate_simple(2, dims, nullptr), H5Sclose);
  H5Handle d(H5Dcreate2(file_, "objects", H5T_STD_U8LE, s, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Dclose);
  if (m.size()) H5Dwrite(d, H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, m.data());
  write_string_attr(d, "names", nlohmann::json(meta_.object_names).dump());
}

void DatasetWriter::commit() {
  for (size_t i = 0; i < written_.size(); ++i)
    if (!written_[i]) throw Error(fmt::format("dataset '{}': volume {} was never written", path_, i));
  std::lock_guard<std::recursive_mutex> lock(h5_mutex());
  if (H5Fflush(file_, H5F_SCOPE_GLOBAL) < 0) throw Error(fmt::format("dataset '{}': flush failed", path_));
  close();
  std::filesystem::rename(tmp_, path_);
  committed_ = true;
}

std::map<std::string, std::vector<int64_t>> random_split(int64_t n, std::array<double, 3> fr, uint64_t seed) {
  double sum = fr[0] + fr[1] + fr[2];
  if (!(std::abs(sum - 1.0) < 1e-6) || fr[0] < 0 || fr[1] < 0 || fr[2] < 0)
    throw InputError(fmt::format("split fractions {},{},{} must be non-negative and sum to 1", fr[0], fr[1], fr[2]));
  std::vector<int64_t> idx(static_cast<size_t>(n));
  std::iota(idx.begin(), idx.end(), 0);
  std::mt19937_64 rng(seed);
  std::shuffle(idx.begin(), idx.end(), rng);
  const int64_t ntrain = std::llround(fr[0] * n), nval = std::llround(fr[1] * n);
  std::map<std::string, std::vector<int64_t>> out;
  out["train"].assign(idx.begin(), idx.begin() + ntrain);
  out["val"].assign(idx.begin() + ntrain, idx.begin() + std::min(n, ntrain + nval));
  out["test"].assign(idx.begin() + std::min(n, ntrain + nval), idx.end());
  for (auto& kv : out) std::sort(kv.second.begin(), kv.second.end());
  return out;
}

}  // namespace octb
