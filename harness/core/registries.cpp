// Definitions of the registries (function-local statics: safe to use from
// any static initialiser).
#include "octbench/architecture.h"
#include "octbench/dataset_source.h"
#include "octbench/method.h"
#include "octbench/metric.h"
#include "octbench/reporter.h"
#include "octbench/representation.h"

namespace octb {

std::vector<std::string>& startup_errors() {
  static std::vector<std::string> errors;
  return errors;
}

Registry<ArchitectureEntry>& architectures() {
  static Registry<ArchitectureEntry> r("architecture");
  return r;
}
Registry<RepresentationEntry>& representations() {
  static Registry<RepresentationEntry> r("representation");
  return r;
}
Registry<MethodEntry>& methods() {
  static Registry<MethodEntry> r("method");
  return r;
}
Registry<MetricEntry>& metrics() {
  static Registry<MetricEntry> r("metric");
  return r;
}
Registry<ReporterEntry>& reporters() {
  static Registry<ReporterEntry> r("reporter");
  return r;
}
Registry<DatasetSourceEntry>& dataset_sources() {
  static Registry<DatasetSourceEntry> r("dataset source");
  return r;
}

const char* to_string(Layout l) {
  switch (l) {
    case Layout::Volume:
      return "volume";
    case Layout::Image:
      return "image";
    case Layout::Slices:
      return "slices";
  }
  return "?";
}

std::vector<int64_t> InputShape::sizes() const {
  std::vector<int64_t> s{channels};
  s.insert(s.end(), spatial.begin(), spatial.end());
  return s;
}

std::string InputShape::str() const {
  std::string s;
  for (auto v : sizes()) {
    if (!s.empty()) s += "x";
    s += std::to_string(v);
  }
  return s + " (" + to_string(layout) + ")";
}

bool ArchitectureEntry::accepts(Layout l) const {
  for (auto x : layouts)
    if (x == l) return true;
  return false;
}

std::vector<ParamSpec> common_architecture_params() {
  return {ParamSpec::real("width", 1.0, 0.05, 4.0,
                          "width multiplier on every layer (1.0 = published widths)")};
}

int64_t count_parameters(const torch::nn::Module& m) {
  int64_t n = 0;
  for (const auto& p : m.parameters())
    if (p.requires_grad()) n += p.numel();
  return n;
}

std::shared_ptr<Network> make_network(const std::string& name, const InputShape& input,
                                      int64_t outputs,
                                      const std::map<std::string, ParamValue>& given) {
  const auto& e = architectures().at(name);
  if (!e.accepts(input.layout)) {
    std::string ok;
    for (auto l : e.layouts) {
      if (!ok.empty()) ok += ", ";
      ok += to_string(l);
    }
    throw InputError(fmt::format("architecture '{}' does not accept {} input (accepts: {})", name,
                                 to_string(input.layout), ok));
  }
  ArchitectureConfig cfg(input, outputs);
  cfg.params = resolve_params_or_throw(e.params, given, "architecture '" + name + "'");
  return e.create(cfg);
}

std::unique_ptr<Method> make_method(const std::string& name,
                                    const std::map<std::string, ParamValue>& given) {
  const auto& e = methods().at(name);
  return e.create(resolve_params_or_throw(e.params, given, "method '" + name + "'"));
}

std::unique_ptr<Representation> make_representation(
    const std::string& name, const std::map<std::string, ParamValue>& given) {
  const auto& e = representations().at(name);
  return e.create(resolve_params_or_throw(e.params, given, "representation '" + name + "'"));
}

}  // namespace octb
