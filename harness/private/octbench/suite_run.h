// The suite runner: one typed request in, typed events out. `octbench run`,
// `run --jobs`, a SLURM array task (`--cells-only`) and the merge job
// (`--gather`) are this function with different requests; the command line
// only turns flags into a RunRequest and prints what its RunSink is told.
//
// One cell, in order (docs/architecture.md, "One cell's way through the
// runner"): kept from an earlier run (--resume), restored from the cell
// cache, or trained and evaluated by run_cell(), with its dataset opened once
// per run and its method built once; then its CellResult goes to the sink.
#pragma once
#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "octbench/results.h"
#include "octbench/suite.h"
#include "octbench/trainer.h"

namespace octb {

/// What a pass over the cells does with each.
enum class RunMode {
  run,              // keep (resume), restore from the cell cache or train, then report
  cells_only,       // the same without reports: a SLURM array task; the merge job gathers
  gather,           // train nothing: collect every cell's folder (done, failed or missing)
  gather_finished,  // gather only the cells that ended, none called missing
};

struct RunRequest {
  const Suite* suite = nullptr;  // as load_suite() gave it
  std::string suite_file;        // as given (messages, run.json, plan.json)
  std::string scale = "paper";
  std::string cells;  // names or globs (run_plan.h cells_match); "" = every cell
  std::string shard;  // "I/N": the I-th of N deterministic shares; "" = all
  std::string out;    // the run folder
  RunMode mode = RunMode::run;
  bool resume = false;  // keep the cells done before, resume the others from checkpoints
  /// The cell cache (cell_cache.h) to restore from and store into; "" or
  /// "off": none. Never used by a gather.
  std::string cache;
  std::string device = "cpu";
  std::string dataset_cache = "results/cache";      // where materialize_dataset() writes
  std::map<std::string, std::string> dataset_dirs;  // NAME=DIR of an import dataset
  /// The threads the cells train with (provenance; this process's own count
  /// when jobs == 1).
  int threads = 1;
  /// jobs > 1: every cell in a process of its own, `jobs` at a time, each
  /// running `cell_command` + {"--cells", NAME} (an `octbench run ...
  /// --cells-only --jobs 1` of this request). The runner gathers each cell in
  /// this process as it ends.
  int jobs = 1;
  std::vector<std::string> cell_command;
  /// The measured choice of jobs and threads (parallelism.json); null: none
  nlohmann::json parallelism;
  /// The command that goes on with this run, for messages ("octbench run ... --resume")
  std::string resume_command;
  /// The run folder's identity (run_plan.h run_identity); null: the suite's.
  /// `--decide` gives the suite's as loaded, before the seeds it added.
  nlohmann::json identity;
};

/// How a cell's record came about.
enum class CellEnd {
  trained,   // trained and evaluated here (or failed doing so)
  kept,      // resume: finished in an earlier run
  restored,  // from the cell cache (CellResult::cached_from)
  gathered,  // read from its folder (a gather, or a cell another process ran)
};

/// Which cell an event is about: the cell and its place among the request's cells.
struct CellEvent {
  const SuiteCell& cell;
  size_t index = 0, of = 0;  // 0-based
};

/// What the runner says while it works. Every function has an empty default.
struct RunSink {
  virtual ~RunSink() = default;
  /// Before the first cell.
  virtual void run_started(const RunRequest&, size_t /*cells*/) {}
  /// A cell is about to be trained (not for a kept, restored or gathered one).
  virtual void cell_started(const CellEvent&) {}
  /// An epoch of a cell trained in this process.
  virtual void epoch(const CellEvent&, const EpochRecord&) {}
  /// A cell left to another process that holds its lock (nothing recorded).
  virtual void cell_left(const CellEvent&) {}
  /// A cell ended (failed: !result.ok()). `run` holds it and the cells before it.
  virtual void cell_finished(const CellEvent&, CellEnd, const CellResult& /*result*/,
                             const RunRecord& /*run*/) {}
  /// jobs > 1: the cells' processes all ended (`done` of them done), before
  /// the run is gathered.
  virtual void jobs_ended(int /*done*/, int /*failed*/) {}
  /// The run ended; reports were written unless the mode is cells_only.
  virtual void run_finished(const RunRecord&) {}
};

struct RunOutcome {
  RunRecord run;  // aggregated, with findings (not for cells_only)
  int trained = 0, reused = 0, kept = 0, failed = 0;
  size_t cells = 0;
  /// How often run.json, the tables and report.html were written, and the
  /// wall seconds that took (with --jobs, the gathering of each ended cell too)
  int report_writes = 0;
  double report_seconds = 0;
};

/// The cells of `suite` a request selects (cells, then shard), in the suite's
/// order. Throws InputError naming the suite, the scale and its cells when
/// none matches, and for a shard not written I/N.
std::vector<SuiteCell> select_cells(const Suite& suite, const std::string& suite_file,
                                    const std::string& scale, const std::string& cells,
                                    const std::string& shard);

/// The default run folder: results/SUITE/TIMESTAMP-GITSHA, or with `newest`
/// (resume, gather) the newest existing folder of results/SUITE.
std::string default_run_folder(const Suite& suite, bool newest);

/// Runs the request (see RunMode), holding the run folder (run_folder.h) for
/// its pass, writing plan.json, and, unless cells_only, run.json, the tables
/// and report.html after every cell that ends (incrementally: cells' files
/// are read once per process). A cell that throws is recorded failed with its
/// error in CELL/failed.json; the others go on. A stop (preemption.h) throws
/// Preempted after the running cell checkpointed. Bad input throws InputError.
RunOutcome run_suite(const RunRequest& request, RunSink& sink);

/// Counters for tests: datasets opened (Dataset::open) and methods built
/// (make_method) in this process since it started.
struct RunCounters {
  int64_t datasets_opened = 0, methods_built = 0;
};
RunCounters run_counters();

}  // namespace octb
