// How far a run's training has got and how long the rest should take, read
// from the run folder alone (curves.csv of every cell) and the suite: what
// `octbench status` prints for a long run (docs/cluster.md).
//
// Contract: reads only. A cell's epoch time is measured in this run folder:
// the median seconds of the last 20 epochs timed in cells with the same configuration (the
// suite cell's key: everything but the seed), else of the same configuration on
// another dataset with the same training, validation and test counts and volume
// size (a simulated marker B against marker A; TimeLeft::similar_cells), else,
// for a configuration with no epoch done yet, of the last 20 over every cell of
// the run (TimeLeft::guessed_cells). The median, because an epoch that
// shared the cores or spanned a pause takes several times the others. A cell's epochs are its
// method's networks × its max_epochs: exact for the cosine schedule, at most for the plateau
// schedule or a time budget, either of which may stop earlier (TimeLeft::at_most). Cells that the
// cell cache will supply are counted as trained (the cache is not consulted).
#pragma once
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "octbench/run_plan.h"

namespace octb {

struct Suite;

/// What CELL_DIR/curves.csv says of a cell's training (all zero when the
/// file is missing or has no rows).
struct CellProgress {
  std::vector<double> epoch_seconds;  // each epoch row's, every network together
  int64_t network = -1;               // the last row's network index, and its epoch
  int64_t epoch = 0;
  int64_t epochs() const { return static_cast<int64_t>(epoch_seconds.size()); }
  double seconds() const;  // the rows' training seconds added up
};
CellProgress read_cell_progress(const std::string& cell_dir);
/// read_cell_progress of each of `cells` in RUN_DIR/cells, by name.
std::map<std::string, CellProgress> read_run_progress(const std::string& run_dir,
                                                      const std::vector<std::string>& cells);

struct TimeLeft {
  double seconds = 0;         // training seconds left, estimated
  int64_t epochs = 0;         // epochs left
  int64_t cells = 0;          // cells not done that train networks
  int64_t similar_cells = 0;  // of them, timed by their configuration on a dataset of their size
  int64_t guessed_cells =
      0;                  // of them, timed by the run's median epoch, not their own configuration's
  bool at_most = false;   // a cell not done has the plateau schedule or a time budget: a bound
  bool measured = false;  // some epoch of the run has been timed (else seconds is 0)
};

/// The training left of `suite`, given the states of its cells (cell_state,
/// in the suite's order or any other) and their progress (read_run_progress;
/// a cell missing from it has none).
TimeLeft estimate_time_left(const Suite& suite, const std::vector<CellState>& states,
                            const std::map<std::string, CellProgress>& progress);

/// "2 h 05 min", "14 min", "40 s".
std::string format_duration(double seconds);

}  // namespace octb
