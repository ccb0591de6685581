// Importing real hexapod-labelled volumes (a directory of .npz files).
#include <fmt/format.h>

#include <algorithm>
#include <cstring>
#include <filesystem>

#include "octbench/dataset.h"
#include "octbench/error.h"
#include "octbench/import.h"
#include "octbench/npz.h"
#include "octbench/progress.h"
#include "octbench/representation_ops.h"

namespace octb {

ImportSummary import_npz_dir(const ImportOptions& opt) {
  namespace fs = std::filesystem;
  const auto* a = &opt;
  std::error_code ec;
  if (!fs::is_directory(a->dir, ec))
    throw InputError(fmt::format("import: '{}' is not a directory", a->dir));
  std::vector<std::string> files;
  for (const auto& e : fs::directory_iterator(a->dir))
    if (e.is_regular_file() && e.path().extension() == ".npz") files.push_back(e.path().string());
  std::sort(files.begin(), files.end());
  if (a->limit > 0 && static_cast<int64_t>(files.size()) > a->limit)
    files.resize(static_cast<size_t>(a->limit));
  if (files.empty()) throw InputError(fmt::format("import: no .npz files in '{}'", a->dir));
  const double f0 = a->split[0], f1 = a->split[1], f2 = a->split[2];
  const auto size = a->size;
  const int64_t n = static_cast<int64_t>(files.size());
  DatasetMeta meta;
  meta.shape = size;
  meta.marker = "needle";
  std::array<int64_t, 3> raw{0, 0, 0};
  Eigen::MatrixXd poses(n, 6);
  std::unique_ptr<DatasetWriter> w;
  Progress bar("import", n);
  for (int64_t i = 0; i < n; ++i) {
    auto arrays = read_npz(files[i], {"data", "pos"});
    const auto& d = arrays["data"];
    const auto& p = arrays["pos"];
    if (d.descr != "|u1" || d.shape.size() != 3)
      throw InputError(fmt::format("'{}': 'data' must be uint8 [depth, y, x], is {} with {} dims",
                                   files[i], d.descr, d.shape.size()));
    const bool f8 = p.descr.size() == 3 && p.descr.substr(1) == "f8" &&
                    (p.descr[0] == '<' || p.descr[0] == '>' || p.descr[0] == '=');
    if (!f8 || p.count() != 6)
      throw InputError(fmt::format(
          "'{}': 'pos' must be 6 float64 values (little- or big-endian), is {} values of {}",
          files[i], p.count(), p.descr));
    if (i == 0) {
      raw = {d.shape[0], d.shape[1], d.shape[2]};
      if (a->crop >= raw[0])
        throw InputError(
            fmt::format("--crop-depth {} removes the whole depth {}", a->crop, raw[0]));
      const double dz_mm = a->fov / static_cast<double>(raw[0]);
      meta.fov_mm = {dz_mm * (raw[0] - a->crop), a->fov, a->fov};
      for (int k = 0; k < 3; ++k)
        meta.spacing_mm[k] = meta.fov_mm[k] / static_cast<double>(size[k]);
      meta.source = {{"generator", "octbench import npz"},
                     {"directory", fs::absolute(a->dir).string()},
                     {"files", n},
                     {"raw_shape", raw},
                     {"crop_depth", a->crop},
                     {"split_seed", a->seed},
                     {"split", {f0, f1, f2}},
                     {"first_file", fs::path(files.front()).filename().string()},
                     {"last_file", fs::path(files.back()).filename().string()}};
      w = std::make_unique<DatasetWriter>(a->out, n, meta);
    } else if (d.shape[0] != raw[0] || d.shape[1] != raw[1] || d.shape[2] != raw[2]) {
      throw InputError(fmt::format("'{}': 'data' shape differs from the first file's", files[i]));
    }
    auto t = d.fortran_order ? torch::from_blob(const_cast<uint8_t*>(d.bytes.data()),
                                                {raw[2], raw[1], raw[0]}, torch::kUInt8)
                                   .permute({2, 1, 0})
                             : torch::from_blob(const_cast<uint8_t*>(d.bytes.data()),
                                                {raw[0], raw[1], raw[2]}, torch::kUInt8);
    t = t.slice(0, a->crop);
    auto v = resample_volume(t.contiguous(), size[0], size[1], size[2])
                 .mul_(255.0f)
                 .round_()
                 .to(torch::kUInt8)
                 .contiguous();
    w->write_volume(i, v.data_ptr<uint8_t>());
    // '>f8' (big-endian, which numpy reads and writes) is byte-swapped; '=' is this machine's
    double pv[6];
    for (int k = 0; k < 6; ++k) {
      unsigned char b[8];
      std::memcpy(b, p.bytes.data() + 8 * k, 8);
      if (p.descr[0] == '>') std::reverse(b, b + 8);
      std::memcpy(&pv[k], b, 8);
    }
    for (int k = 0; k < 6; ++k) {
      if (!std::isfinite(pv[k]))
        throw InputError(fmt::format("'{}': 'pos' value {} is not finite", files[i], k));
      poses(i, k) = pv[k];
    }
    bar.update(i + 1);
  }
  bar.finish();
  w->set_poses(poses);
  std::vector<std::string> names;
  for (const auto& f : files) names.push_back(fs::path(f).filename().string());
  w->set_source_files(names);
  for (const auto& [name, idx] : random_split(n, {f0, f1, f2}, a->seed)) w->set_split(name, idx);
  w->commit();
  ImportSummary s;
  s.volumes = n;
  s.raw = raw;
  return s;
}

}  // namespace octb
