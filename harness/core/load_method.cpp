// Loading a fitted method from a run folder.
#include <fmt/format.h>

#include <filesystem>
#include <fstream>

#include "octbench/error.h"
#include "octbench/method.h"

namespace fs = std::filesystem;

namespace octb {
namespace {

std::string kv_text(const nlohmann::json& obj) {
  std::string s;
  for (auto it = obj.begin(); it != obj.end(); ++it) {
    if (!s.empty()) s += ",";
    s += it.key() + "=" +
         (it.value().is_string() ? it.value().get<std::string>() : it.value().dump());
  }
  return s;
}

}  // namespace

std::pair<torch::Tensor, torch::Tensor> Method::saliency(const Dataset&, int64_t, int64_t, bool) {
  throw InputError(fmt::format(
      "method '{}' has no saliency maps: it is not a network with a differentiable input",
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
  std::map<std::string, ParamValue> mp;
  try {
    if (name == "cnn")
      mp = {{"architecture", cfg.at("architecture").get<std::string>()},
            {"representation", cfg.at("representation").get<std::string>()},
            {"split", cfg.at("split").get<std::string>()},
            {"architecture_params", kv_text(cfg.at("architecture_params"))},
            {"representation_params", kv_text(cfg.at("representation_params"))}};
  } catch (const nlohmann::json::exception& e) {
    throw InputError(
        fmt::format("'{}' is incomplete: {}", (mdir / "method.json").string(), e.what()));
  }
  auto method = make_method(name, mp);  // other methods read their parameters in load()
  method->load(mdir.string());
  return method;
}

}  // namespace octb
