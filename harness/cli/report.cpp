// `octbench report DIR`: a run's tables, report.html and findings, again from its run.json.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <iostream>

#include "octbench/cli.h"
#include "octbench/findings.h"
#include "octbench/reporter.h"
#include "octbench/run_plan.h"
#include "octbench/run_results.h"

namespace octb {

OCTB_CLI_COMMAND(report, "re-render a run's tables from its run.json")
(CLI::App& sub, const GlobalOptions&) {
  struct Args {
    std::string dir, reporter = "console";
  };
  auto a = std::make_shared<Args>();
  sub.add_option("run_dir", a->dir, "run folder written by `octbench run`")->required();
  sub.add_option("--reporter", a->reporter, "table printed (console, markdown, csv, latex, json)");
  return [a] {
    const auto& rep = reporters().at(a->reporter);  // an unknown name fails before any write
    // a version-1 run folder: keys as schema 2
    const RunRecord run = write_run_reports(a->dir, read_run(a->dir));
    rep.create()->report(run, std::cout);
    if (run.findings && !run.findings->findings.empty())
      std::cout << "\nfindings: " << run.findings->summary_line() << "\n";
    // run.json is written after every cell: say when the run has not finished
    const size_t planned = planned_cells(a->dir);
    if (run.cells.size() < planned)
      std::cout << fmt::format(
          "not finished: {} of {} cells (`octbench status {}` says which are running or "
          "pending)\n",
          run.cells.size(), planned, a->dir);
    return 0;
  };
}

}  // namespace octb
