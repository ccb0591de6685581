// Names from other people's files that become paths. Contract: a user string
// is joined onto a folder only through join_inside(), which refuses absolute
// paths and anything that leaves the folder; names that become one path
// component (suite names, dataset keys, cell names) must be identifiers.
#pragma once
#include <filesystem>
#include <string>
#include <string_view>

namespace octb {

/// [A-Za-z0-9_][A-Za-z0-9_.=+-]*, at most 200 characters, no "..".
bool is_identifier(std::string_view s);

/// The rule above in words, for error messages.
const char* identifier_rule();

/// base / rel, lexically normalised; throws InputError("<what> '<rel>' ...")
/// when rel is absolute, empty, or the result is not inside base.
std::filesystem::path join_inside(const std::filesystem::path& base, const std::string& rel,
                                  const std::string& what);

}  // namespace octb
