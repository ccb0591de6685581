// Reading a dataset (Dataset::open): every check that can be made without
// reading every volume; volume reads verify their chunk checksum.
#include "octbench/dataset.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <hdf5.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <numeric>
#include <random>
#include <set>

#include "dataset_schema.h"
#include "h5_file.h"
#include "octbench/atomic_file.h"
#include "octbench/error.h"
#include "octbench/preemption.h"
#include "octbench/provenance.h"
#include "octbench/utf8.h"
#include "run_counters.h"

namespace octb {

using namespace h5;  // NOLINT(google-build-using-namespace): the HDF5 helpers of h5_file.h

const std::vector<std::string>& known_markers() {
  static const std::vector<std::string> markers{"A", "B", "needle"};
  return markers;
}

bool is_known_marker(const std::string& m) {
  const auto& k = known_markers();
  return std::find(k.begin(), k.end(), m) != k.end();
}

std::shared_ptr<Dataset> Dataset::open(const std::string& path) {
  ++detail::datasets_opened;
  {
    // no other thread is inside HDF5 while the child is forked
    H5Lock lock;
    std::error_code ec;
    if (!std::filesystem::exists(path, ec)) fail(path, "no such file");
    if (!std::filesystem::is_regular_file(path, ec)) fail(path, "not a regular file");
    preflight_in_child(path);
    return open_impl(path);
  }
}

std::shared_ptr<Dataset> Dataset::open_impl(const std::string& path) {
  quiet_hdf5();
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) fail(path, "no such file");
  if (!std::filesystem::is_regular_file(path, ec)) fail(path, "not a regular file");
  const auto file_bytes = std::filesystem::file_size(path, ec);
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
  if (H5Aexists(root, schema::kSchemaVersion) <= 0)
    fail(path,
         "attribute 'schema_version' is missing: not an octbench dataset (make one with `octbench "
         "simulate` or `octbench import`)");
  int64_t schema = 0;
  {
    H5Handle a(H5Aopen(root, schema::kSchemaVersion, H5P_DEFAULT), H5Aclose);
    if (H5Aread(a, H5T_NATIVE_INT64, &schema) < 0)
      fail(path, "attribute 'schema_version' cannot be read");
  }
  if (schema != kDatasetSchemaVersion)
    fail(path, fmt::format("schema version {} is not supported (this octbench reads version {}: "
                           "re-create the file with "
                           "`octbench simulate` or `octbench import`)",
                           schema, kDatasetSchemaVersion));

