// `octbench merge DIR... --out DIR`: the shards of one suite as one run.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <filesystem>
#include <iostream>
#include <map>
#include <optional>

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
    std::optional<RunRecord> merged;
    std::map<std::string, std::string> from;
    nlohmann::json merged_from = nlohmann::json::array();
    for (const auto& d : a->dirs) {
      RunRecord r = read_run(d);
      if (!merged) {
        merged = r;
        merged->cells.clear();
      } else if (r.suite != merged->suite || r.scale != merged->scale) {
        throw InputError(fmt::format("'{}' is a run of suite '{}' at scale '{}', not '{}' at '{}'",
                                     d, r.suite, r.scale, merged->suite, merged->scale));
      }
      merged_from.push_back(fs::absolute(d).string());
      for (auto& c : r.cells) {
        if (from.count(c.name))
          throw InputError(
              fmt::format("cell '{}' is in both '{}' and '{}'", c.name, from[c.name], d));
        from[c.name] = d;
        c.run_dir = fs::absolute(d).string();
        merged->cells.push_back(std::move(c));
      }
    }
    std::sort(merged->cells.begin(), merged->cells.end(),
              [](const CellResult& x, const CellResult& y) { return x.name < y.name; });
    merged->shard = "merged";
    merged->extra["merged_from"] = merged_from;
    merged->groups.clear();
    merged->findings.reset();
    fs::create_directories(a->out);
    const RunRecord with_groups = write_run_reports(a->out, *merged);
    reporters().at("console").create()->report(with_groups, std::cout);
    fmt::print("merged {} cells from {} runs into {}\n", with_groups.cells.size(), a->dirs.size(),
               a->out);
    return 0;
  };
}

}  // namespace octb
