// Writing files so that readers see the old content or the new, never half.
#pragma once
#include <string>

namespace octb {
/// Writes `text` to `<path>.partial-<pid>`, then renames it onto `path`.
void write_text_atomic(const std::string& path, const std::string& text);
}  // namespace octb
