#include "octbench/atomic_file.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>

#include <fmt/format.h>

#include "octbench/error.h"

namespace octb {
void write_text_atomic(const std::string& path, const std::string& text) {
  const std::string tmp = fmt::format("{}.partial-{}", path, getpid());
  {
    std::ofstream f(tmp, std::ios::binary);
    if (!f) throw InputError(fmt::format("cannot write '{}'", path));
    f << text;
    f.flush();
    if (!f) throw Error(fmt::format("writing '{}' failed (disk full?)", path));
  }
  std::filesystem::rename(tmp, path);
}
}  // namespace octb
