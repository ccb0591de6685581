// `octbench track`: the relative transform between two volumes' predicted poses.
#include <fmt/format.h>

#include <CLI/CLI.hpp>

#include "octbench/cli.h"
#include "octbench/dataset.h"
#include "octbench/error.h"
#include "octbench/method.h"
#include "octbench/tracking.h"

namespace octb {

namespace {

struct VolumeRef {
  std::string file;
  int64_t index = 0;
};

VolumeRef parse_ref(const std::string& s) {
  const auto colon = s.rfind(':');
  VolumeRef r;
  if (colon == std::string::npos || colon == 0 || colon + 1 == s.size())
    throw InputError(fmt::format("'{}' must be FILE.h5:INDEX (a dataset and a volume index)", s));
  r.file = s.substr(0, colon);
  try {
    size_t used = 0;
    r.index = std::stoll(s.substr(colon + 1), &used);
    if (used != s.size() - colon - 1) throw std::invalid_argument("trailing");
  } catch (const std::exception&) {
    throw InputError(
        fmt::format("'{}': the volume index '{}' is not an integer", s, s.substr(colon + 1)));
  }
  return r;
}

}  // namespace

OCTB_CLI_COMMAND(track,
                 "relative 4x4 transform between two volumes' predicted poses (A.h5:I B.h5:J)")
(CLI::App& sub, const GlobalOptions&) {
  struct Args {
    std::string model, a, b;
    bool json = false;
  };
  auto a = std::make_shared<Args>();
  sub.add_option("--model", a->model,
                 "run folder with a trained model (octbench train, or a suite cell)")
      ->required();
  sub.add_option("from", a->a, "first volume, FILE.h5:INDEX")->required();
  sub.add_option("to", a->b, "second volume, FILE.h5:INDEX")->required();
  sub.add_flag("--json", a->json, "print JSON instead of text");
  return [a] {
    auto method = load_trained_method(a->model);
    auto predict = [&](const VolumeRef& r) {
      auto d = Dataset::open(r.file);
      if (r.index < 0 || r.index >= d->size())
        throw InputError(
            fmt::format("'{}': volume index {} outside [0, {})", r.file, r.index, d->size()));
      const Predictions pred = method->predict(*d, {r.index});
      if (!pred.failures.empty())
        throw InputError(fmt::format("'{}' volume {}: the method could not handle it ({})", r.file,
                                     r.index, pred.failures.front().reason));
      Eigen::Matrix<double, 6, 1> p = pred.poses.row(0).transpose();
      return p;
    };
    const VolumeRef ra = parse_ref(a->a), rb = parse_ref(a->b);
    const auto pa = predict(ra), pb = predict(rb);
    const auto m = relative_motion(pa, pb);
    if (a->json) {
      nlohmann::json j{
          {"from", {{"volume", a->a}, {"pose", std::vector<double>(pa.data(), pa.data() + 6)}}},
          {"to", {{"volume", a->b}, {"pose", std::vector<double>(pb.data(), pb.data() + 6)}}},
          {"translation_mm", {m.translation_mm.x(), m.translation_mm.y(), m.translation_mm.z()}},
          {"axis", {m.axis.x(), m.axis.y(), m.axis.z()}},
          {"angle_deg", m.angle_deg}};
      nlohmann::json rows = nlohmann::json::array();
      for (int i = 0; i < 4; ++i)
        rows.push_back({m.matrix(i, 0), m.matrix(i, 1), m.matrix(i, 2), m.matrix(i, 3)});
      j["matrix"] = rows;
      fmt::print("{}\n", j.dump(2));
      return 0;
    }
    fmt::print("pose {}: t = ({:.4f}, {:.4f}, {:.4f}) mm, θ = ({:.4f}, {:.4f}, {:.4f})°\n", a->a,
               pa(0), pa(1), pa(2), pa(3), pa(4), pa(5));
    fmt::print("pose {}: t = ({:.4f}, {:.4f}, {:.4f}) mm, θ = ({:.4f}, {:.4f}, {:.4f})°\n", a->b,
               pb(0), pb(1), pb(2), pb(3), pb(4), pb(5));
    fmt::print("relative transform T = T_to · T_from⁻¹ (mm):\n");
    for (int i = 0; i < 4; ++i)
      fmt::print("  [{:>10.6f} {:>10.6f} {:>10.6f} {:>10.4f}]\n", m.matrix(i, 0), m.matrix(i, 1),
                 m.matrix(i, 2), m.matrix(i, 3));
    fmt::print("translation ({:.4f}, {:.4f}, {:.4f}) mm, |t| = {:.4f} mm\n", m.translation_mm.x(),
               m.translation_mm.y(), m.translation_mm.z(), m.translation_mm.norm());
    fmt::print("rotation {:.4f}° about axis ({:.4f}, {:.4f}, {:.4f})\n", m.angle_deg, m.axis.x(),
               m.axis.y(), m.axis.z());
    return 0;
  };
}

}  // namespace octb
