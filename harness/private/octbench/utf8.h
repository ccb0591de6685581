// UTF-8 validation for strings read from other people's files (HDF5
// attributes, .npz headers): JSON output refuses invalid UTF-8, so it is
// caught where it is read, with the file named.
#pragma once
#include <string_view>

namespace octb {
/// True when `s` is well-formed UTF-8 (no overlong forms, no surrogates, at most U+10FFFF).
bool is_valid_utf8(std::string_view s);
}  // namespace octb
