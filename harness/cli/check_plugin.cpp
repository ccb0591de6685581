// `octbench check-plugin LIB.so`: loads a plugin and runs the conformance
// check (octbench/conformance.h) on everything it registers.
#include <fmt/format.h>

#include <CLI/CLI.hpp>

#include "octbench/cli.h"
#include "octbench/conformance.h"
#include "octbench/error.h"
#include "octbench/plugin_loader.h"

namespace octb {

namespace {

std::function<int()> setup(CLI::App& sub, const GlobalOptions&) {
  auto path = std::make_shared<std::string>();
  auto builtins = std::make_shared<bool>(false);
  sub.add_option("plugin", *path, "the plugin's .so (or nothing, with --builtins)");
  sub.add_flag("--builtins", *builtins, "check the built-in plugins instead");
  return [path, builtins] {
    std::string prefix = "built-in";
    if (!*builtins) {
      if (path->empty()) throw InputError("check-plugin: give a plugin .so, or --builtins");
      const LoadedPlugin& p = load_plugin(*path);
      prefix = fmt::format("plugin '{}'", p.name);
      fmt::print("plugin {} {} from {}\n", p.name, p.version, p.path);
    }
    const auto problems = check_conformance(prefix);
    for (const auto& p : problems) fmt::print("  problem: {}\n", p);
    fmt::print("{}: {}\n", *builtins ? "built-in plugins" : *path,
               problems.empty()
                   ? "conforms"
                   : fmt::format("{} problem{}", problems.size(), problems.size() == 1 ? "" : "s"));
    return problems.empty() ? 0 : 1;
  };
}

// registered by hand: the macro cannot spell a name with a hyphen
const bool registered = add_cli_command(
    {"check-plugin", "load a plugin and check what it registers (exit 1 on a problem)", &setup});

}  // namespace

}  // namespace octb
