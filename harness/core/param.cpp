#include "octbench/param.h"

#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "octbench/error.h"
#include "octbench/stable_hash.h"

namespace octb {

const char* to_string(ParamType t) {
  switch (t) {
    case ParamType::Bool:
      return "bool";
    case ParamType::Int:
      return "int";
    case ParamType::Real:
      return "real";
    case ParamType::String:
      return "string";
    case ParamType::Choice:
      return "choice";
    case ParamType::Component:
      return "component";
  }
  return "?";
}

ParamValue component(std::string name, std::map<std::string, ParamValue> params) {
  auto c = std::make_shared<ComponentValue>();
  c->name = std::move(name);
  c->params = std::move(params);
  return std::shared_ptr<const ComponentValue>(std::move(c));
}

const ComponentValue* as_component(const ParamValue& v) {
  auto p = std::get_if<std::shared_ptr<const ComponentValue>>(&v);
  return p ? p->get() : nullptr;
}

static std::string canonical_text(const std::map<std::string, ParamValue>& values) {
  std::string s;
  for (const auto& [k, v] : values) {
    if (!s.empty()) s += ",";
    s += k + "=" + format_value(v);
  }
  return s;
}

std::string format_value(const ParamValue& v) {
  if (auto b = std::get_if<bool>(&v)) return *b ? "true" : "false";
  if (auto i = std::get_if<int64_t>(&v)) return std::to_string(*i);
  if (auto d = std::get_if<double>(&v)) return fmt::format("{:g}", *d);
  if (auto c = as_component(v))
    return c->params.empty() ? c->name : c->name + "(" + canonical_text(c->params) + ")";
  return std::get<std::string>(v);
}

nlohmann::json to_json(const ParamValue& v) {
  if (auto c = as_component(v)) {
    nlohmann::json p = nlohmann::json::object();
    for (const auto& [k, x] : c->params) p[k] = to_json(x);
    return {{"name", c->name}, {"params", p}};
  }
  return std::visit(
      [](const auto& x) -> nlohmann::json {
        using T = std::decay_t<decltype(x)>;
        if constexpr (std::is_same_v<T, std::shared_ptr<const ComponentValue>>)
          return nullptr;
        else
          return nlohmann::json(x);
      },
      v);
}

std::map<std::string, ParamValue> params_from_json(const nlohmann::json& obj,
                                                   const std::string& where) {
  if (!obj.is_object())
    throw InputError(fmt::format("{}: parameters must be an object of name: value", where));
  std::map<std::string, ParamValue> out;
  for (const auto& [k, v] : obj.items()) {
    const std::string at = where + "." + k;
    if (v.is_boolean())
      out[k] = v.get<bool>();
    else if (v.is_number_integer())
      out[k] = v.get<int64_t>();
    else if (v.is_number())
      out[k] = v.get<double>();
    else if (v.is_string())
      out[k] = v.get<std::string>();
    else if (v.is_object() && v.contains("name") && v["name"].is_string())
      out[k] = component(v["name"].get<std::string>(),
                         v.contains("params") ? params_from_json(v["params"], at + ".params")
                                              : std::map<std::string, ParamValue>{});
    else
      throw InputError(fmt::format(
          "{}: a parameter must be a number, string, boolean or a component {{\"name\": ..., "
          "\"params\": {{...}}}} (got {})",
          at, v.dump().substr(0, 80)));
  }
  return out;
}

ParamSpec ParamSpec::boolean(std::string name, bool def, std::string help) {
  ParamSpec p;
  p.name = std::move(name);
  p.type = ParamType::Bool;
  p.default_value = def;
  p.help = std::move(help);
  return p;
}
ParamSpec ParamSpec::integer(std::string name, int64_t def, int64_t min, int64_t max,
                             std::string help) {
  ParamSpec p;
  p.name = std::move(name);
  p.type = ParamType::Int;
  p.default_value = def;
  p.min = static_cast<double>(min);
  p.max = static_cast<double>(max);
  p.help = std::move(help);
  return p;
}
ParamSpec ParamSpec::real(std::string name, double def, double min, double max, std::string help) {
  ParamSpec p;
  p.name = std::move(name);
  p.type = ParamType::Real;
  p.default_value = def;
  p.min = min;
  p.max = max;
  p.help = std::move(help);
  return p;
}
ParamSpec ParamSpec::string(std::string name, std::string def, std::string help) {
  ParamSpec p;
  p.name = std::move(name);
  p.type = ParamType::String;
  p.default_value = std::move(def);
  p.help = std::move(help);
  return p;
}
ParamSpec ParamSpec::choice(std::string name, std::string def, std::vector<std::string> choices,
                            std::string help) {
  ParamSpec p;
  p.name = std::move(name);
  p.type = ParamType::Choice;
  p.default_value = std::move(def);
  p.choices = std::move(choices);
  p.help = std::move(help);
  return p;
}
ParamSpec ParamSpec::component(std::string name, std::string registry, std::string def,
                               std::string help) {
  ParamSpec p;
  p.name = std::move(name);
  p.type = ParamType::Component;
  p.default_value = std::move(def);
  p.registry = std::move(registry);
  p.help = std::move(help);
  return p;
}

ParamSpec ParamSpec::file(std::string name, std::string help) {
  ParamSpec p = string(std::move(name), "", std::move(help));
  p.is_file = true;
  return p;
}

std::map<std::string, ParamValue> absolute_file_params(const std::vector<ParamSpec>& specs,
                                                       std::map<std::string, ParamValue> given,
                                                       const std::string& base_dir) {
  namespace fs = std::filesystem;
  for (const auto& s : specs) {
    auto it = given.find(s.name);
    if (it == given.end()) continue;
    if (s.is_file) {
      if (const auto* path = std::get_if<std::string>(&it->second))
        if (!path->empty() && fs::path(*path).is_relative())
          it->second = (fs::absolute(fs::path(base_dir)) / *path).lexically_normal().string();
    } else if (s.type == ParamType::Component) {
      const ComponentValue* c = as_component(it->second);
      if (!c) continue;
      std::string error;
      const auto* declared = component_params(s.registry, c->name, error);
      if (!declared) continue;
      it->second = component(c->name, absolute_file_params(*declared, c->params, base_dir));
    }
  }
  return given;
}

namespace {
void collect_file_hashes(const std::vector<ParamSpec>& specs,
                         const std::map<std::string, ParamValue>& values, const std::string& prefix,
                         nlohmann::json& out) {
  for (const auto& s : specs) {
    auto it = values.find(s.name);
    if (it == values.end()) continue;
    const std::string key = prefix + s.name;
    if (s.is_file) {
      const auto* path = std::get_if<std::string>(&it->second);
      if (!path || path->empty()) continue;
      std::ifstream f(*path, std::ios::binary);
      std::ostringstream bytes;
      if (f) bytes << f.rdbuf();
      if (!f || f.bad())
        throw InputError(
            fmt::format("{}: cannot read '{}' (a relative path is taken against "
                        "the suite file's folder, or the working folder on the "
                        "command line)",
                        key, *path));
      out[key] = fmt::format("{:016x}", stable_hash(bytes.str()));
    } else if (s.type == ParamType::Component) {
      const ComponentValue* c = as_component(it->second);
      if (!c) continue;
      std::string error;
      if (const auto* declared = component_params(s.registry, c->name, error))
        collect_file_hashes(*declared, c->params, key + ".", out);
    }
  }
}
}  // namespace

nlohmann::json file_param_hashes(const std::vector<ParamSpec>& specs, const Params& resolved) {
  nlohmann::json out = nlohmann::json::object();
  collect_file_hashes(specs, resolved.values(), "", out);
  return out;
}

nlohmann::json to_json(const ParamSpec& p) {
  nlohmann::json j{{"name", p.name},
                   {"type", to_string(p.type)},
                   {"default", to_json(p.default_value)},
                   {"help", p.help}};
  if (p.min) j["min"] = *p.min;
  if (p.max) j["max"] = *p.max;
  if (!p.choices.empty()) j["choices"] = p.choices;
  if (!p.registry.empty()) j["registry"] = p.registry;
  if (p.is_file) j["file"] = true;
  if (!p.zero_means.empty()) j["zero_means"] = p.zero_means;
  return j;
}

bool Params::get_bool(const std::string& k) const {
  auto it = values_.find(k);
  if (it == values_.end() || !std::holds_alternative<bool>(it->second))
    throw Error(fmt::format("internal: parameter '{}' is not a declared bool", k));
  return std::get<bool>(it->second);
}
int64_t Params::get_int(const std::string& k) const {
  auto it = values_.find(k);
  if (it == values_.end() || !std::holds_alternative<int64_t>(it->second))
    throw Error(fmt::format("internal: parameter '{}' is not a declared int", k));
  return std::get<int64_t>(it->second);
}
double Params::get_real(const std::string& k) const {
  auto it = values_.find(k);
  if (it != values_.end()) {
    if (auto d = std::get_if<double>(&it->second)) return *d;
    if (auto i = std::get_if<int64_t>(&it->second)) return static_cast<double>(*i);
  }
  throw Error(fmt::format("internal: parameter '{}' is not a declared real", k));
}
const std::string& Params::get_string(const std::string& k) const {
  auto it = values_.find(k);
  if (it == values_.end() || !std::holds_alternative<std::string>(it->second))
    throw Error(fmt::format("internal: parameter '{}' is not a declared string", k));
  return std::get<std::string>(it->second);
}
const ComponentValue& Params::get_component(const std::string& k) const {
  auto it = values_.find(k);
  const ComponentValue* c = it == values_.end() ? nullptr : as_component(it->second);
  if (!c) throw Error(fmt::format("internal: parameter '{}' is not a declared component", k));
  return *c;
}
nlohmann::json Params::to_json() const {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& [k, v] : values_) j[k] = octb::to_json(v);
  return j;
}
std::string Params::canonical() const { return canonical_text(values_); }

