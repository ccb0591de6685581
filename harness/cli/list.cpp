// `octbench list`: every registry's keys with help text and parameters.
#include "list.h"

#include <fmt/format.h>
#include <torch/torch.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdlib>
#include <iostream>
#include <nlohmann/json.hpp>
#include <thread>

#include "octbench/architecture.h"
#include "octbench/cli.h"
#include "octbench/dataset_source.h"
#include "octbench/error.h"
#include "octbench/layers.h"
#include "octbench/method.h"
#include "octbench/metric.h"
#include "octbench/plugin_loader.h"
#include "octbench/provenance.h"
#include "octbench/reporter.h"
#include "octbench/representation.h"
#include "octbench/training_settings.h"

namespace octb {

namespace {

// ---- list ------------------------------------------------------------------

InputShape default_input_for(const ArchitectureEntry& e) {
  if (e.accepts(Layout::Volume)) return {Layout::Volume, 1, {16, 64, 64}};
  if (e.accepts(Layout::Image)) return {Layout::Image, 1, {64, 64}};
  return {Layout::Slices, 3, {16, 64, 64}};
}

template <class Entry>
nlohmann::json entry_json(const Entry& e) {
  nlohmann::json params = nlohmann::json::array();
  for (const auto& p : e.params) params.push_back(to_json(p));
  return {{"name", e.name}, {"help", e.help}, {"origin", e.origin}, {"params", params}};
}

template <class Entry, class Extra>
void list_kind(const Registry<Entry>& reg, const std::string& key, bool show_params, bool json,
               nlohmann::json& out, Extra extra) {
  if (json) {
    nlohmann::json arr = nlohmann::json::array();
    for (const Entry* e : reg.entries()) {
      auto j = entry_json(*e);
      extra(*e, j);
      arr.push_back(j);
    }
    out[key] = arr;
    return;
  }
  auto entries = reg.entries();
  std::cout << fmt::format("{} ({}):\n", key, entries.size());
  for (const Entry* e : entries) {
    nlohmann::json j;
    extra(*e, j);
    std::string tail;
    if (j.contains("layouts")) {
      std::string ls;
      for (const auto& l : j["layouts"]) {
        if (!ls.empty()) ls += ",";
        ls += l.get<std::string>();
      }
      tail += " [" + ls + "]";
    }
    if (j.contains("parameter_count"))
      tail += fmt::format(" [{} parameters]", j["parameter_count"].get<int64_t>());
    if (j.is_object() && j.value("from_file", false)) tail += " [parameters: its file's]";
    if (j.contains("flops") && j["flops"].contains("volume"))
      tail +=
          fmt::format(" [{:.2f} GFLOP at {}]", j["flops"]["volume"]["flops"].get<int64_t>() / 1e9,
                      j["flops"]["volume"]["input"].get<std::string>());
    std::cout << fmt::format("  {:<14} {}{}\n", e->name, e->help, tail);
    if (show_params) {
      for (const auto& p : e->params) {
        std::string range;
        if (p.min && p.max) range = fmt::format(" [{:g}, {:g}]", *p.min, *p.max);
        if (!p.choices.empty()) {
          range = " {";
          for (size_t i = 0; i < p.choices.size(); ++i) range += (i ? "|" : "") + p.choices[i];
          range += "}";
        }
        if (p.type == ParamType::Component)
          range = fmt::format(" {{any {}: `octbench list {}s --params`}}", p.registry, p.registry);
        std::cout << fmt::format("      {:<14} {:<6} = {:<10}{}  {}\n", p.name, to_string(p.type),
                                 format_value(p.default_value), range, p.help);
      }
      std::cout << fmt::format("      from {}\n", e->origin);
    }
  }
}

std::string normalise_kind(std::string k) {
  if (!k.empty() && k.back() == 's') k.pop_back();
  if (k == "architecture" || k == "arch") return "architectures";
  if (k == "representation" || k == "repr") return "representations";
  if (k == "method") return "methods";
  if (k == "metric") return "metrics";
  if (k == "reporter") return "reporters";
  if (k == "dataset" || k == "source" || k == "dataset_source") return "datasets";
  if (k == "command") return "commands";
  if (k == "training" || k == "training_setting" || k == "setting") return "training";
  return "";
}

}  // namespace

int run_list(const std::string& kind_arg, bool show_params, bool json, bool counts, bool flops) {
  std::string kind = kind_arg.empty() ? "" : normalise_kind(kind_arg);
  if (!kind_arg.empty() && kind.empty())
    throw InputError(fmt::format(
        "list: unknown kind '{}' (kinds: architectures, representations, methods, metrics, "
        "reporters, datasets, training, commands)",
        kind_arg));
  auto want = [&](const char* k) { return kind.empty() || kind == k; };
  nlohmann::json out{{"schema_version", 1}, {"octbench_version", octbench_version()}};
  auto none = [](const auto&, nlohmann::json&) {};
  if (want("architectures"))
    list_kind(architectures(), "architectures", show_params, json, out,
              [&](const ArchitectureEntry& e, nlohmann::json& j) {
                nlohmann::json ls = nlohmann::json::array();
                for (auto l : e.layouts) ls.push_back(to_string(l));
                j["layouts"] = ls;
                if (e.from_file) {  // its size is its file's (docs/architectures.md)
                  j["from_file"] = true;
                } else if (counts) {
                  torch::NoGradGuard ng;
                  auto in = default_input_for(e);
                  j["parameter_count"] = count_parameters(*make_network(e.name, in, 3));
                  j["parameter_count_input"] = in.str();
                }
                if (flops && !e.from_file) {  // the paper's input sizes per layout
                  nlohmann::json f = nlohmann::json::object();
                  const std::vector<InputShape> inputs{{Layout::Volume, 1, {16, 64, 64}},
                                                       {Layout::Image, 1, {64, 64}},
                                                       {Layout::Slices, 3, {16, 64, 64}}};
                  for (const auto& in : inputs) {
                    if (!e.accepts(in.layout)) continue;
                    auto net = make_network(e.name, in, 3);
                    f[to_string(in.layout)] = {{"input", in.str()},
                                               {"flops", count_flops(*net, in)},
                                               {"parameters", count_parameters(*net)}};
                  }
                  j["flops"] = f;
                }
              });
  if (want("representations"))
    list_kind(
        representations(), "representations", show_params, json, out,
        [](const RepresentationEntry& e, nlohmann::json& j) { j["layout"] = to_string(e.layout); });
  if (want("methods")) list_kind(methods(), "methods", show_params, json, out, none);
  if (want("metrics"))
    list_kind(metrics(), "metrics", show_params, json, out,
              [](const MetricEntry& e, nlohmann::json& j) { j["unit"] = e.unit; });
  if (want("reporters"))
    list_kind(reporters(), "reporters", show_params, json, out,
              [](const ReporterEntry& e, nlohmann::json& j) { j["extension"] = e.extension; });
  if (want("datasets")) list_kind(dataset_sources(), "datasets", show_params, json, out, none);
  if (want("training")) {  // the training settings (training_settings.h)
    if (json) {
      nlohmann::json arr = nlohmann::json::array();
      for (const auto& st : training_settings()) {
        auto j = to_json(st.spec);
        j["settable"] = st.settable;
        if (!st.flag.empty()) j["flag"] = st.flag;
        if (!st.json.empty()) j["json"] = st.json;
        arr.push_back(j);
      }
      out["training"] = arr;
    } else {
      std::cout << fmt::format("training settings ({}; a suite's [training], train's flags):\n",
                               training_settings().size());
      for (const auto& st : training_settings())
        std::cout << fmt::format("  {:<16} {:<8} {:<10} {}{}\n", st.spec.name,
                                 to_string(st.spec.type), format_value(st.spec.default_value),
                                 st.spec.help,
                                 !st.settable      ? " (recorded, not settable)"
                                 : st.flag.empty() ? ""
                                                   : " (train " + st.flag + ")");
    }
  }
  if (want("commands")) {
    if (json) {
      nlohmann::json arr = nlohmann::json::array();
      for (const auto& c : cli_commands()) arr.push_back({{"name", c.name}, {"help", c.help}});
      out["commands"] = arr;
    } else {
      std::cout << fmt::format("commands ({}):\n", cli_commands().size() + 1);
      std::cout << fmt::format("  {:<14} {}\n", "list", "list registered plugins");
      for (const auto& c : cli_commands())
        std::cout << fmt::format("  {:<14} {}\n", c.name, c.help);
    }
  }
  if (!loaded_plugins().empty()) {
    nlohmann::json pl = nlohmann::json::array();
    for (const auto& p : loaded_plugins())
      pl.push_back({{"name", p.name}, {"version", p.version}, {"path", p.path}});
    out["plugins"] = pl;
    if (!json)
      for (const auto& p : loaded_plugins())
        std::cout << fmt::format("plugin {} {} from {}\n", p.name, p.version, p.path);
  }
  if (json) std::cout << out.dump(2) << "\n";
  return 0;
}

}  // namespace octb
