// One registry mechanism for every kind of plugin (architectures,
// representations, methods, metrics, reporters, dataset sources).
//
// Contract:
//  - Entries are added by static registrars (OCTB_REGISTER_* macros) or by an
//    external plugin's registration function. Adding never throws: a static
//    registrar that fails records the failure in startup_errors(), which
//    main() reports before doing anything else.
//  - A duplicate name is an error naming both registrants; the first entry stays.
//  - Lookup of an unknown name throws InputError listing the registered names.
#pragma once
#include <fmt/format.h>

#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "octbench/error.h"
#include "octbench/param.h"

namespace octb {

/// Fields every registry entry has.
struct EntryBase {
  std::string name;
  std::string help;               // one line
  std::vector<ParamSpec> params;  // declared parameters
  std::string origin;             // "built-in (file.cpp)" or "plugin 'x' (path)"
};

/// Problems found while static registrars ran (reported by main()).
std::vector<std::string>& startup_errors();

template <class Entry>
class Registry {
 public:
  explicit Registry(std::string kind) : kind_(std::move(kind)) {}

  /// Adds `e`. Returns the error text on a duplicate name (and keeps the first entry).
  std::optional<std::string> try_add(Entry e) noexcept {
    try {
      std::lock_guard<std::mutex> lock(mu_);
      auto it = entries_.find(e.name);
      if (it != entries_.end())
        return fmt::format("duplicate {} '{}': registered by {} and again by {}", kind_, e.name,
                           it->second.origin, e.origin);
      std::string key = e.name;
      entries_.emplace(std::move(key), std::move(e));
      return std::nullopt;
    } catch (const std::exception& ex) {
      return fmt::format("cannot register {} '{}': {}", kind_, e.name, ex.what());
    }
  }

  /// For static registrars: never throws, records failures in startup_errors().
  bool add_static(Entry e) noexcept {
    auto err = try_add(std::move(e));
    if (err) {
      try {
        startup_errors().push_back(*err);
      } catch (...) {
      }
      return false;
    }
    return true;
  }

  /// Would adding `name` collide? Returns the existing origin.
  std::optional<std::string> origin_of(const std::string& name) const {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = entries_.find(name);
    if (it == entries_.end()) return std::nullopt;
    return it->second.origin;
  }

  const Entry* find(const std::string& name) const {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = entries_.find(name);
    return it == entries_.end() ? nullptr : &it->second;
  }

  /// Throws InputError "unknown <kind> 'x' (registered: a, b, c)".
  const Entry& at(const std::string& name) const {
    if (const Entry* e = find(name)) return *e;
    throw InputError(unknown_message(name));
  }

  std::string unknown_message(const std::string& name) const {
    return fmt::format("unknown {} '{}' (registered: {})", kind_, name, registered_list());
  }

  std::vector<std::string> names() const {
    std::lock_guard<std::mutex> lock(mu_);
    std::vector<std::string> out;
    for (const auto& kv : entries_) out.push_back(kv.first);
    return out;
  }

  std::string registered_list() const {
    std::string s;
    for (const auto& n : names()) {
      if (!s.empty()) s += ", ";
      s += n;
    }
    return s.empty() ? "none" : s;
  }

  /// Entries sorted by name. Pointers stay valid: entries are never removed.
  std::vector<const Entry*> entries() const {
    std::lock_guard<std::mutex> lock(mu_);
    std::vector<const Entry*> out;
    for (const auto& kv : entries_) out.push_back(&kv.second);
    return out;
  }

  const std::string& kind() const { return kind_; }

 private:
  std::string kind_;
  mutable std::mutex mu_;
  std::map<std::string, Entry> entries_;
};

}  // namespace octb

#define OCTB_CONCAT_INNER(a, b) a##b
#define OCTB_CONCAT(a, b) OCTB_CONCAT_INNER(a, b)
#define OCTB_UNIQUE(prefix) OCTB_CONCAT(prefix, __COUNTER__)
namespace octb {
/// "built-in (plugins/architectures/inception.cpp)": the source path relative to the project root.
inline std::string builtin_origin(const char* file) {
  std::string f(file);
  for (const char* top : {"/plugins/", "/representations/", "/metrics/", "/harness/"}) {
    auto p = f.rfind(top);
    if (p != std::string::npos) return "built-in (" + f.substr(p + 1) + ")";
  }
  return "built-in (" + f + ")";
}
}  // namespace octb
#define OCTB_BUILTIN_ORIGIN (::octb::builtin_origin(__FILE__))
