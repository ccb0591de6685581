// Declared plugin parameters: name, type, default, range or choices, help.
// The harness validates user-given values (CLI flags, TOML) against these
// declarations and rejects unknown keys.
//
// A Component parameter's value is itself a registered component with its own
// parameters, {name, params} (MMEngine's dict(type=..., ...)): the cnn
// method's `architecture` is {name: "inception", params: {link: "concat",
// width: 0.5}}. Resolution is recursive: the component is looked up in its
// registry and its parameters are resolved against that entry's declarations,
// so one resolved tree serves suites, `--param architecture.link=concat`,
// method.json and the cell key.
#pragma once
#include <cstdint>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <variant>
#include <vector>

namespace octb {

enum class ParamType { Bool, Int, Real, String, Choice, Component };
const char* to_string(ParamType t);

struct ComponentValue;
/// A parameter value. A component is held by shared pointer (values are
/// immutable once made: copy, then replace, to change one).
using ParamValue =
    std::variant<bool, int64_t, double, std::string, std::shared_ptr<const ComponentValue>>;

/// The value of a Component parameter: a registered name and its parameters
/// (as given, or every declared one once resolved).
struct ComponentValue {
  std::string name;
  std::map<std::string, ParamValue> params;
};

/// A component value {name, params}.
ParamValue component(std::string name, std::map<std::string, ParamValue> params = {});
/// The component held by `v`, or nullptr.
const ComponentValue* as_component(const ParamValue& v);

/// Text for messages and cell names: "0.5", "concat", "inception(link=concat,width=0.5)".
std::string format_value(const ParamValue& v);
/// JSON: a scalar, or {"name": ..., "params": {...}} for a component.
nlohmann::json to_json(const ParamValue& v);
/// The inverse of to_json for a parameter tree (method.json, cell keys): an
/// object with "name" (and "params") is a component; integers stay integers.
/// Throws InputError naming `where` on anything else (arrays, null).
std::map<std::string, ParamValue> params_from_json(const nlohmann::json& obj,
                                                   const std::string& where);

/// One declared parameter. Build with the static helpers:
///   ParamSpec::integer("blocks", 4, 1, 16, "blocks per module")
struct ParamSpec {
  std::string name;
  ParamType type = ParamType::Int;
  ParamValue default_value;
  std::optional<double> min, max;    // inclusive range for Int/Real
  std::vector<std::string> choices;  // for Choice
  std::string registry;              // for Component: the registry's kind ("architecture", ...)
  std::string help;
  /// A String naming a file: relative paths are taken against the suite
  /// file's folder (the working folder on the command line), and the file's
  /// content hash is part of the cell key (absolute_file_params, file_param_hashes).
  bool is_file = false;
  /// false: a parameter added after configurations were recorded (cell keys,
  /// cached cells, nightly histories); while it has its default it is left
  /// out of them (configuration_json), so that they stay valid.
  bool keyed_at_default = true;
  ParamSpec& unkeyed_at_default() {
    keyed_at_default = false;
    return *this;
  }
  /// An Int whose 0 stands for a value derived from other parameters
  /// ("size/4"): what tables show in place of the 0, so that "depth=0" does
  /// not read as a depth of zero. "" when 0 means 0.
  std::string zero_means;
  ParamSpec& with_zero_meaning(std::string meaning) {
    zero_means = std::move(meaning);
    return *this;
  }

