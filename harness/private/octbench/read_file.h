// Reading whole small files (records, suites, SVG parts) for the readers that
// decide themselves what a missing or damaged file means.
#pragma once
#include <nlohmann/json.hpp>
#include <string>

namespace octb {

/// The file's bytes; "" when it cannot be opened.
std::string read_text(const std::string& path);

/// The file parsed as JSON; null when it is missing or not valid JSON.
nlohmann::json read_json_or_null(const std::string& path);

}  // namespace octb
