// The "simulate" dataset source: [datasets.NAME.simulate] in a suite
// (docs/suites.md) renders a dataset with the simulator.
#include <fmt/format.h>

#include <array>
#include <cstdio>

#include "octbench/cli.h"
#include "octbench/dataset_source.h"
#include "octbench/error.h"
#include "octbench/source_table.h"
#include "simulator.h"

namespace octb {
namespace {

nlohmann::json resolve_simulate(const nlohmann::json& table, const DatasetSourceContext& ctx,
                                int64_t& volume_size, std::vector<ParamIssue>& issues) {
  SourceTable t(table, issues);
  const std::string marker = t.string("marker", "B");
  if (marker != "A" && marker != "B")
    t.issue("marker", fmt::format("unknown marker '{}' (markers: A, B)", marker));
  int64_t count = t.integer("count", 0);
  std::array<int64_t, 3> split{0, 0, 0};
  const auto* a = table.contains("split") ? &table.at("split") : nullptr;
  if (a && a->is_array() && a->size() == 3) {
    for (size_t i = 0; i < 3; ++i)
      split[i] = (*a)[i].is_number_integer() ? (*a)[i].get<int64_t>() : -1;
  } else {
    t.issue("split", "'split' must be [train, val, test] counts");
  }
  if (count <= 0) count = split[0] + split[1] + split[2];
  if (split[0] + split[1] + split[2] != count || split[0] <= 0 || split[2] <= 0 || split[1] < 0)
    t.issue("split",
            fmt::format(
                "'split' must be non-negative counts summing to count {} with train and test > 0",
                count));
  int64_t size = t.integer("size", 64);
  if (ctx.scale_count && count > 0) {
    const int64_t total = *ctx.scale_count;
    const int64_t tr = split[0] * total / count, va = split[1] * total / count;
    if (split[0] > 0 && split[2] > 0 && (tr <= 0 || total - tr - va <= 0))
      t.issue(
          "split",
          fmt::format(
              "at scale '{}' ({} volumes) 'split' {} / {} / {} leaves {} training and {} test "
              "volumes: both must be > 0 (raise the train and test shares, or the scale's count)",
              ctx.scale, total, split[0], split[1], split[2], tr, total - tr - va));
    split = {tr, va, total - tr - va};
    count = total;
  }
  if (ctx.scale_size) size = *ctx.scale_size;
  const SimulatorOptions defaults("B");
  std::array<int64_t, 3> acq = defaults.acquisition;  // Z, Y, X
  const std::string acq_text = t.string("acquisition", "128x128x512");
  try {
    acq = parse_size(acq_text, "'acquisition'");
  } catch (const InputError& e) {
    t.issue("acquisition", e.what());
  }
  if (size <= 0 || acq[0] % size != 0 || acq[1] % size != 0 || acq[2] % size != 0)
    t.issue("size", fmt::format("'size' {} must divide the acquisition {}x{}x{} (X, Y and Z)", size,
                                acq[2], acq[1], acq[0]));
  volume_size = size;
  nlohmann::json r{{"marker", marker},
                   {"count", count},
                   {"split", split},
                   {"size", size},
                   {"seed", t.integer("seed", 1)},
                   {"occlusion", t.boolean("occlusion", false)}};
  // the field of view and the hexapod's ranges join only when not the paper's,
  // so earlier suites' cache keys hold
  if (acq != defaults.acquisition) r["acquisition"] = acq;
  const auto real = [&](const char* key, double def) {
    const double v = t.real(key, def);
    if (v != def) r[key] = v;
  };
  real("lateral_fov_mm", defaults.fov_mm[2]);
  real("t_xy_mm", defaults.t_xy_mm);
  real("t_z_mm", defaults.t_z_mm);
  real("theta_deg", defaults.theta_deg);
  return r;
}

void write_simulate(const std::string& dataset, const nlohmann::json& s, const std::string& path) {
  SimulatorOptions o(s.at("marker").get<std::string>());
  o.occlusion = s.at("occlusion");
  o.seed = s.at("seed");
  const int64_t size = s.at("size");
  o.stored = {size, size, size};
  apply_task_settings(o, s);
  auto split = s.at("split").get<std::array<int64_t, 3>>();
  fmt::print("simulating dataset '{}' ({} volumes, marker {}, {}^3) into {}\n", dataset,
             s.at("count").get<int64_t>(), o.marker, size, path);
  std::fflush(stdout);
  simulate_dataset(o, s.at("count"), split, path);
}

DatasetSourceEntry simulate_source() {
  DatasetSourceEntry e;
  e.name = "simulate";
  e.help = "render a dataset of marker A or B with the OCT simulator (docs/simulator.md)";
  e.what = "a simulated dataset";
  const SimulatorOptions paper("B");
  e.params = {
      ParamSpec::choice("marker", "B", {"A", "B"}, "the marker"),
      ParamSpec::integer("count", 0, 0, int64_t{1} << 24, "volumes (0: the sum of split)"),
      ParamSpec::string("split", "", "[train, val, test] counts (required)"),
      ParamSpec::integer("size", 64, 1, 128,
                         "stored edge length (divides the acquisition; a scale may "
                         "override it)"),
      ParamSpec::string("acquisition", "128x128x512",
                        "rendered A-scans XxY and depth samples Z; the Telesto's 128x128x512"),
      ParamSpec::real("lateral_fov_mm", paper.fov_mm[2], 0.5, 50,
                      "lateral field of view in mm, both axes; the paper's 10"),
      ParamSpec::real("t_xy_mm", paper.t_xy_mm, 0, 25,
                      "t_x, t_y uniform in ± this, mm; the paper's 5"),
      ParamSpec::real("t_z_mm", paper.t_z_mm, 0, 5, "t_z uniform in ± this, mm; the paper's 1.2"),
      ParamSpec::real("theta_deg", paper.theta_deg, 0, 45,
                      "each angle uniform in ± this, degrees; the paper's 10"),
      ParamSpec::integer("seed", 1, 0, int64_t{1} << 31, "simulator seed"),
      ParamSpec::boolean("occlusion", false,
                         "occluding objects (held-out types in the test split)")};
  e.resolve = resolve_simulate;
  e.write = write_simulate;
  return e;
}

}  // namespace

OCTB_REGISTER_DATASET_SOURCE(simulate_source);

}  // namespace octb