  static ParamSpec boolean(std::string name, bool def, std::string help);
  static ParamSpec integer(std::string name, int64_t def, int64_t min, int64_t max,
                           std::string help);
  static ParamSpec real(std::string name, double def, double min, double max, std::string help);
  static ParamSpec string(std::string name, std::string def, std::string help);
  static ParamSpec choice(std::string name, std::string def, std::vector<std::string> choices,
                          std::string help);
  /// A registered component of kind `registry` ("architecture", "representation",
  /// "method", "metric", "reporter"), `def` by default with its default parameters.
  static ParamSpec component(std::string name, std::string registry, std::string def,
                             std::string help);
  /// A String that names a file (is_file); "" by default.
  static ParamSpec file(std::string name, std::string help);
};
nlohmann::json to_json(const ParamSpec& p);

/// Resolved parameter values: every declared parameter has a value.
class Params {
 public:
  Params() = default;
  explicit Params(std::map<std::string, ParamValue> values) : values_(std::move(values)) {}
  bool has(const std::string& k) const { return values_.count(k) != 0; }
  bool get_bool(const std::string& k) const;
  int64_t get_int(const std::string& k) const;
  double get_real(const std::string& k) const;                // accepts Int values too
  const std::string& get_string(const std::string& k) const;  // String or Choice
  const ComponentValue& get_component(const std::string& k) const;
  void set(const std::string& k, ParamValue v) { values_[k] = std::move(v); }
  const std::map<std::string, ParamValue>& values() const { return values_; }
  nlohmann::json to_json() const;
  /// Canonical text "k=v,k=v" (sorted; components as name(k=v,...)), stable across runs.
  std::string canonical() const;

 private:
  std::map<std::string, ParamValue> values_;
};

/// A configuration's parameters as JSON (method.json, cell keys): `resolved`
/// without the parameters of `specs` that are !keyed_at_default and have their default.
nlohmann::json configuration_json(const std::vector<ParamSpec>& specs, const Params& resolved);

/// One validation problem, for the caller to prefix with a location. `key`
/// is the parameter's path ("split", "architecture", "architecture.link").
struct ParamIssue {
  std::string key;
  std::string message;
};

/// The declared parameters of component `name` of kind `registry`, or nullptr
/// with `error` set ("unknown architecture 'x' (registered: ...)"). Defined
/// with the registries.
const std::vector<ParamSpec>* component_params(const std::string& registry, const std::string& name,
                                               std::string& error);

/// Resolves `given` against `specs`: unknown keys, wrong types and out-of-range
/// values are appended to `issues` (all of them, not only the first); missing
/// keys take their defaults. Ints are accepted where a Real is declared. A
/// Component parameter takes a name (string) or a component value; its
/// parameters are resolved recursively, their issues keyed "param.sub".
Params resolve_params(const std::vector<ParamSpec>& specs,
                      const std::map<std::string, ParamValue>& given,
                      std::vector<ParamIssue>& issues);

/// Same, throwing InputError("<context>: <first issue>; <second> ...") on any issue.
Params resolve_params_or_throw(const std::vector<ParamSpec>& specs,
                               const std::map<std::string, ParamValue>& given,
                               const std::string& context);

/// Parses "k=v" text (a CLI flag) into a typed value for the spec named k.
/// Unknown keys are kept as strings so resolve_params reports them. A dotted
/// key sets a component's parameter: "architecture=resnet_b" chooses the
/// component, "architecture.width=0.5" one of its parameters (typed by the
/// chosen component's declaration, or the default component's).
std::map<std::string, ParamValue> parse_param_assignments(const std::vector<ParamSpec>& specs,
                                                          const std::vector<std::string>& kv);

/// `given` with every relative path of a file parameter (is_file), also one
/// inside a component, made absolute against `base_dir` (lexically normal).
/// Values of the wrong type are left for resolve_params to report.
std::map<std::string, ParamValue> absolute_file_params(const std::vector<ParamSpec>& specs,
                                                       std::map<std::string, ParamValue> given,
                                                       const std::string& base_dir);

/// {"architecture.file": "<16 hex digits>", ...}: the stable hash of the
/// content of every non-empty file parameter in a resolved tree, keyed by its
/// path; empty when there is none. Throws InputError naming the parameter and
/// the path when a file cannot be read.
nlohmann::json file_param_hashes(const std::vector<ParamSpec>& specs, const Params& resolved);

}  // namespace octb
