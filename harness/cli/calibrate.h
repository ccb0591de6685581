// Choosing a run's threads and processes by measurement (`run --jobs auto`,
// `octbench calibrate`; octbench/parallelism.h has the decision and the cache).
#pragma once
#include <optional>
#include <string>
#include <vector>

#include "octbench/cli.h"
#include "octbench/parallelism.h"
#include "octbench/suite.h"

namespace octb {

struct CalibrationRequest {
  const Suite* suite = nullptr;
  std::string suite_file, scale;
  std::vector<std::string> dataset_dir_args;  // --dataset-dir NAME=DIR, passed to the children
  std::vector<const SuiteCell*> cells;        // the cells to run
  int budget = 1;                             // threads in all
  std::string dir;                            // calibration cache ("off": none)
  bool again = false;                         // measure even what the cache holds
  double seconds = 3;                         // timed wall time per plan
  /// beyond the largest configuration, time more only while measuring stays
  /// below this share of the run's estimated training time
  double max_share = 0.05;
  bool print_table = false;  // `octbench calibrate`: every configuration's plans
};

/// Times every plan of candidate_plans(budget, cells) on the run's
/// configurations (largest first, while measuring is cheap against the run;
/// what the cache holds is not timed again), prints what it does, and returns
/// the choice with its reason in `why`. `timed`, when given, gets the timings.
ParallelismChoice calibrate_parallelism(const CalibrationRequest& r, const GlobalOptions& g,
                                        std::vector<ConfigTiming>* timed = nullptr);

/// The one line a run prints of a choice ("2 cells at a time, 1 thread each:
/// 1.93× the training samples/s of 1 × 2 threads on this CPU (...)").
std::string describe_choice(const ParallelismChoice& c);

}  // namespace octb
