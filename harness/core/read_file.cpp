#include "octbench/read_file.h"

#include <fstream>
#include <sstream>

namespace octb {

std::string read_text(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  std::ostringstream s;
  if (f) s << f.rdbuf();
  return s.str();
}

nlohmann::json read_json_or_null(const std::string& path) {
  std::ifstream f(path);
  if (!f) return nullptr;
  auto j = nlohmann::json::parse(f, nullptr, false);
  return j.is_discarded() ? nlohmann::json() : j;
}

}  // namespace octb