  // volumes
  if (!has_link(f, schema::kVolumes)) fail(path, "dataset '/volumes' is missing");
  d->volumes_ = H5Dopen2(f, schema::kVolumes, H5P_DEFAULT);
  if (d->volumes_ < 0) fail(path, "'/volumes' cannot be opened (corrupted file)");
  {
    H5Handle t(H5Dget_type(d->volumes_), H5Tclose);
    if (H5Tget_class(t) != H5T_INTEGER || H5Tget_size(t) != 1 || H5Tget_sign(t) != H5T_SGN_NONE)
      fail(path, "'/volumes' must be uint8");
  }
  require_hard_link(f, schema::kVolumes, path);
  auto vd = dims_of(d->volumes_);
  if (vd.size() != 4)
    fail(path, fmt::format("'/volumes' must have rank 4 [N, Z, Y, X], has rank {}", vd.size()));
  for (int i = 0; i < 4; ++i)
    if (vd[i] == 0 || vd[i] > (i == 0 ? (1u << 24) : 4096u))
      fail(path, fmt::format("'/volumes' has an implausible dimension {} = {}", i, vd[i]));
  const double bytes = static_cast<double>(vd[1]) * vd[2] * vd[3];
  if (bytes > static_cast<double>(kMaxVolumeBytes))
    fail(path, fmt::format("'/volumes' declares volumes of {} x {} x {} = {:.2f} GiB each, over "
                           "the {} MiB a single volume "
                           "may take (resample it smaller with `octbench import --size`)",
                           vd[1], vd[2], vd[3], bytes / (1 << 30), kMaxVolumeBytes >> 20));
  if (bytes * vd[0] > static_cast<double>(kMaxDatasetBytes))
    fail(path, fmt::format("'/volumes' claims {:.1f} GiB, over the {} GiB limit",
                           bytes * vd[0] / (1 << 30), kMaxDatasetBytes >> 30));
  {
    const Storage st = check_storage(d->volumes_, schema::kVolumes, path);
    if (st.layout == H5D_CHUNKED) {
      if (st.chunk.size() != 4 || st.chunk[0] != 1 || st.chunk[1] != vd[1] ||
          st.chunk[2] != vd[2] || st.chunk[3] != vd[3])
        fail(path,
             "'/volumes' must be stored one volume per chunk [1, Z, Y, X] (re-create it with "
             "`octbench import`)");
      H5Handle space(H5Dget_space(d->volumes_), H5Sclose);
      hsize_t nchunks = 0;
      if (H5Dget_num_chunks(d->volumes_, space, &nchunks) < 0 || nchunks != vd[0])
        fail(path, fmt::format("'/volumes' declares {} volumes but stores {}: the missing ones "
                               "would read as zeros (the "
                               "file is incomplete; re-create it)",
                               vd[0], nchunks));
      d->filters_.assign(st.filters.begin(), st.filters.end());
      d->direct_chunks_ = true;
    } else if (!st.filters.empty()) {
      fail(path, "'/volumes' has filters without chunks");
    } else {
      // contiguous: read by octbench from the offset libhdf5 reports, bounded by the
      // file's size (libhdf5 1.10.8 overflowed a heap buffer reading a damaged one)
      const haddr_t off = H5Dget_offset(d->volumes_);
      const double need = bytes * static_cast<double>(vd[0]);
      if (off == HADDR_UNDEF || ec ||
          static_cast<double>(off) + need > static_cast<double>(file_bytes))
        fail(path, fmt::format("'/volumes' is stored contiguously at offset {} with {:.0f} bytes, "
                               "beyond the file's {} "
                               "bytes (truncated or corrupted)",
                               off == HADDR_UNDEF ? std::string("none") : std::to_string(off), need,
                               file_bytes));
    }
    const hsize_t stored = H5Dget_storage_size(d->volumes_);
    if (!ec && stored > file_bytes)
      fail(path,
           fmt::format(
               "'/volumes' claims {} stored bytes in a file of {} bytes (truncated or corrupted)",
               stored, file_bytes));
  }
  d->n_ = static_cast<int64_t>(vd[0]);
  d->meta_.shape = {static_cast<int64_t>(vd[1]), static_cast<int64_t>(vd[2]),
                    static_cast<int64_t>(vd[3])};

