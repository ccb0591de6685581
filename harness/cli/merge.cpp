// `octbench merge DIR... --out DIR`: the shards of one suite as one run.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <filesystem>
#include <iostream>
#include <map>

#include "octbench/cli.h"
#include "octbench/error.h"
#include "octbench/reporter.h"
#include "octbench/run_results.h"

namespace fs = std::filesystem;

namespace octb {

OCTB_CLI_COMMAND(merge, "merge shards of one suite (run folders) into one run")
(CLI::App& sub, const GlobalOptions&) {
  struct Args {
    std::vector<std::string> dirs;
    std::string out;
  };
  auto a = std::make_shared<Args>();
  sub.add_option("runs", a->dirs, "run folders to merge")->required();
  sub.add_option("--out", a->out, "merged run folder")->required();
  return [a] {
    nlohmann::json merged;
    std::map<std::string, std::string> from;
    for (const auto& d : a->dirs) {
      auto r = read_run_json(d);
      if (merged.is_null()) {
        merged = r;
        merged["cells"] = nlohmann::json::array();
        merged["merged_from"] = nlohmann::json::array();
      } else if (r.value("suite", "") != merged.value("suite", "") ||
                 r.value("scale", "") != merged.value("scale", "")) {
        throw InputError(fmt::format("'{}' is a run of suite '{}' at scale '{}', not '{}' at '{}'",
                                     d, r.value("suite", ""), r.value("scale", ""),
                                     merged.value("suite", ""), merged.value("scale", "")));
      }
      merged["merged_from"].push_back(fs::absolute(d).string());
      for (auto c : r["cells"]) {
        const std::string name = c["name"];
        if (from.count(name))
          throw InputError(fmt::format("cell '{}' is in both '{}' and '{}'", name, from[name], d));
        from[name] = d;
        c["run_dir"] = fs::absolute(d).string();
        merged["cells"].push_back(c);
      }
    }
    std::sort(
        merged["cells"].begin(), merged["cells"].end(),
        [](const nlohmann::json& x, const nlohmann::json& y) { return x["name"] < y["name"]; });
    merged["shard"] = "merged";
    merged.erase("groups");
    fs::create_directories(a->out);
    auto with_groups = write_run_reports(a->out, merged);
    reporters().at("console").create()->report(with_groups, std::cout);
    fmt::print("merged {} cells from {} runs into {}\n", merged["cells"].size(), a->dirs.size(),
               a->out);
    return 0;
  };
}

}  // namespace octb
