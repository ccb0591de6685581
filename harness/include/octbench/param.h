// Declared plugin parameters: name, type, default, range or choices, help.
// The harness validates user-given values (CLI flags, TOML) against these
// declarations and rejects unknown keys.
#pragma once
#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <variant>
#include <vector>

namespace octb {

enum class ParamType { Bool, Int, Real, String, Choice };
const char* to_string(ParamType t);

using ParamValue = std::variant<bool, int64_t, double, std::string>;
std::string format_value(const ParamValue& v);
nlohmann::json to_json(const ParamValue& v);

/// One declared parameter. Build with the static helpers:
///   ParamSpec::integer("blocks", 4, 1, 16, "blocks per module")
struct ParamSpec {
  std::string name;
  ParamType type = ParamType::Int;
  ParamValue default_value;
  std::optional<double> min, max;    // inclusive range for Int/Real
  std::vector<std::string> choices;  // for Choice
  std::string help;

  static ParamSpec boolean(std::string name, bool def, std::string help);
  static ParamSpec integer(std::string name, int64_t def, int64_t min, int64_t max,
                           std::string help);
  static ParamSpec real(std::string name, double def, double min, double max, std::string help);
  static ParamSpec string(std::string name, std::string def, std::string help);
  static ParamSpec choice(std::string name, std::string def, std::vector<std::string> choices,
                          std::string help);
};
nlohmann::json to_json(const ParamSpec& p);

/// Resolved parameter values: every declared parameter has a value.
class Params {
 public:
  Params() = default;
  bool has(const std::string& k) const { return values_.count(k) != 0; }
  bool get_bool(const std::string& k) const;
  int64_t get_int(const std::string& k) const;
  double get_real(const std::string& k) const;                // accepts Int values too
  const std::string& get_string(const std::string& k) const;  // String or Choice
  void set(const std::string& k, ParamValue v) { values_[k] = std::move(v); }
  const std::map<std::string, ParamValue>& values() const { return values_; }
  nlohmann::json to_json() const;
  /// Canonical text "k=v,k=v" (sorted), stable across runs: used in cell names and hashes.
  std::string canonical() const;

 private:
  std::map<std::string, ParamValue> values_;
};

/// One validation problem, for the caller to prefix with a location.
struct ParamIssue {
  std::string key;
  std::string message;
};

/// Resolves `given` against `specs`: unknown keys, wrong types and out-of-range
/// values are appended to `issues` (all of them, not only the first); missing
/// keys take their defaults. Ints are accepted where a Real is declared.
Params resolve_params(const std::vector<ParamSpec>& specs,
                      const std::map<std::string, ParamValue>& given,
                      std::vector<ParamIssue>& issues);

/// Same, throwing InputError("<context>: <first issue>; <second> ...") on any issue.
Params resolve_params_or_throw(const std::vector<ParamSpec>& specs,
                               const std::map<std::string, ParamValue>& given,
                               const std::string& context);

/// Parses "k=v" text (a CLI flag) into a typed value for the spec named k.
/// Unknown keys are kept as strings so resolve_params reports them.
std::map<std::string, ParamValue> parse_param_assignments(const std::vector<ParamSpec>& specs,
                                                          const std::vector<std::string>& kv);

}  // namespace octb
