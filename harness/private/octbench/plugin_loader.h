// Loads out-of-tree plugins (--plugin PATH, OCTBENCH_PLUGIN_PATH).
#pragma once
#include <string>
#include <vector>

namespace octb {

struct LoadedPlugin {
  std::string path;  // canonical
  std::string name;
  std::string version;
};

/// Loads the plugin at `path`. Throws InputError with a one-line message on:
/// a missing file, a library that dlopen refuses, no entry point, a wrong
/// API version, the same file twice, a plugin name already loaded, or a
/// registry name collision. A refused plugin registers nothing.
const LoadedPlugin& load_plugin(const std::string& path);

/// Loads every *.so (sorted by name) in each directory of a colon-separated
/// list (OCTBENCH_PLUGIN_PATH). Missing directories are an error.
void load_plugin_dirs(const std::string& colon_separated);

const std::vector<LoadedPlugin>& loaded_plugins();

}  // namespace octb
