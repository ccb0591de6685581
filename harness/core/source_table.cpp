#include "octbench/source_table.h"

#include <fmt/format.h>

namespace octb {

int64_t SourceTable::integer(const std::string& key, int64_t def) const {
  if (!t_.contains(key)) return def;
  const auto& v = t_.at(key);
  if (v.is_number_integer()) return v.get<int64_t>();
  issue(key, fmt::format("'{}' must be an integer", key));
  return def;
}

double SourceTable::real(const std::string& key, double def) const {
  if (!t_.contains(key)) return def;
  const auto& v = t_.at(key);
  if (v.is_number()) return v.get<double>();
  issue(key, fmt::format("'{}' must be a number", key));
  return def;
}

bool SourceTable::boolean(const std::string& key, bool def) const {
  if (!t_.contains(key)) return def;
  const auto& v = t_.at(key);
  if (v.is_boolean()) return v.get<bool>();
  issue(key, fmt::format("'{}' must be true or false", key));
  return def;
}

std::string SourceTable::string(const std::string& key, const std::string& def) const {
  if (!t_.contains(key)) return def;
  const auto& v = t_.at(key);
  if (v.is_string()) return v.get<std::string>();
  issue(key, fmt::format("'{}' must be a string", key));
  return def;
}

const nlohmann::json* SourceTable::array(const std::string& key) const {
  if (!t_.contains(key)) return nullptr;
  const auto& v = t_.at(key);
  if (v.is_array()) return &v;
  issue(key, fmt::format("'{}' must be an array", key));
  return nullptr;
}

}  // namespace octb
