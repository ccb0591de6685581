// Loading a fitted method from a run folder.
#include <fmt/format.h>

#include <filesystem>
#include <fstream>

#include "octbench/error.h"
#include "octbench/method.h"

namespace fs = std::filesystem;

namespace octb {
namespace {

// "k=v,k=v" (a schema-1 parameter list) typed by `specs`.
std::map<std::string, ParamValue> kv_list(const std::vector<ParamSpec>& specs,
                                          const std::string& text) {
  std::vector<std::string> kv;
  size_t start = 0;
  while (start < text.size()) {
    size_t end = text.find(',', start);
    if (end == std::string::npos) end = text.size();
    if (end > start) kv.push_back(text.substr(start, end - start));
    start = end + 1;
  }
  return parse_param_assignments(specs, kv);
}

std::string scalar_text(const nlohmann::json& v) {
  return v.is_string() ? v.get<std::string>() : v.dump();
}

}  // namespace

std::map<std::string, ParamValue> schema1_params(const std::string& method,
                                                 const nlohmann::json& flat) {
  const MethodEntry& e = methods().at(method);
  std::vector<std::string> kv;
  std::map<std::string, ParamValue> out;
  for (const auto& s : e.params) {
    if (s.type == ParamType::Component) {
      if (!flat.contains(s.name) || !flat[s.name].is_string()) continue;
      const std::string name = flat[s.name].get<std::string>();
      std::string error;
      const auto* specs = component_params(s.registry, name, error);
      std::map<std::string, ParamValue> sub;
      const std::string list = s.name + "_params";
      if (specs && flat.contains(list)) {
        if (flat[list].is_string())
          sub = kv_list(*specs, flat[list].get<std::string>());
        else if (flat[list].is_object())
          sub = params_from_json(flat[list], list);
      }
      out[s.name] = component(name, std::move(sub));
    } else if (flat.contains(s.name) && !flat[s.name].is_object()) {
      kv.push_back(s.name + "=" + scalar_text(flat[s.name]));
    }
  }
  if (flat.contains("method_params") && flat["method_params"].is_string())
    for (auto& [k, v] : kv_list(e.params, flat["method_params"].get<std::string>())) out[k] = v;
  for (auto& [k, v] : parse_param_assignments(e.params, kv)) out[k] = v;
  return out;
}

std::pair<torch::Tensor, torch::Tensor> Method::saliency(const Dataset&, int64_t, int64_t, bool) {
  throw InputError(fmt::format(
      "method '{}' has no saliency maps: it is not a network with a differentiable input",
      config().value("method", std::string("?"))));
}

torch::jit::Module Method::to_torchscript(const std::array<int64_t, 3>&) const {
  throw InputError(fmt::format(
      "method '{}' cannot be exported to TorchScript (only the cnn method's networks can)",
      config().value("method", std::string("?"))));
}

std::unique_ptr<Method> load_trained_method(const std::string& run_dir) {
  const fs::path mdir = fs::path(run_dir) / "model";
  std::ifstream f(mdir / "method.json");
  if (!f)
    throw InputError(
        fmt::format("'{}' holds no trained model (model/method.json is missing)", run_dir));
  auto cfg = nlohmann::json::parse(f, nullptr, false);
  if (cfg.is_discarded() || !cfg.contains("method") || !cfg["method"].is_string())
    throw InputError(
        fmt::format("'{}' is not a valid method.json", (mdir / "method.json").string()));
  const std::string name = cfg.at("method");
  const std::string where = (mdir / "method.json").string();
  std::map<std::string, ParamValue> mp;
  try {
    // schema 2 (and zhang_woern's schema 1): the resolved tree under "params";
    // schema 1 of other methods: the parameters flat, components as NAME and NAME_params
    if (cfg.contains("params") && cfg["params"].is_object())
      mp = params_from_json(cfg["params"], where + ": params");
    else
      mp = schema1_params(name, cfg);
  } catch (const nlohmann::json::exception& e) {
    throw InputError(fmt::format("'{}' is incomplete: {}", where, e.what()));
  }
  std::unique_ptr<Method> method;
  try {
    method = make_method(name, mp);
  } catch (const InputError& e) {
    throw InputError(fmt::format("'{}': {}", where, e.what()));
  }
  method->load(mdir.string());
  return method;
}

}  // namespace octb
