// A run folder's plan and the state of its cells (docs/cluster.md).
//
// DIR/plan.json, written when a run or a submission first uses the folder,
// names the suite file, the scale, the dataset directories and every cell of
// the suite, so that `octbench status` and `submit --retry-failed` know the
// cells that have not started. A cell's state is read from its folder alone:
//   done     metrics.json with status "ok"
//   failed   metrics.json with status "failed", or failed.json (the error of a
//            task that threw)
//   running  another process holds CELL/.lock
//   pending  none of these (checkpointed: a checkpoint is there to resume from)
#pragma once
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace octb {

struct Suite;

struct RunPlan {
  std::string suite, suite_file, scale;
  std::map<std::string, std::string> dataset_dirs;
  std::vector<std::string> cells;
  nlohmann::json to_json() const;
};

/// The plan of `suite` run at `scale` from `suite_file` (made absolute).
RunPlan make_run_plan(const Suite& suite, const std::string& suite_file, const std::string& scale,
                      const std::map<std::string, std::string>& dataset_dirs);

/// The identity a RunFolder checks: {"suite", "scale", "suite_hash"}, the hash
/// over every cell's name, key and seed.
nlohmann::json run_identity(const Suite& suite, const std::string& scale);

/// --dataset-dir NAME=DIR values as {NAME: DIR}; InputError naming a bad one.
std::map<std::string, std::string> parse_dataset_dirs(const std::vector<std::string>& values);

/// Writes DIR/plan.json (atomically) unless it holds the same plan.
void write_run_plan(const std::string& dir, const RunPlan& plan);
/// InputError naming the file when it is missing or damaged.
RunPlan read_run_plan(const std::string& dir);
/// The cells DIR/plan.json lists; none when the folder has no plan.json. A
/// run.json with fewer cells belongs to a run not finished (it is written
/// after every cell).
std::vector<std::string> planned_cell_names(const std::string& dir);
/// planned_cell_names(dir).size().
size_t planned_cells(const std::string& dir);

enum class CellStatus { done, failed, running, pending };
const char* to_string(CellStatus s);

struct CellState {
  std::string name;
  CellStatus status = CellStatus::pending;
  std::string reason;  // failed: the error
  bool checkpointed = false;
  bool cached = false;  // restored from the cell cache
  nlohmann::json task;  // task.json: host, pid, SLURM job ids, started
};
CellState cell_state(const std::string& run_dir, const std::string& cell);

/// Whether `name` is one of the cells a --cells value names: comma-separated
/// cell names or globs (fnmatch); an empty value names every cell.
bool cells_match(const std::string& patterns, const std::string& name);

/// task.json: who runs the cell now (host, pid, SLURM_JOB_ID,
/// SLURM_ARRAY_JOB_ID, SLURM_ARRAY_TASK_ID, start time).
nlohmann::json current_task();

/// While `octbench run` runs cells of a run folder, RUN_DIR/selections/HOST-PID.json
/// names the cells it will run (all of them, or those --cells / --shard pick), so
/// that `status` can tell a pending cell some process will train from one that
/// none will. The destructor removes the file; the file of a process that was
/// killed names a pid that is gone, which live_cell_selections ignores and the
/// next CellSelection on that host removes.
class CellSelection {
 public:
  CellSelection(const std::string& run_dir, const std::vector<std::string>& cells);
  ~CellSelection();
  CellSelection(const CellSelection&) = delete;
  CellSelection& operator=(const CellSelection&) = delete;

 private:
  std::string path_;
};

/// The cells that the selections of live processes name: on this host those whose
/// pid runs; another host's count as live (its pids cannot be checked from here).
/// nullopt when no live process has a selection.
std::optional<std::set<std::string>> live_cell_selections(const std::string& run_dir);

}  // namespace octb
