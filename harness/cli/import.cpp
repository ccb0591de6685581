// `octbench import npz DIR`: real hexapod-labelled volumes into a dataset file.
#include "octbench/import.h"

#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <filesystem>

#include "octbench/cli.h"
#include "octbench/dataset.h"
#include "octbench/error.h"
#include "octbench/representation_ops.h"

namespace octb {

OCTB_CLI_COMMAND(import, "import real OCT volumes (a directory of .npz files) into an HDF5 dataset")
(CLI::App& sub, const GlobalOptions&) {
  struct Args {
    std::string dir, out, split = "0.6,0.2,0.2", size = "64x64x64";
    uint64_t seed = 1;
    int64_t crop = 8, limit = 0;
    double fov = 3.0;
  };
  auto a = std::make_shared<Args>();
  auto* npz = sub.add_subcommand(
      "npz", "directory of .npz files with 'data' (uint8, depth first) and 'pos' (6 values)");
  sub.require_subcommand(1);
  npz->add_option("dir", a->dir, "directory of .npz files")->required();
  npz->add_option("--out", a->out, "output .h5 file")->required();
  npz->add_option("--split", a->split, "TRAIN,VAL,TEST fractions (seeded random split)");
  npz->add_option("--seed", a->seed, "split seed");
  npz->add_option("--crop-depth", a->crop, "depth samples to drop at the top (probe artefact)")
      ->check(CLI::Range(0, 4096));
  npz->add_option("--size", a->size, "stored size XxYxZ after cropping and area resampling");
  npz->add_option("--limit", a->limit, "import only the first N files (sorted by name)")
      ->check(CLI::NonNegativeNumber);
  npz->add_option("--fov-mm", a->fov,
                  "lateral and depth field of view in mm (needle data: about 3)");
  return [a] {
    namespace fs = std::filesystem;
    double f0, f1, f2;
    if (std::sscanf(a->split.c_str(), "%lf,%lf,%lf", &f0, &f1, &f2) != 3)
      throw InputError(fmt::format("--split '{}' must be TRAIN,VAL,TEST fractions", a->split));
    ImportOptions o(a->dir, a->out);
    o.split = {f0, f1, f2};
    o.seed = a->seed;
    o.crop = a->crop;
    o.limit = a->limit;
    o.size = parse_size(a->size, "--size");
    o.fov = a->fov;
    const auto size = o.size;
    auto r = import_npz_dir(o);
    const auto& raw = r.raw;
    const int64_t n = r.volumes;
    fmt::print("wrote {} ({} volumes from {}, {}x{}x{} -> {}x{}x{})\n", a->out, n, a->dir, raw[2],
               raw[1], raw[0] - a->crop, size[2], size[1], size[0]);
    return 0;
  };
}

}  // namespace octb
