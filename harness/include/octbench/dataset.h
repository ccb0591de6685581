// The dataset file (docs/dataset-format.md): HDF5 with
//   /volumes  uint8 [N, Z, Y, X], one volume per chunk, deflate + Fletcher-32
//   /poses    float64 [N, 6]  t_x, t_y, t_z (mm), θ_x, θ_y, θ_z (deg), hexapod frame
//   /splits/train|val|test  int64 indices
//   /objects  uint8 [N, K] (occlusion sets only): object type k present in volume n;
//             attribute "names" lists the K types
//   /source_files  fixed-length strings [N] (imported sets only): the file each
//             volume came from, relative to the imported directory
// Root attributes: schema_version, spacing_mm [3] (z, y, x), fov_mm [3],
// marker, source (JSON), created, octbench_version.
#pragma once
#include <torch/torch.h>

#include <Eigen/Dense>
#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace octb {

class AtomicFile;

/// Version 2 adds /volume_crc32 (uint32 [N], zlib's CRC-32 of each volume's
/// bytes) and stores string attributes as fixed-length strings. Version 1 files
/// are refused with the fix (re-create them).
constexpr int kDatasetSchemaVersion = 2;
/// Largest single volume the reader allocates.
constexpr int64_t kMaxVolumeBytes = int64_t{1} << 30;
/// Longest name /source_files may hold per volume.
constexpr size_t kMaxSourceFileName = 1024;
/// Largest size a single dataset array may claim before the reader refuses it.
constexpr int64_t kMaxDatasetBytes = int64_t{64} << 30;

/// The markers a dataset may name: "A" and "B" (the paper's, simulated) and
/// "needle" (imported OCT needle volumes). The reader and the writer refuse
/// any other, naming the file and these.
const std::vector<std::string>& known_markers();
bool is_known_marker(const std::string& marker);

struct DatasetMeta {
  std::array<int64_t, 3> shape{0, 0, 0};      // Z, Y, X
  std::array<double, 3> spacing_mm{0, 0, 0};  // z, y, x
  std::array<double, 3> fov_mm{0, 0, 0};
  std::string marker;                                // "A", "B", "needle", ...
  nlohmann::json source = nlohmann::json::object();  // simulator parameters or import provenance
  std::string created;
  std::string octbench_version;
  std::vector<std::string> object_names;  // occlusion sets
};

/// A validated, read-only dataset. Opening checks everything that can be
/// checked without reading every volume (rank, dims, dtype, sizes, finite
/// labels, splits in range and disjoint, schema); volume reads verify their
/// chunk checksum. Every error names the file. Reads are thread-safe.
class Dataset {
 public:
  static std::shared_ptr<Dataset> open(const std::string& path);
  ~Dataset();

  const std::string& path() const { return path_; }
  int64_t size() const { return n_; }
  const DatasetMeta& meta() const { return meta_; }
  /// uint8 [Z, Y, X]
  torch::Tensor volume(int64_t index) const;
  /// [N, 6]
  const Eigen::MatrixXd& poses() const { return poses_; }
  /// "train", "val", "test" (missing splits are empty)
  const std::vector<int64_t>& split(const std::string& name) const;
  /// [N, K] presence of object types (empty matrix when not an occlusion set)
  const Eigen::Matrix<uint8_t, Eigen::Dynamic, Eigen::Dynamic>& objects() const { return objects_; }
  /// Per-volume CRC-32 of the stored bytes (/volume_crc32), checked on every read.
  const std::vector<uint32_t>& volume_crc32() const { return crc_; }
  /// The file each volume was imported from (/source_files); empty for
  /// simulated sets and for files imported before it was recorded.
  const std::vector<std::string>& source_files() const { return source_files_; }

 private:
  Dataset() = default;
  static std::shared_ptr<Dataset> open_impl(const std::string& path);
  static void preflight_in_child(const std::string& path);
  std::string path_;
  int64_t n_ = 0;
  DatasetMeta meta_;
  Eigen::MatrixXd poses_;
  std::map<std::string, std::vector<int64_t>> splits_;
  Eigen::Matrix<uint8_t, Eigen::Dynamic, Eigen::Dynamic> objects_;
  int64_t file_ = -1, volumes_ = -1;
  std::vector<int> filters_;    // /volumes' filter pipeline, in write order
  bool direct_chunks_ = false;  // decode chunks here (bounded, both checksums)
  std::vector<uint32_t> crc_;   // per-volume CRC-32 (schema 2)
  std::vector<std::string> source_files_;
};

/// Writes a dataset to `<path>.partial-<pid>` and renames it to `path` on
/// commit(). Destroyed without commit, it removes the partial file, so an
/// interrupted writer never leaves a half-written dataset under `path`.
class DatasetWriter {
 public:
  DatasetWriter(std::string path, int64_t count, const DatasetMeta& meta);
  ~DatasetWriter();
  DatasetWriter(const DatasetWriter&) = delete;
  DatasetWriter& operator=(const DatasetWriter&) = delete;

  /// data: Z*Y*X bytes, C order. Thread-safe (serialised). Throws Preempted once
  /// a preemption signal was taken (preemption.h); the destructor then removes
  /// the partial file.
  void write_volume(int64_t index, const uint8_t* data);
  void set_poses(const Eigen::MatrixXd& poses);
  void set_split(const std::string& name, const std::vector<int64_t>& indices);
  void set_objects(const Eigen::Matrix<uint8_t, Eigen::Dynamic, Eigen::Dynamic>& present);
  /// One name per volume (at most kMaxSourceFileName bytes of UTF-8 each).
  void set_source_files(const std::vector<std::string>& names);
  /// Flushes, closes and renames into place. Throws if any volume was not written.
  void commit();

 private:
  std::string path_, tmp_;
  int64_t n_;
  DatasetMeta meta_;
  std::vector<bool> written_;
  std::vector<uint32_t> crc_;
  int64_t file_ = -1, volumes_ = -1;
  bool committed_ = false;
  std::unique_ptr<class AtomicFile> out_;
  bool close();
};

/// Seeded random split of 0..n-1 into fractions (train, val, test) summing to 1.
std::map<std::string, std::vector<int64_t>> random_split(int64_t n, std::array<double, 3> fractions,
                                                         uint64_t seed);

}  // namespace octb