nlohmann::json configuration_json(const std::vector<ParamSpec>& specs, const Params& resolved) {
  nlohmann::json j = resolved.to_json();
  for (const auto& s : specs)
    if (!s.keyed_at_default && j.contains(s.name) && j[s.name] == to_json(s.default_value))
      j.erase(s.name);
  return j;
}

static std::string join(const std::vector<std::string>& v, const char* sep = ", ") {
  std::string s;
  for (const auto& x : v) {
    if (!s.empty()) s += sep;
    s += x;
  }
  return s;
}

Params resolve_params(const std::vector<ParamSpec>& specs,
                      const std::map<std::string, ParamValue>& given,
                      std::vector<ParamIssue>& issues) {
  Params out;
  std::vector<std::string> declared;
  for (const auto& s : specs) declared.push_back(s.name);
  for (const auto& [k, v] : given) {
    bool known = false;
    for (const auto& s : specs) known |= (s.name == k);
    if (!known)
      issues.push_back({k, fmt::format("unknown parameter '{}' (declared: {})", k,
                                       declared.empty() ? "none" : join(declared))});
  }
  for (const auto& s : specs) {
    auto it = given.find(s.name);
    if (it == given.end() && s.type != ParamType::Component) {
      out.set(s.name, s.default_value);
      continue;
    }
    const ParamValue& v = it == given.end() ? s.default_value : it->second;
    auto type_issue = [&] {
      issues.push_back({s.name, fmt::format("parameter '{}' must be {} (got '{}')", s.name,
                                            to_string(s.type), format_value(v))});
    };
    switch (s.type) {
      case ParamType::Bool:
        if (!std::holds_alternative<bool>(v)) {
          type_issue();
          continue;
        }
        out.set(s.name, v);
        break;
      case ParamType::Int: {
        if (!std::holds_alternative<int64_t>(v)) {
          type_issue();
          continue;
        }
        double x = static_cast<double>(std::get<int64_t>(v));
        if ((s.min && x < *s.min) || (s.max && x > *s.max)) {
          issues.push_back({s.name, fmt::format("parameter '{}' = {} is out of range [{:g}, {:g}]",
                                                s.name, format_value(v), *s.min, *s.max)});
          continue;
        }
        out.set(s.name, v);
        break;
      }
      case ParamType::Real: {
        double x;
        if (auto d = std::get_if<double>(&v))
          x = *d;
        else if (auto i = std::get_if<int64_t>(&v))
          x = static_cast<double>(*i);
        else {
          type_issue();
          continue;
        }
        if (!std::isfinite(x) || (s.min && x < *s.min) || (s.max && x > *s.max)) {
          issues.push_back({s.name, fmt::format("parameter '{}' = {} is out of range [{:g}, {:g}]",
                                                s.name, format_value(v), *s.min, *s.max)});
          continue;
        }
        out.set(s.name, x);
        break;
      }
      case ParamType::String:
        if (!std::holds_alternative<std::string>(v)) {
          type_issue();
          continue;
        }
        out.set(s.name, v);
        break;
      case ParamType::Choice: {
        auto str = std::get_if<std::string>(&v);
        bool ok = false;
        if (str)
          for (const auto& c : s.choices) ok |= (c == *str);
        if (!ok) {
          issues.push_back({s.name, fmt::format("parameter '{}' = '{}' is not one of: {}", s.name,
                                                format_value(v), join(s.choices))});
          continue;
        }
        out.set(s.name, v);
        break;
      }
      case ParamType::Component: {
        std::string name;
        std::map<std::string, ParamValue> sub;
        if (auto str = std::get_if<std::string>(&v))
          name = *str;
        else if (auto c = as_component(v)) {
          name = c->name;
          sub = c->params;
        } else {
          issues.push_back(
              {s.name, fmt::format("parameter '{}' must name a registered {} (got '{}')", s.name,
                                   s.registry, format_value(v))});
          continue;
        }
        std::string error;
        const std::vector<ParamSpec>* specs_of = component_params(s.registry, name, error);
        if (!specs_of) {
          issues.push_back({s.name, error});
          continue;
        }
        std::vector<ParamIssue> inner;
        Params resolved = resolve_params(*specs_of, sub, inner);
        for (auto& i : inner)
          issues.push_back(
              {s.name + "." + i.key, fmt::format("{} '{}': {}", s.registry, name, i.message)});
        if (!inner.empty()) continue;
        out.set(s.name, component(name, resolved.values()));
        break;
      }
    }
  }
  return out;
}