  // poses
  if (!has_link(f, schema::kPoses)) fail(path, "dataset '/poses' is missing");
  {
    require_hard_link(f, schema::kPoses, path);
    H5Handle p(H5Dopen2(f, schema::kPoses, H5P_DEFAULT), H5Dclose);
    if (!p.ok()) fail(path, "'/poses' cannot be opened");
    check_storage(p, schema::kPoses, path);
    require_number_type(p, H5T_FLOAT, schema::kPoses, path);
    auto pd = dims_of(p);
    if (pd.size() != 2 || pd[1] != 6)
      fail(path, "'/poses' must be [N, 6] (t_x, t_y, t_z, θ_x, θ_y, θ_z)");
    if (static_cast<int64_t>(pd[0]) != d->n_)
      fail(path, fmt::format("'/poses' has {} rows but '/volumes' has {} volumes", pd[0], d->n_));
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
  for (const char* name : schema::kSplitNames) {
    std::string link = std::string(schema::kSplits) + "/" + name;
    auto& v = d->splits_[name];
    if (!has_link(f, schema::kSplits) || !has_link(f, link.c_str())) continue;
    require_hard_link(f, link, path);
    H5Handle s(H5Dopen2(f, link.c_str(), H5P_DEFAULT), H5Dclose);
    if (!s.ok()) fail(path, fmt::format("'/{}' cannot be opened", link));
    check_storage(s, link, path);
    require_number_type(s, H5T_INTEGER, link, path);
    auto sd = dims_of(s);
    if (sd.size() != 1 || static_cast<int64_t>(sd[0]) > d->n_)
      fail(path, fmt::format("'/{}' must be a 1-D index list of at most N entries", link));
    v.resize(sd[0]);
    if (sd[0] && H5Dread(s, H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()) < 0)
      fail(path, fmt::format("'/{}' cannot be read", link));
    for (auto i : v) {
      if (i < 0 || i >= d->n_)
        fail(path, fmt::format("'/{}' holds index {} outside [0, {})", link, i, d->n_));
      if (!seen.insert(i).second)
        fail(path, fmt::format("'/{}': index {} is also in another split (splits must be disjoint)",
                               link, i));
    }
  }

  // per-volume CRC-32 (schema 2): catches changes Fletcher-32 misses
  {
    if (!has_link(f, schema::kVolumeCrc))
      fail(path,
           "dataset '/volume_crc32' is missing (schema version 2 keeps a CRC-32 of every volume; "
           "the file is damaged)");
    require_hard_link(f, schema::kVolumeCrc, path);
    H5Handle c(H5Dopen2(f, schema::kVolumeCrc, H5P_DEFAULT), H5Dclose);
    if (!c.ok()) fail(path, "'/volume_crc32' cannot be opened");
    check_storage(c, schema::kVolumeCrc, path);
    require_number_type(c, H5T_INTEGER, schema::kVolumeCrc, path);
    auto cd = dims_of(c);
    if (cd.size() != 1 || static_cast<int64_t>(cd[0]) != d->n_)
      fail(path, fmt::format("'/volume_crc32' must hold one value per volume ({})", d->n_));
    d->crc_.resize(static_cast<size_t>(d->n_));
    if (H5Dread(c, H5T_NATIVE_UINT32, H5S_ALL, H5S_ALL, H5P_DEFAULT, d->crc_.data()) < 0)
      fail(path, "'/volume_crc32' cannot be read (corrupted file)");
  }

  // attributes
  auto sp = read_double_attr(root, schema::kSpacing, 3, path);
  auto fov = read_double_attr(root, schema::kFov, 3, path);
  for (int i = 0; i < 3; ++i) {
    if (!(sp[i] > 0) || !std::isfinite(sp[i]))
      fail(path, "attribute 'spacing_mm' must be positive");
    if (!std::isfinite(fov[i])) fail(path, "attribute 'fov_mm' must be finite");
    d->meta_.spacing_mm[i] = sp[i];
    d->meta_.fov_mm[i] = fov[i];
  }
  d->meta_.marker = read_string_attr(root, schema::kMarker, path);
  if (!is_known_marker(d->meta_.marker))
    fail(path, fmt::format("attribute 'marker' is '{}', not a marker octbench knows ({}): write "
                           "one of these (`octbench simulate --marker`, `octbench import` writes "
                           "needle)",
                           d->meta_.marker.substr(0, 64), fmt::join(known_markers(), ", ")));
  std::string src = read_string_attr(root, schema::kSource, path);
  d->meta_.source = nlohmann::json::parse(src, nullptr, false);
  if (d->meta_.source.is_discarded()) fail(path, "attribute 'source' is not valid JSON");
  d->meta_.created = read_string_attr(root, schema::kCreated, path, false);
  d->meta_.octbench_version = read_string_attr(root, schema::kVersion, path, false);

  // objects (occlusion)
  if (has_link(f, schema::kObjects)) {
    require_hard_link(f, schema::kObjects, path);
    H5Handle o(H5Dopen2(f, schema::kObjects, H5P_DEFAULT), H5Dclose);
    if (!o.ok()) fail(path, "'/objects' cannot be opened");
    check_storage(o, schema::kObjects, path);
    auto od = dims_of(o);
    if (od.size() != 2 || static_cast<int64_t>(od[0]) != d->n_ || od[1] > 256)
      fail(path, "'/objects' must be uint8 [N, K]");
    std::string names = read_string_attr(o, schema::kNames, path);
    auto j = nlohmann::json::parse(names, nullptr, false);
    if (!j.is_array() || j.size() != od[1])
      fail(path, "'/objects' attribute 'names' must list K names (JSON)");
    for (const auto& x : j) {
      if (!x.is_string())
        fail(path, "'/objects' attribute 'names' must list K names (JSON strings)");
      d->meta_.object_names.push_back(x.get<std::string>());
    }
    Eigen::Matrix<uint8_t, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> m(d->n_, od[1]);
    if (od[1] && H5Dread(o, H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, m.data()) < 0)
      fail(path, "'/objects' cannot be read");
    d->objects_ = m;
  }
  // source file names (imported sets)
  if (has_link(f, schema::kSourceFiles)) {
    require_hard_link(f, schema::kSourceFiles, path);
    H5Handle sf(H5Dopen2(f, schema::kSourceFiles, H5P_DEFAULT), H5Dclose);
    if (!sf.ok()) fail(path, "'/source_files' cannot be opened");
    check_storage(sf, schema::kSourceFiles, path);
    H5Handle t(H5Dget_type(sf), H5Tclose);
    if (H5Tget_class(t) != H5T_STRING || H5Tis_variable_str(t) != 0)
      fail(path, "'/source_files' must hold fixed-length strings");
    const size_t len = H5Tget_size(t);
    auto sd = dims_of(sf);
    if (sd.size() != 1 || static_cast<int64_t>(sd[0]) != d->n_)
      fail(path, fmt::format("'/source_files' must hold one name per volume ({})", d->n_));
    if (len == 0 || len > kMaxSourceFileName)
      fail(path, fmt::format("'/source_files' names of {} bytes: must be 1 to {}", len,
                             kMaxSourceFileName));
    std::vector<char> buf(len * static_cast<size_t>(d->n_));
    H5Handle mt(H5Tcopy(t), H5Tclose);  // the stored type: no charset conversion
    if (H5Dread(sf, mt, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf.data()) < 0)
      fail(path, "'/source_files' cannot be read (corrupted file)");
    d->source_files_.reserve(static_cast<size_t>(d->n_));
    for (int64_t i = 0; i < d->n_; ++i) {
      const char* b = buf.data() + static_cast<size_t>(i) * len;
      std::string name(b, strnlen(b, len));
      if (name.empty() || !is_valid_utf8(name))
        fail(path, fmt::format("'/source_files' entry {} is empty or not valid UTF-8", i));
      d->source_files_.push_back(std::move(name));
    }
  }
  return d;
}

Dataset::~Dataset() {
  H5Lock lock;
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
    throw InputError(
        fmt::format("dataset '{}': volume index {} outside [0, {})", path_, index, n_));
  auto out = torch::empty({meta_.shape[0], meta_.shape[1], meta_.shape[2]}, torch::kUInt8);
  uint8_t* dst = out.data_ptr<uint8_t>();
  const size_t raw = static_cast<size_t>(meta_.shape[0] * meta_.shape[1] * meta_.shape[2]);
  H5Lock lock;
  if (direct_chunks_) {
    // The chunk is read as stored and decoded here, so that its inflated size
    // is bounded by the volume's (HDF5's own deflate filter grows its buffer
    // without limit) and both checksums are checked.
    const hsize_t offset[4] = {static_cast<hsize_t>(index), 0, 0, 0};
    hsize_t stored = 0;
    if (H5Dget_chunk_storage_size(volumes_, offset, &stored) < 0 || stored == 0)
      fail(path_, fmt::format("volume {} is not stored (the file is incomplete)", index));
    if (stored > raw + raw / 8 + 4096)
      fail(path_,
           fmt::format("volume {} claims {} stored bytes for a {}-byte volume (corrupted file)",
                       index, stored, raw));
    std::vector<uint8_t> buf(static_cast<size_t>(stored)), next;
    uint32_t mask = 0;
    if (H5Dread_chunk(volumes_, H5P_DEFAULT, offset, &mask, buf.data()) < 0)
      fail(path_, fmt::format("volume {} cannot be read: its chunk is truncated", index));
    size_t expect = raw;  // the size after each filter, on the way back
    std::vector<size_t> size_at(filters_.size() + 1, raw);
    for (size_t i = 0; i < filters_.size(); ++i) {
      const bool applied = !(mask & (1u << i));
      size_at[i + 1] = size_at[i] + (applied && filters_[i] == H5Z_FILTER_FLETCHER32 ? 4 : 0);
    }
    for (size_t i = filters_.size(); i-- > 0;) {
      if (mask & (1u << i)) continue;  // the writer skipped this filter for this chunk
      expect = size_at[i];
      if (filters_[i] == H5Z_FILTER_DEFLATE) {
        if (!inflate_exact(buf, next, size_at[i + 1]))
          fail(path_, fmt::format("volume {} cannot be read: its compressed data is corrupted or "
                                  "larger than the volume",
                                  index));
        buf.swap(next);
      } else if (filters_[i] == H5Z_FILTER_FLETCHER32) {
        if (buf.size() != expect + 4)
          fail(path_, fmt::format("volume {} has a truncated chunk", index));
        const uint32_t sum = fletcher32(buf.data(), expect);
        const uint8_t* t = buf.data() + expect;
        const uint32_t stored_sum =
            uint32_t(t[0]) | uint32_t(t[1]) << 8 | uint32_t(t[2]) << 16 | uint32_t(t[3]) << 24;
        const uint32_t reversed =
            ((sum & 0x00ff00ffu) << 8) | ((sum >> 8) & 0x00ff00ffu);  // HDF5 < 1.6.3 byte order
        if (stored_sum != sum && stored_sum != reversed)
          fail(path_, fmt::format("volume {} fails its Fletcher-32 checksum (the file is damaged)",
                                  index));
        buf.resize(expect);
      }  // shuffle of 1-byte elements is the identity
    }
    if (buf.size() != raw)
      fail(path_, fmt::format("volume {} decodes to {} bytes, not {}", index, buf.size(), raw));
    std::memcpy(dst, buf.data(), raw);
  } else {
    // contiguous (checked against the file's size at open): read here with pread
    const haddr_t base = H5Dget_offset(volumes_);
    if (base == HADDR_UNDEF) fail(path_, fmt::format("volume {} has no storage", index));
    const int fd = ::open(path_.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) fail(path_, fmt::format("cannot be read again ({})", std::strerror(errno)));
    size_t got = 0;
    const off_t at = static_cast<off_t>(base + static_cast<haddr_t>(index) * raw);
    while (got < raw) {
      const ssize_t r = ::pread(fd, dst + got, raw - got, at + static_cast<off_t>(got));
      if (r <= 0) break;
      got += static_cast<size_t>(r);
    }
    ::close(fd);
    if (got != raw) fail(path_, fmt::format("volume {} is truncated", index));
  }
  if (!crc_.empty()) {
    const uint32_t c =
        static_cast<uint32_t>(crc32(crc32(0L, Z_NULL, 0), dst, static_cast<uInt>(raw)));
    if (c != crc_[static_cast<size_t>(index)])
      fail(path_, fmt::format("volume {} fails its CRC-32 (stored {:08x}, read {:08x}): the file "
                              "is damaged; re-create or "
                              "re-download it",
                              index, crc_[static_cast<size_t>(index)], c));
  }
  return out;
}

}  // namespace octb
