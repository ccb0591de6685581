#include "octbench/plugin_loader.h"

#include <dlfcn.h>
#include <fmt/format.h>
#include <sys/stat.h>

#include <algorithm>
#include <filesystem>
#include <set>

#include "octbench/error.h"
#include "octbench/plugin_registrar.h"

namespace fs = std::filesystem;

namespace octb {

namespace {
std::vector<LoadedPlugin>& plugins() {
  static std::vector<LoadedPlugin> p;
  return p;
}

template <class Entry>
void check_entries(const std::vector<Entry>& entries, const Registry<Entry>& reg,
                   std::vector<std::string>& problems) {
  std::set<std::string> seen;
  for (const auto& e : entries) {
    if (auto origin = reg.origin_of(e.name))
      problems.push_back(fmt::format("duplicate {} '{}': registered by {} and again by {}",
                                     reg.kind(), e.name, *origin, e.origin));
    else if (!seen.insert(e.name).second)
      problems.push_back(
          fmt::format("duplicate {} '{}': registered twice by {}", reg.kind(), e.name, e.origin));
    if (e.name.empty())
      problems.push_back(fmt::format("{} with an empty name from {}", reg.kind(), e.origin));
  }
}

template <class Entry>
void commit_entries(std::vector<Entry>& entries, Registry<Entry>& reg) {
  for (auto& e : entries) {
    auto err = reg.try_add(std::move(e));
    if (err) throw InputError(*err);
  }
  entries.clear();
}
}  // namespace

std::vector<std::string> PluginRegistrar::check() const {
  std::vector<std::string> p;
  check_entries(architectures_, architectures(), p);
  check_entries(representations_, representations(), p);
  check_entries(methods_, methods(), p);
  check_entries(metrics_, metrics(), p);
  check_entries(reporters_, reporters(), p);
  check_entries(sources_, dataset_sources(), p);
  for (const auto& a : architectures_)
    if (!a.create)
      p.push_back(fmt::format("architecture '{}' from {} has no create function", a.name, origin_));
  return p;
}

void PluginRegistrar::commit() {
  commit_entries(architectures_, architectures());
  commit_entries(representations_, representations());
  commit_entries(methods_, methods());
  commit_entries(metrics_, metrics());
  commit_entries(reporters_, reporters());
  commit_entries(sources_, dataset_sources());
}

const std::vector<LoadedPlugin>& loaded_plugins() { return plugins(); }

const LoadedPlugin& load_plugin(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec))
    throw InputError(fmt::format("cannot load plugin '{}': no such file", path));
  if (!fs::is_regular_file(path, ec))
    throw InputError(fmt::format("cannot load plugin '{}': not a regular file", path));
  std::string canon = fs::canonical(path, ec).string();
  if (ec) canon = path;
  for (const auto& p : plugins())
    if (p.path == canon)
      throw InputError(
          fmt::format("plugin '{}' is already loaded (as '{}'): give it once", path, p.name));

  void* handle = dlopen(canon.c_str(), RTLD_NOW | RTLD_LOCAL);
  if (!handle) {
    const char* err = dlerror();
    throw InputError(
        fmt::format("cannot load plugin '{}': {}", path, err ? err : "unknown dlopen error"));
  }
  auto entry = reinterpret_cast<OctbPluginEntryFn>(dlsym(handle, OCTB_PLUGIN_ENTRY_POINT));
  if (!entry) {
    dlclose(handle);
    throw InputError(
        fmt::format("plugin entry point '{}' not found in '{}' (export it with extern \"C\")",
                    OCTB_PLUGIN_ENTRY_POINT, path));
  }
  OctbPluginInfo info = entry();
  std::string name = info.name ? info.name : "";
  std::string version = info.version ? info.version : "";
  if (info.api_version != OCTB_PLUGIN_API_VERSION) {
    dlclose(handle);
    throw InputError(
        fmt::format("wrong API version on plugin '{}' ({}): got {}, supported {} (rebuild it "
                    "against this octbench)",
                    name, path, info.api_version, OCTB_PLUGIN_API_VERSION));
  }
  if (name.empty() || !info.register_fn) {
    dlclose(handle);
    throw InputError(fmt::format("plugin '{}' returned no name or no registration function", path));
  }
  for (const auto& p : plugins())
    if (p.name == name)
      throw InputError(fmt::format("plugin name '{}' from '{}' is already loaded from '{}'", name,
                                   path, p.path));

  PluginRegistrar registrar(fmt::format("plugin '{}' ({})", name, canon));
  try {
    info.register_fn(registrar);
  } catch (const std::exception& ex) {
    throw InputError(fmt::format("plugin '{}' ({}) failed to register: {}", name, path, ex.what()));
  }
  auto problems = registrar.check();
  if (!problems.empty()) {
    std::string msg = problems.front();
    for (size_t i = 1; i < problems.size(); ++i) msg += "; " + problems[i];
    throw InputError(fmt::format("plugin '{}' refused: {}", name, msg));
  }
  registrar.commit();
  // The handle is kept open for the life of the process: registered entries point into it.
  plugins().push_back({canon, name, version});
  return plugins().back();
}

void load_plugin_dirs(const std::string& dirs) {
  size_t start = 0;
  while (start <= dirs.size()) {
    size_t end = dirs.find(':', start);
    if (end == std::string::npos) end = dirs.size();
    std::string dir = dirs.substr(start, end - start);
    start = end + 1;
    if (dir.empty()) continue;
    std::error_code ec;
    if (!fs::path(dir).is_absolute())
      throw InputError(fmt::format(
          "OCTBENCH_PLUGIN_PATH: '{}' is a relative entry: it would load whatever plugins the "
          "current directory holds; use absolute paths only",
          dir));
    if (!fs::is_directory(dir, ec))
      throw InputError(fmt::format("OCTBENCH_PLUGIN_PATH: '{}' is not a directory", dir));
    auto world_writable = [](const fs::path& p) {
      struct stat st;
      return ::stat(p.c_str(), &st) == 0 && (st.st_mode & S_IWOTH);
    };
    if (world_writable(dir))
      throw InputError(fmt::format(
          "OCTBENCH_PLUGIN_PATH: '{}' is writable by every user, so anyone could place a plugin "
          "there: remove it from the path, or `chmod o-w {}`",
          dir, dir));
    std::vector<std::string> files;
    for (const auto& de : fs::directory_iterator(dir))
      if (de.is_regular_file() && de.path().extension() == ".so") {
        if (world_writable(de.path()))
          throw InputError(fmt::format(
              "OCTBENCH_PLUGIN_PATH: plugin '{}' is writable by every user: `chmod o-w` it",
              de.path().string()));
        files.push_back(de.path().string());
      }
    std::sort(files.begin(), files.end());
    for (const auto& f : files) load_plugin(f);
  }
}

}  // namespace octb
