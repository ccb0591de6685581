// `octbench findings RUN...`: the paper's claims of several runs (one per suite
// of suites/paper, say) checked again from their cells and printed as one
// table with one summary line. Reads only; writes nothing.
#include "octbench/findings.h"

#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <filesystem>
#include <iostream>

#include "octbench/cli.h"
#include "octbench/decide.h"
#include "octbench/error.h"
#include "octbench/read_file.h"
#include "octbench/reporter.h"
#include "octbench/run_plan.h"
#include "octbench/run_results.h"

namespace fs = std::filesystem;

namespace octb {

OCTB_CLI_COMMAND(findings,
                 "the findings of several runs as one table, with one summary line (reads only)")
(CLI::App& sub, const GlobalOptions&) {
  struct Args {
    std::vector<std::string> runs;
    std::string reporter = "console";
  };
  auto a = std::make_shared<Args>();
  sub.add_option("runs", a->runs,
                 "run folders written by `octbench run`; one without run.json yet is named as "
                 "not finished")
      ->required();
  sub.add_option("--reporter", a->reporter, "table format (console, markdown, csv, latex, json)");
  return [a] {
    const auto& rep = reporters().at(a->reporter);  // an unknown name fails before any reading
    std::vector<RunFindings> runs;
    std::vector<DecidedRun> decided;
    std::vector<std::string> unfinished;
    for (const auto& dir : a->runs) {
      std::error_code ec;
      if (!fs::is_directory(dir, ec))
        throw InputError(
            fmt::format("'{}': no such run folder (give folders written by "
                        "`octbench run --out`)",
                        dir));
      if (!fs::exists(fs::path(dir) / "run.json", ec)) {
        unfinished.push_back(dir);
        continue;
      }
      const RunRecord run = read_run(dir);
      RunFindings r;
      r.suite = run.suite.empty() ? fs::path(dir).filename().string() : run.suite;
      // again from the cells' predictions.csv, so that every run is checked by this
      // build's statistics, whatever wrote its run.json
      r.findings = compute_findings(run, dir);
      for (const auto& c : run.cells)
        if (!c.ok()) r.failed_cells.push_back(c.name);
      r.cells = run.cells.size();
      r.planned = planned_cells(dir);
      if (const fs::path dj = fs::path(dir) / "decide.json"; fs::exists(dj, ec)) {
        nlohmann::json j = read_json_or_null(dj.string());
        if (!j.is_object() || !j.contains("claims"))
          throw InputError(
              fmt::format("'{}' is not a decide.json written by `octbench run --decide` (damaged?)",
                          dj.string()));
        DecidedRun dr{r.suite, std::move(j), r.findings, {}};
        for (const auto& c : run.cells) {
          if (!c.ok()) continue;
          const auto m =
              read_json_or_null((fs::path(dir) / "cells" / c.name / "metrics.json").string());
          if (!m.is_object() || !m.contains("provenance") || !m["provenance"].is_object()) continue;
          const auto& p = m["provenance"];
          const int64_t threads = p.value("threads", int64_t{0});
          // OpenBLAS's own pool (blas_threads.h): recorded since 2026-12-24; before, its default
          const int64_t blas = p.value("blas_threads", int64_t{-1});
          ++dr.machines[fmt::format(
              "{}{}, {} thread{}{}", p.value("cpu", "unknown CPU"),
              p.contains("onednn_isa") ? " (" + p.value("onednn_isa", "") + ")" : std::string(),
              threads, threads == 1 ? "" : "s",
              blas > 0 ? fmt::format(" (OpenBLAS {})", blas)
              : blas < 0
                  ? std::string(" (OpenBLAS threads not recorded: its default, one per core)")
                  : std::string())];
        }
        decided.push_back(std::move(dr));
      }
      runs.push_back(std::move(r));
    }
    std::vector<ResultTable> tables{findings_table(runs, unfinished)};
    if (!decided.empty()) tables.push_back(decided_table(decided));
    rep.create()->tables(tables, std::cout);
    return 0;
  };
}

}  // namespace octb