Params resolve_params_or_throw(const std::vector<ParamSpec>& specs,
                               const std::map<std::string, ParamValue>& given,
                               const std::string& context) {
  std::vector<ParamIssue> issues;
  Params p = resolve_params(specs, given, issues);
  if (!issues.empty()) {
    std::vector<std::string> msgs;
    for (const auto& i : issues) msgs.push_back(i.message);
    throw InputError(fmt::format("{}: {}", context, join(msgs, "; ")));
  }
  return p;
}

static ParamValue parse_scalar(const ParamSpec* spec, const std::string& v) {
  if (!spec) return v;
  try {
    switch (spec->type) {
      case ParamType::Bool:
        if (v == "true" || v == "1") return true;
        if (v == "false" || v == "0") return false;
        return v;
      case ParamType::Int: {
        size_t pos = 0;
        long long x = std::stoll(v, &pos);
        return pos == v.size() ? ParamValue(static_cast<int64_t>(x)) : ParamValue(v);
      }
      case ParamType::Real: {
        size_t pos = 0;
        double x = std::stod(v, &pos);
        return pos == v.size() ? ParamValue(x) : ParamValue(v);
      }
      default:
        return v;
    }
  } catch (const std::exception&) {
    return v;  // resolve_params reports the type error
  }
}

