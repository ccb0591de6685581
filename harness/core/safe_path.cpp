#include "octbench/safe_path.h"

#include <fmt/format.h>

#include <cctype>

#include "octbench/error.h"

namespace fs = std::filesystem;

namespace octb {

bool is_identifier(std::string_view s) {
  if (s.empty() || s.size() > 200) return false;
  const auto ok_first = [](unsigned char c) { return std::isalnum(c) || c == '_'; };
  const auto ok = [](unsigned char c) {
    return std::isalnum(c) || c == '_' || c == '.' || c == '-' || c == '=' || c == '+';
  };
  if (!ok_first(static_cast<unsigned char>(s[0]))) return false;
  for (char c : s)
    if (!ok(static_cast<unsigned char>(c))) return false;
  return s.find("..") == std::string_view::npos;
}

const char* identifier_rule() {
  return "letters, digits and _ . - = + only, starting with a letter, digit or _, no '..', at most "
         "200 characters";
}

fs::path join_inside(const fs::path& base, const std::string& rel, const std::string& what) {
  if (rel.empty()) throw InputError(fmt::format("{} is empty", what));
  const fs::path r(rel);
  if (r.is_absolute() || r.has_root_name() || r.has_root_directory())
    throw InputError(fmt::format("{} '{}' is an absolute path: it must stay inside '{}'", what, rel,
                                 base.string()));
  const fs::path b = base.lexically_normal();
  const fs::path joined = (b / r).lexically_normal();
  const fs::path back = joined.lexically_relative(b);
  if (back.empty() || *back.begin() == ".." || back == ".")
    throw InputError(
        fmt::format("{} '{}' leaves '{}': use a plain name", what, rel, base.string()));
  return joined;
}

}  // namespace octb
