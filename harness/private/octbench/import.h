// Importing real hexapod-labelled OCT volumes into a dataset file.
#pragma once
#include <array>
#include <cstdint>
#include <string>

namespace octb {

struct ImportOptions {
  ImportOptions(std::string dir, std::string out) : dir(std::move(dir)), out(std::move(out)) {}
  std::string dir, out;  // directory of .npz files; dataset written (atomically)
  std::array<double, 3> split{0.6, 0.2, 0.2};  // train, val, test fractions (seeded random split)
  uint64_t seed = 1;
  int64_t crop = 8;                         // depth samples dropped at the top (probe artefact)
  int64_t limit = 0;                        // 0: every file; else the first N by name
  std::array<int64_t, 3> size{64, 64, 64};  // stored Z, Y, X after cropping and area resampling
  double fov = 3.0;                         // lateral and raw depth field of view, mm
};

struct ImportSummary {
  int64_t volumes = 0;
  std::array<int64_t, 3> raw{0, 0, 0};  // Z, Y, X of the files
};

/// Reads every .npz ('data' uint8 depth-first in C or Fortran order, 'pos' six
/// float64) of opt.dir, sorted by name; any bad file is an InputError naming it.
ImportSummary import_npz_dir(const ImportOptions& opt);

}  // namespace octb