std::map<std::string, ParamValue> parse_param_assignments(const std::vector<ParamSpec>& specs,
                                                          const std::vector<std::string>& kvs) {
  std::map<std::string, ParamValue> out;
  // component name -> its "sub=value" assignments, in the order given
  std::map<std::string, std::vector<std::string>> nested;
  std::vector<std::string> nested_order;
  for (const auto& kv : kvs) {
    auto eq = kv.find('=');
    if (eq == std::string::npos || eq == 0)
      throw InputError(fmt::format("parameter '{}' must be written key=value", kv));
    std::string k = kv.substr(0, eq), v = kv.substr(eq + 1);
    const auto dot = k.find('.');
    const std::string head = k.substr(0, dot);
    const ParamSpec* spec = nullptr;
    for (const auto& s : specs)
      if (s.name == head) spec = &s;
    if (dot != std::string::npos) {
      if (!spec || spec->type != ParamType::Component) {
        out[k] = v;  // reported by resolve_params as unknown
        continue;
      }
      if (!nested.count(head)) nested_order.push_back(head);
      nested[head].push_back(kv.substr(dot + 1));
      continue;
    }
    out[k] = parse_scalar(spec, v);
  }
  for (const auto& head : nested_order) {
    const ParamSpec* spec = nullptr;
    for (const auto& s : specs)
      if (s.name == head) spec = &s;
    std::string name = std::get<std::string>(spec->default_value);
    if (auto it = out.find(head); it != out.end()) {
      if (auto str = std::get_if<std::string>(&it->second)) name = *str;
    }
    std::string error;
    const std::vector<ParamSpec>* sub = component_params(spec->registry, name, error);
    static const std::vector<ParamSpec> none;
    out[head] = component(name, parse_param_assignments(sub ? *sub : none, nested[head]));
  }
  return out;
}

}  // namespace octb
