// Reading a dataset source's table (octbench/dataset_source.h): typed lookups
// that record a problem, naming the key, instead of throwing.
#pragma once
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "octbench/param.h"

namespace octb {

class SourceTable {
 public:
  SourceTable(const nlohmann::json& table, std::vector<ParamIssue>& issues)
      : t_(table), issues_(issues) {}
  bool has(const std::string& key) const { return t_.contains(key); }
  /// The value at `key`, or `def` when absent; a value of another type is an issue (and gives
  /// `def`).
  int64_t integer(const std::string& key, int64_t def) const;
  double real(const std::string& key, double def) const;  // integers accepted
  bool boolean(const std::string& key, bool def) const;
  std::string string(const std::string& key, const std::string& def) const;
  /// The array at `key` (nullptr when absent or not an array; the latter is an issue).
  const nlohmann::json* array(const std::string& key) const;
  void issue(const std::string& key, std::string message) const {
    issues_.push_back({key, std::move(message)});
  }

 private:
  const nlohmann::json& t_;
  std::vector<ParamIssue>& issues_;
};

}  // namespace octb
