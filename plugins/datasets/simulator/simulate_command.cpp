// `octbench simulate`: a command the simulator plugin adds to the command line.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <cmath>

#include "octbench/cli.h"
#include "octbench/error.h"
#include "octbench/progress.h"
#include "simulator.h"

namespace octb {
namespace {

std::array<int64_t, 3> parse_split(const std::string& s, int64_t count) {
  double a, b, c;
  if (std::sscanf(s.c_str(), "%lf,%lf,%lf", &a, &b, &c) != 3 || a < 0 || b < 0 || c < 0)
    throw InputError(fmt::format("--split '{}' must be TRAIN,VAL,TEST (counts or fractions)", s));
  if (a + b + c <= 1.0 + 1e-9) {
    if (std::abs(a + b + c - 1.0) > 1e-6)
      throw InputError(fmt::format("--split fractions '{}' must sum to 1", s));
    int64_t tr = std::llround(a * count), va = std::llround(b * count);
    return {tr, va, count - tr - va};
  }
  if (a != std::floor(a) || b != std::floor(b) || c != std::floor(c) ||
      static_cast<int64_t>(a + b + c) != count)
    throw InputError(
        fmt::format("--split counts '{}' must be whole numbers summing to --count {}", s, count));
  return {static_cast<int64_t>(a), static_cast<int64_t>(b), static_cast<int64_t>(c)};
}

}  // namespace

OCTB_CLI_COMMAND(simulate, "simulate OCT acquisitions of marker A or B into an HDF5 dataset")
(CLI::App& sub, const GlobalOptions&) {
  struct Args {
    std::string marker = "A", split = "0.8,0.1,0.1", out, size = "64x64x64", preset,
                acquisition = "128x128x512";
    // the paper's task unless a flag says otherwise
    const SimulatorOptions paper{"A"};
    double lateral_fov_mm = paper.fov_mm[2], t_xy_mm = paper.t_xy_mm, t_z_mm = paper.t_z_mm,
           theta_deg = paper.theta_deg;
    bool occlusion = false, no_speckle = false;
    int64_t count = 0;
    uint64_t seed = 1;
  };
  auto a = std::make_shared<Args>();
  sub.add_option("--marker", a->marker, "A (POM prism) or B (resin with inner structure)")
      ->check(CLI::IsMember({"A", "B"}));
  sub.add_flag("--occlusion", a->occlusion,
               "add occluding objects (test split: held-out object types)");
  sub.add_option("--count", a->count, "number of acquisitions")
      ->check(CLI::Range(int64_t{1}, int64_t{1} << 24));
  sub.add_option("--split", a->split, "TRAIN,VAL,TEST as counts or fractions");
  sub.add_option("--preset", a->preset,
                 "paper set sizes: markerA, markerB (5850/900/900), occlusion (15000/0/2875)")
      ->check(CLI::IsMember({"markerA", "markerB", "occlusion"}));
  sub.add_option("--seed", a->seed, "random seed");
  sub.add_option("--size", a->size, "stored size XxYxZ (divides 128x128x512)");
  sub.add_option("--out", a->out, "output .h5 file")->required();
  sub.add_flag("--no-speckle", a->no_speckle, "noise-free mean intensity (for tests)");
  sub.add_option("--acquisition", a->acquisition,
                 "rendered A-scans XxY and depth samples Z (the Telesto's 128x128x512; --size "
                 "must divide it)");
  sub.add_option("--lateral-fov", a->lateral_fov_mm,
                 "lateral field of view in mm, both axes (the paper's 10)")
      ->check(CLI::Range(0.5, 50.0));
  sub.add_option("--t-xy", a->t_xy_mm, "lateral hexapod range: t_x, t_y uniform in ± this, mm (5)")
      ->check(CLI::Range(0.0, 25.0));
  sub.add_option("--t-z", a->t_z_mm, "axial hexapod range: t_z uniform in ± this, mm (1.2)")
      ->check(CLI::Range(0.0, 5.0));
  sub.add_option("--theta", a->theta_deg, "each angle uniform in ± this, degrees (10)")
      ->check(CLI::Range(0.0, 45.0));
  return [a] {
    SimulatorOptions o(a->marker);
    int64_t count = a->count;
    std::array<int64_t, 3> split{0, 0, 0};
    if (!a->preset.empty()) {
      if (a->preset == "occlusion") {
        o.marker = "B";
        o.occlusion = true;
        split = {15000, 0, 2875};
      } else {
        o.marker = a->preset == "markerA" ? "A" : "B";
        split = {5850, 900, 900};
      }
      const int64_t paper = split[0] + split[1] + split[2];
      if (count == 0) count = paper;
      const int64_t tr = split[0] * count / paper, va = split[1] * count / paper;
      split = {tr, va, count - tr - va};
    } else {
      if (count == 0) throw InputError("simulate: give --count N or --preset");
      split = parse_split(a->split, count);
    }
    o.occlusion = o.occlusion || a->occlusion;
    o.seed = a->seed;
    o.stored = parse_size(a->size, "--size");
    apply_task_settings(o, {{"acquisition", parse_size(a->acquisition, "--acquisition")},
                            {"lateral_fov_mm", a->lateral_fov_mm},
                            {"t_xy_mm", a->t_xy_mm},
                            {"t_z_mm", a->t_z_mm},
                            {"theta_deg", a->theta_deg}});
    o.speckle = !a->no_speckle;
    Progress bar("simulate", count);
    const auto t0 = std::chrono::steady_clock::now();
    simulate_dataset(o, count, split, a->out, [&](int64_t d, int64_t) { bar.update(d); });
    bar.finish();
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    fmt::print(
        "wrote {} ({} volumes, marker {}{}, split {}/{}/{}) in {:.1f}s: {:.1f} acquisitions/s\n",
        a->out, count, o.marker, o.occlusion ? " with occlusion" : "", split[0], split[1], split[2],
        s, count / s);
    return 0;
  };
}

}  // namespace octb
