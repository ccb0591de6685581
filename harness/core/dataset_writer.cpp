// Writing a dataset (DatasetWriter): to a temporary file, renamed on commit.
#include <fmt/format.h>
#include <hdf5.h>
#include <zlib.h>

#include <algorithm>
#include <filesystem>
#include <numeric>
#include <random>
#include <set>

#include "dataset_schema.h"
#include "h5_file.h"
#include "octbench/atomic_file.h"
#include "octbench/dataset.h"
#include "octbench/error.h"
#include "octbench/preemption.h"
#include "octbench/provenance.h"
#include "octbench/utf8.h"

namespace octb {

using namespace h5;  // NOLINT(google-build-using-namespace): the HDF5 helpers of h5_file.h

DatasetWriter::DatasetWriter(std::string path, int64_t count, const DatasetMeta& meta)
    : path_(std::move(path)),
      n_(count),
      meta_(meta),
      written_(static_cast<size_t>(count), false),
      crc_(static_cast<size_t>(std::max<int64_t>(count, 0)), 0) {
  if (count <= 0) throw InputError(fmt::format("dataset '{}': count must be positive", path_));
  if (!is_known_marker(meta.marker))
    throw InputError(fmt::format("dataset '{}': marker '{}' is not one octbench knows ({})", path_,
                                 meta.marker, fmt::join(known_markers(), ", ")));
  for (auto s : meta.shape)
    if (s <= 0) throw InputError(fmt::format("dataset '{}': volume shape must be positive", path_));
  H5Lock lock;
  quiet_hdf5();
  auto parent = std::filesystem::path(path_).parent_path();
  if (!parent.empty()) std::filesystem::create_directories(parent);
  out_ = std::make_unique<AtomicFile>(path_);
  tmp_ = out_->tmp_path();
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
  volumes_ =
      H5Dcreate2(file_, schema::kVolumes, H5T_STD_U8LE, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
  if (volumes_ < 0) throw InputError(fmt::format("dataset '{}': cannot create '/volumes'", path_));
  H5Handle root(H5Gopen2(file_, "/", H5P_DEFAULT), H5Gclose);
  write_int_attr(root, schema::kSchemaVersion, kDatasetSchemaVersion, path_);
  write_double_attr(root, schema::kSpacing, meta.spacing_mm.data(), 3, path_);
  write_double_attr(root, schema::kFov, meta.fov_mm.data(), 3, path_);
  write_string_attr(root, schema::kMarker, meta.marker, path_);
  write_string_attr(root, schema::kSource, meta.source.dump(), path_);
  write_string_attr(root, schema::kCreated, meta.created.empty() ? iso_time_now() : meta.created,
                    path_);
  write_string_attr(root, schema::kVersion, octbench_version(), path_);
  H5Handle g(H5Gcreate2(file_, schema::kSplits, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
}

bool DatasetWriter::close() {
  bool ok = true;
  if (volumes_ >= 0) {
    ok &= H5Dclose(volumes_) >= 0;
    volumes_ = -1;
  }
  if (file_ >= 0) {
    ok &= H5Fclose(file_) >= 0;
    file_ = -1;
  }
  return ok;
}

DatasetWriter::~DatasetWriter() {
  H5Lock lock;
  close();
  out_.reset();  // removes the partial file unless committed
}

void DatasetWriter::write_volume(int64_t index, const uint8_t* data) {
  if (index < 0 || index >= n_)
    throw Error(fmt::format("dataset writer: index {} out of range", index));
  // A suite's datasets are written before its first cell trains: stop here too,
  // or a preempted job would go on simulating until the job system kills it.
  if (preemption_requested())
    throw Preempted(fmt::format(
        "stopped by signal {} while writing dataset '{}' ({} of {} volumes written); the partial "
        "file is removed and --resume writes it again",
        preemption_signal(), path_, std::count(written_.begin(), written_.end(), true), n_));
  H5Lock lock;
  VolumeSlab slab(volumes_, index, meta_.shape);
  if (H5Dwrite(volumes_, H5T_NATIVE_UINT8, slab.memory, slab.file, H5P_DEFAULT, data) < 0)
    throw Error(fmt::format("dataset '{}': writing volume {} failed (disk full?)", path_, index));
  written_[static_cast<size_t>(index)] = true;
  const uInt raw = static_cast<uInt>(meta_.shape[0] * meta_.shape[1] * meta_.shape[2]);
  crc_[static_cast<size_t>(index)] = static_cast<uint32_t>(crc32(crc32(0L, Z_NULL, 0), data, raw));
}

void DatasetWriter::set_poses(const Eigen::MatrixXd& poses) {
  if (poses.rows() != n_ || poses.cols() != 6) throw Error("dataset writer: poses must be [N, 6]");
  Eigen::Matrix<double, Eigen::Dynamic, 6, Eigen::RowMajor> rows = poses;
  H5Lock lock;
  hsize_t dims[2] = {static_cast<hsize_t>(n_), 6};
  H5Handle s(H5Screate_simple(2, dims, nullptr), H5Sclose);
  H5Handle d(
      H5Dcreate2(file_, schema::kPoses, H5T_IEEE_F64LE, s, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
      H5Dclose);
  check_write(
      d.ok() ? H5Dwrite(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, rows.data()) : -1,
      path_, "'/poses'");
}

void DatasetWriter::set_split(const std::string& name, const std::vector<int64_t>& idx) {
  H5Lock lock;
  hsize_t dims[1] = {idx.size()};
  H5Handle s(H5Screate_simple(1, dims, nullptr), H5Sclose);
  std::string link = std::string(schema::kSplits) + "/" + name;
  H5Handle d(
      H5Dcreate2(file_, link.c_str(), H5T_STD_I64LE, s, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
      H5Dclose);
  if (!d.ok()) check_write(-1, path_, "a split");
  if (!idx.empty())
    check_write(H5Dwrite(d, H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, idx.data()), path_,
                "a split");
}

void DatasetWriter::set_objects(
    const Eigen::Matrix<uint8_t, Eigen::Dynamic, Eigen::Dynamic>& present) {
  Eigen::Matrix<uint8_t, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> m = present;
  H5Lock lock;
  hsize_t dims[2] = {static_cast<hsize_t>(m.rows()), static_cast<hsize_t>(m.cols())};
  H5Handle s(H5Screate_simple(2, dims, nullptr), H5Sclose);
  H5Handle d(
      H5Dcreate2(file_, schema::kObjects, H5T_STD_U8LE, s, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
      H5Dclose);
  if (!d.ok()) check_write(-1, path_, "'/objects'");
  if (m.size())
    check_write(H5Dwrite(d, H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, m.data()), path_,
                "'/objects'");
  write_string_attr(d, schema::kNames, nlohmann::json(meta_.object_names).dump(), path_);
}

void DatasetWriter::set_source_files(const std::vector<std::string>& names) {
  if (static_cast<int64_t>(names.size()) != n_)
    throw Error("dataset writer: source files must name every volume");
  size_t len = 1;
  for (const auto& n : names) {
    if (n.empty() || n.size() > kMaxSourceFileName || n.find('\0') != std::string::npos ||
        !is_valid_utf8(n))
      throw InputError(
          fmt::format("dataset '{}': source file name '{}' must be 1 to {} bytes of UTF-8", path_,
                      n, kMaxSourceFileName));
    len = std::max(len, n.size());
  }
  std::vector<char> buf(len * names.size(), '\0');
  for (size_t i = 0; i < names.size(); ++i)
    std::copy(names[i].begin(), names[i].end(), &buf[i * len]);
  H5Lock lock;
  H5Handle t(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(t, len);
  H5Tset_strpad(t, H5T_STR_NULLPAD);
  H5Tset_cset(t, H5T_CSET_UTF8);
  hsize_t dims[1] = {names.size()};
  H5Handle s(H5Screate_simple(1, dims, nullptr), H5Sclose);
  H5Handle d(H5Dcreate2(file_, schema::kSourceFiles, t, s, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
             H5Dclose);
  check_write(d.ok() ? H5Dwrite(d, t, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf.data()) : -1, path_,
              "'/source_files'");
}

void DatasetWriter::commit() {
  for (size_t i = 0; i < written_.size(); ++i)
    if (!written_[i])
      throw Error(fmt::format("dataset '{}': volume {} was never written", path_, i));
  H5Lock lock;
  {
    hsize_t dims[1] = {static_cast<hsize_t>(n_)};
    H5Handle s(H5Screate_simple(1, dims, nullptr), H5Sclose);
    H5Handle d(H5Dcreate2(file_, schema::kVolumeCrc, H5T_STD_U32LE, s, H5P_DEFAULT, H5P_DEFAULT,
                          H5P_DEFAULT),
               H5Dclose);
    check_write(
        d.ok() ? H5Dwrite(d, H5T_NATIVE_UINT32, H5S_ALL, H5S_ALL, H5P_DEFAULT, crc_.data()) : -1,
        path_, "'/volume_crc32'");
  }
  if (H5Fflush(file_, H5F_SCOPE_GLOBAL) < 0)
    throw Error(fmt::format("dataset '{}': writing failed (disk full?)", path_));
  if (!close())
    throw Error(fmt::format("dataset '{}': writing failed at close (disk full?)", path_));
  out_->commit();
  committed_ = true;
}

std::map<std::string, std::vector<int64_t>> random_split(int64_t n, std::array<double, 3> fr,
                                                         uint64_t seed) {
  double sum = fr[0] + fr[1] + fr[2];
  if (!(std::abs(sum - 1.0) < 1e-6) || fr[0] < 0 || fr[1] < 0 || fr[2] < 0)
    throw InputError(fmt::format("split fractions {},{},{} must be non-negative and sum to 1",
                                 fr[0], fr[1], fr[2]));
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
