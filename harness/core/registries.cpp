// Definitions of the registries (function-local statics: safe to use from
// any static initialiser).
#include <algorithm>

#include "octbench/architecture.h"
#include "octbench/dataset_source.h"
#include "octbench/method.h"
#include "octbench/metric.h"
#include "octbench/reporter.h"
#include "octbench/representation.h"
#include "run_counters.h"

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

const std::string& default_method_name() {
  for (const MethodEntry* e : methods().entries())
    if (e->is_default) return e->name;
  throw InputError(fmt::format(
      "no registered method is the default, so a cell or `train` must name one (methods: {})",
      fmt::join(methods().names(), ", ")));
}

std::vector<std::pair<std::string, MetricColumn>> table_columns(
    const std::vector<std::string>& names) {
  std::vector<std::pair<std::string, MetricColumn>> out;
  if (!names.empty()) {
    for (const auto& n : names) {
      const MetricEntry* e = metrics().find(n);
      MetricColumn c;
      c.label = n;
      out.emplace_back(n, e && e->column ? *e->column : c);
    }
    return out;
  }
  for (const MetricEntry* e : metrics().entries())
    if (e->column) out.emplace_back(e->name, *e->column);
  std::stable_sort(out.begin(), out.end(), [](const auto& a, const auto& b) {
    return a.second.order != b.second.order ? a.second.order < b.second.order : a.first < b.first;
  });
  return out;
}
Registry<ReporterEntry>& reporters() {
  static Registry<ReporterEntry> r("reporter");
  return r;
}
Registry<DatasetSourceEntry>& dataset_sources() {
  static Registry<DatasetSourceEntry> r("dataset source");
  return r;
}

namespace {
template <class Entry>
const std::vector<ParamSpec>* params_of(const Registry<Entry>& r, const std::string& name,
                                        std::string& error) {
  if (const Entry* e = r.find(name)) return &e->params;
  error = r.unknown_message(name);
  return nullptr;
}
}  // namespace

const std::vector<ParamSpec>* component_params(const std::string& registry, const std::string& name,
                                               std::string& error) {
  if (registry == architectures().kind()) return params_of(architectures(), name, error);
  if (registry == representations().kind()) return params_of(representations(), name, error);
  if (registry == methods().kind()) return params_of(methods(), name, error);
  if (registry == metrics().kind()) return params_of(metrics(), name, error);
  if (registry == reporters().kind()) return params_of(reporters(), name, error);
  error = fmt::format(
      "internal: no registry of kind '{}' (kinds: architecture, representation, method, metric, "
      "reporter)",
      registry);
  return nullptr;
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
  ++detail::methods_built;
  const auto& e = methods().at(name);
  return e.create(resolve_params_or_throw(e.params, given, "method '" + name + "'"));
}

std::map<std::string, std::string> method_columns(const MethodEntry& e, const Params& resolved) {
  if (e.columns) return e.columns(resolved);
  return {{"architecture", e.name}, {"representation", ""}, {"split", ""}};
}

std::string method_cell_label(const MethodEntry& e, const Params& resolved,
                              const std::map<std::string, ParamValue>& given) {
  if (e.cell_label) return e.cell_label(resolved, given);
  std::string kv;
  for (const auto& [k, v] : given) kv += (kv.empty() ? "" : ",") + k + "=" + format_value(v);
  return kv.empty() ? e.name : e.name + "[" + kv + "]";
}

nlohmann::json method_config(const std::string& name, const Params& resolved) {
  const MethodEntry* e = methods().find(name);
  return {{"schema_version", 2},
          {"method", name},
          {"params", e ? configuration_json(e->params, resolved) : resolved.to_json()}};
}

std::map<std::string, ParamValue> with_context_defaults(const std::vector<ParamSpec>& specs,
                                                        std::map<std::string, ParamValue> given,
                                                        std::optional<int64_t> lateral_size,
                                                        std::optional<double> width) {
  for (const auto& s : specs) {
    if (s.type != ParamType::Component) continue;
    std::optional<std::pair<std::string, ParamValue>> fill;
    if (s.registry == representations().kind() && lateral_size)
      fill = {"size", ParamValue(*lateral_size)};
    else if (s.registry == architectures().kind() && width)
      fill = {"width", ParamValue(*width)};
    if (!fill) continue;
    std::string name;
    std::map<std::string, ParamValue> sub;
    auto it = given.find(s.name);
    if (it == given.end())
      name = std::get<std::string>(s.default_value);
    else if (auto str = std::get_if<std::string>(&it->second))
      name = *str;
    else if (auto c = as_component(it->second)) {
      name = c->name;
      sub = c->params;
    } else
      continue;  // resolve_params reports it
    std::string error;
    const auto* declared = component_params(s.registry, name, error);
    if (!declared || sub.count(fill->first)) continue;
    bool declares = false;
    for (const auto& p : *declared) declares |= p.name == fill->first;
    if (!declares) continue;
    sub[fill->first] = fill->second;
    given[s.name] = component(name, std::move(sub));
  }
  return given;
}

std::unique_ptr<Representation> make_representation(
    const std::string& name, const std::map<std::string, ParamValue>& given) {
  const auto& e = representations().at(name);
  return e.create(resolve_params_or_throw(e.params, given, "representation '" + name + "'"));
}

}  // namespace octb
