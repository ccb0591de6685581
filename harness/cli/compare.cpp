// `octbench compare BASELINE NEW`: the nightly regression check.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <set>
#include <sstream>

#include "octbench/atomic_file.h"
#include "octbench/cli.h"
#include "octbench/error.h"
#include "octbench/reporter.h"
#include "octbench/run_results.h"

namespace fs = std::filesystem;

namespace octb {
namespace {

// A run.json aggregated (a version-1 baseline compares with a version-2 run).
RunRecord load_run(const std::string& dir) {
  auto r = read_run(dir);
  aggregate_run(r);
  return r;
}

std::string describe(const nlohmann::json& key) {
  const auto v = [&](const char* k) {
    const std::string x = key_value(key, k);
    return x.empty() ? std::string("?") : x;
  };
  return fmt::format("{} {} {} {}", v("dataset"), v("architecture"), v("representation"),
                     v("split"));
}

}  // namespace

OCTB_CLI_COMMAND(
    compare,
    "compare two runs cell by cell; exit 1 on a regression beyond the seed spread or tolerance")
(CLI::App& sub, const GlobalOptions&) {
  struct Args {
    std::string baseline, candidate;
    double tolerance = 0.10, sigmas = 2.0;
  };
  auto a = std::make_shared<Args>();
  sub.add_option("baseline", a->baseline, "baseline run folder (or run.json)")->required();
  sub.add_option("new", a->candidate, "new run folder (or run.json)")->required();
  sub.add_option("--tolerance", a->tolerance,
                 "relative worsening always allowed (default 0.10 = 10 %)")
      ->check(CLI::Range(0.0, 100.0));
  sub.add_option("--sigmas", a->sigmas,
                 "allowed worsening in units of the combined seed-to-seed std (default 2)")
      ->check(CLI::Range(0.0, 100.0));
  return [a] {
    auto base = load_run(a->baseline), cand = load_run(a->candidate);
    std::map<std::string, const GroupResult*> bg;
    for (const auto& g : base.groups) bg[g.key.dump()] = &g;
    int regressions = 0, matched = 0;
    fmt::print("{:<44} {:<12} {:>12} {:>12} {:>9}  {}\n", "configuration", "figure", "baseline",
               "new", "change", "verdict");
    std::set<std::string> seen;
    for (const auto& g : cand.groups) {
      const std::string k = g.key.dump();
      seen.insert(k);
      auto it = bg.find(k);
      if (it == bg.end()) {
        fmt::print("{:<44} new configuration, not in the baseline\n", describe(g.key));
        continue;
      }
      ++matched;
      for (const char* part : {"position", "orientation"}) {
        const Statistic* b = it->second->find(part, "mae");
        const Statistic* n = g.find(part, "mae");
        if (!b || !n) {
          fmt::print("{:<44} {:<12} failed in {}\n", describe(g.key), part,
                     n ? "the baseline" : "the new run");
          if (!n) ++regressions;
          continue;
        }
        const double bm = b->mean, nm = n->mean;
        const double bs = b->std, ns = n->std;
        const double allowed =
            std::max(a->tolerance * bm, a->sigmas * std::sqrt(bs * bs + ns * ns));
        const bool worse = nm - bm > allowed;
        const bool better = bm - nm > allowed;
        regressions += worse;
        fmt::print("{:<44} {:<12} {:>12.4g} {:>12.4g} {:>+8.1f}%  {}\n", describe(g.key),
                   std::string(part) + " MAE", bm, nm, bm != 0 ? 100 * (nm - bm) / bm : 0.0,
                   worse    ? fmt::format("REGRESSION (allowed +{:.3g})", allowed)
                   : better ? "better"
                            : "same within noise");
      }
    }
    for (const auto& [k, g] : bg)
      if (!seen.count(k)) fmt::print("{:<44} missing from the new run\n", describe(g->key));
    fmt::print("{} configurations compared, {} regression{}\n", matched, regressions,
               regressions == 1 ? "" : "s");
    return regressions ? 1 : 0;
  };
}

}  // namespace octb
