// The runner's cells in processes of their own (`octbench run --jobs N`), N
// at a time (docs/suites.md); private to the core (suite_run.cpp). Small
// networks use two cores better as two 1-thread trainings than as one
// 2-thread one, and a crash ends one cell's process, not the run.
#pragma once
#include <functional>
#include <string>
#include <vector>

namespace octb {

struct CellJobs {
  std::vector<std::string> cells;    // the cells to run, in the suite's order
  std::vector<std::string> command;  // octbench and its arguments for one cell, less `--cells`
  std::string out;                   // the run folder
  int jobs = 2;
  bool resume = false;  // cells done before are kept, not started
};

struct JobsOutcome {
  int done = 0, failed = 0;
};

/// Runs `command --cells NAME` for every cell, `jobs` processes at a time, in
/// the cells' order, each with stdout and stderr in OUT/logs/NAME.log. Prints
/// a line as each cell starts and ends (with its MAE, or its error and log;
/// with `resume`, a cell done before is kept and not started),
/// and while cells run, a progress line when one is due (progress.h; every
/// minute on a terminal). Calls after_each(cell) after each cell ends. When a stop
/// is requested (preemption.h), starts no more cells, passes the signal on to
/// the running ones (they checkpoint) and throws Preempted once they ended.
JobsOutcome run_cell_jobs(const CellJobs& jobs,
                          const std::function<void(const std::string&)>& after_each);

}  // namespace octb
