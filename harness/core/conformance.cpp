#include "octbench/conformance.h"

#include <fmt/format.h>
#include <torch/torch.h>

#include <sstream>

#include "octbench/architecture.h"
#include "octbench/dataset_source.h"
#include "octbench/metric.h"
#include "octbench/reporter.h"
#include "octbench/representation.h"
#include "octbench/run_results.h"
#include "octbench/safe_path.h"

namespace octb {
namespace {

template <class Entry>
void check_common(const Entry& e, const char* kind, std::vector<std::string>& out) {
  if (!is_identifier(e.name))
    out.push_back(fmt::format("{} '{}': the name is not a plain identifier ({})", kind, e.name,
                              identifier_rule()));
  if (e.help.empty() || e.help.find('\n') != std::string::npos)
    out.push_back(fmt::format("{} '{}': help must be one non-empty line", kind, e.name));
  for (const auto& p : e.params)
    if (p.help.empty())
      out.push_back(fmt::format("{} '{}': parameter '{}' has no help text", kind, e.name, p.name));
}

template <class Entry>
std::vector<const Entry*> selected(const Registry<Entry>& reg, const std::string& prefix) {
  std::vector<const Entry*> v;
  for (const Entry* e : reg.entries())
    if (e->origin.rfind(prefix, 0) == 0) v.push_back(e);
  return v;
}

InputShape small_input(Layout l) {
  if (l == Layout::Image) return {Layout::Image, 2, {32, 32}};
  if (l == Layout::Slices) return {Layout::Slices, 3, {8, 32, 32}};
  return {Layout::Volume, 1, {8, 32, 32}};
}

bool finite(const torch::Tensor& t) { return torch::isfinite(t).all().item<bool>(); }

}  // namespace

std::vector<std::string> check_conformance(const std::string& prefix) {
  std::vector<std::string> out;
  torch::NoGradGuard ng;
  torch::manual_seed(1);
  for (const ArchitectureEntry* e : selected(architectures(), prefix)) {
    check_common(*e, "architecture", out);
    if (!e->create) {
      out.push_back(fmt::format("architecture '{}': no create function", e->name));
      continue;
    }
    if (e->layouts.empty())
      out.push_back(fmt::format("architecture '{}': declares no input layout", e->name));
    if (e->from_file) continue;  // built from a user's file: tests/test_torchscript checks it
    for (Layout l : e->layouts) {
      const InputShape in = small_input(l);
      const std::string where = fmt::format("architecture '{}' on {}", e->name, in.str());
      try {
        auto net = make_network(e->name, in, 3, {{"width", 0.25}});
        if (count_parameters(*net) <= 0) out.push_back(where + ": the network has no parameters");
        auto sizes = in.sizes();
        sizes.insert(sizes.begin(), 2);
        net->train();
        auto y = net->forward(torch::rand(sizes));
        if (y.dim() != 2 || y.size(0) != 2 || y.size(1) != 3)
          out.push_back(fmt::format("{}: forward gave {} for 2 samples and 3 outputs, not [2, 3]",
                                    where, fmt::join(y.sizes().vec(), "x")));
        else if (!finite(y))
          out.push_back(where + ": forward gave non-finite outputs");
        net->eval();
        sizes[0] = 1;
        auto y1 = net->forward(torch::rand(sizes));
        if (y1.dim() != 2 || y1.size(0) != 1)
          out.push_back(where + ": forward of one sample in eval mode is not [1, 3]");
      } catch (const std::exception& ex) {
        out.push_back(where + ": " + ex.what());
      }
    }
  }
  for (const RepresentationEntry* e : selected(representations(), prefix)) {
    check_common(*e, "representation", out);
    try {
      auto r = make_representation(e->name);
      const VolumeShape stored{64, 64, 64};
      const InputShape want = r->output_shape(stored);
      auto v = torch::randint(0, 256, {64, 64, 64}, torch::kUInt8);
      auto x = r->compute(v);
      if (x.sizes().vec() != want.sizes())
        out.push_back(fmt::format("representation '{}': compute gave {}, output_shape says {}",
                                  e->name, fmt::join(x.sizes().vec(), "x"), want.str()));
      if (x.scalar_type() != torch::kFloat32)
        out.push_back(fmt::format("representation '{}': compute must return float32", e->name));
      else if (!finite(x))
        out.push_back(fmt::format("representation '{}': non-finite values", e->name));
      if (want.layout != e->layout)
        out.push_back(
            fmt::format("representation '{}': output_shape's layout is not the entry's", e->name));
    } catch (const std::exception& ex) {
      out.push_back(fmt::format("representation '{}': {}", e->name, ex.what()));
    }
  }
  for (const MetricEntry* e : selected(metrics(), prefix)) {
    check_common(*e, "metric", out);
    if (!e->compute) {
      out.push_back(fmt::format("metric '{}': no compute function", e->name));
      continue;
    }
    try {
      const Eigen::MatrixXd t = Eigen::MatrixXd::Random(20, 3), p = Eigen::MatrixXd::Random(20, 3);
      const auto v = e->compute(p, t);
      if (!std::isfinite(v.mean) || !std::isfinite(v.std))
        out.push_back(fmt::format("metric '{}': non-finite on random data", e->name));
      e->compute(t, t);  // a perfect prediction must not throw
    } catch (const std::exception& ex) {
      out.push_back(fmt::format("metric '{}': {}", e->name, ex.what()));
    }
  }
  for (const ReporterEntry* e : selected(reporters(), prefix)) {
    check_common(*e, "reporter", out);
    try {
      // reporters get an aggregated run (write_run_reports aggregates first)
      RunRecord run;
      run.suite = "conformance";
      aggregate_run(run);
      std::ostringstream s;
      e->create()->report(run, s);
    } catch (const std::exception& ex) {
      out.push_back(
          fmt::format("reporter '{}': an aggregated run without cells: {}", e->name, ex.what()));
    }
  }
  for (const DatasetSourceEntry* e : selected(dataset_sources(), prefix)) {
    check_common(*e, "dataset source", out);
    if (!e->resolve || (!e->write && !e->existing))
      out.push_back(fmt::format(
          "dataset source '{}': resolve must be set, and write (or existing, for a source that "
          "names a file that is already there)",
          e->name));
  }
  return out;
}

}  // namespace octb
