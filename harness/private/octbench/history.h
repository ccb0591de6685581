// The history of nightly runs (docs/nightly.md): DIR/history.json lists every
// run `octbench nightly` recorded, with what makes runs comparable (machine
// class, suite hash, datasets) and each configuration's per-seed figures, and
// the runs accepted as baselines. decide() judges one run against its series.
//
// The decision, per configuration × metric (position and orientation MAE):
//  - The series: the contiguous runs ending at the run judged with the same
//    machine class (CPU, oneDNN ISA, threads, LibTorch, device) and the same
//    suite (file hash and scale). A change of class starts a new series.
//  - The baseline: the last accepted run in the series, else its first run.
//  - The reference: the baseline's seeds and those of the runs after it that
//    were not themselves regressions (the last `lookback` of them).
//  - The noise: the seed-to-seed standard deviation pooled within runs (a code
//    change is a new draw of training noise, so seeds are the unit).
//  - Regression: the run's mean is above the reference's by more than the
//    practical threshold max(abs, rel × reference) AND a one-sided t-test of
//    the two means with the pooled noise gives p < alpha. Improvement alike.
//  - The step: when a run regresses, the split of the series (from the
//    baseline) into before and after that maximises the two-sample t of the
//    pooled seeds names the last good and the first bad run.
#pragma once
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

namespace octb {

struct HistoryRun {
  std::string id, date, git_sha;  // id: DATE-SHA; date YYYY-MM-DD
  bool dirty = false;
  nlohmann::json machine = nlohmann::json::object();  // cpu, isa, threads, libtorch, device
  std::string suite_file, suite_hash, scale;
  std::vector<int64_t> seeds;
  nlohmann::json datasets = nlohmann::json::object();  // name -> content hash
  std::string dir;                                     // the run folder, relative to DIR
  std::string command;                                 // what reruns it
  /// configuration label -> metric ("position.mae", "orientation.mae") -> one value per seed
  std::map<std::string, std::map<std::string, std::vector<double>>> values;
  /// configuration label -> its cell names in the run
  std::map<std::string, std::vector<std::string>> cells;
  /// The series key: machine class + suite hash + scale, canonical text.
  std::string series_key() const;
};

struct Acceptance {
  std::string run, reason, date;
};

struct History {
  int schema_version = 1;
  std::vector<HistoryRun> runs;
  std::vector<Acceptance> accepted;
  const HistoryRun* find(const std::string& id) const;
};

/// Reads DIR/history.json; a missing file is an empty history. A damaged or
/// hand-edited file throws InputError naming the file and the field
/// ("history.json: runs[3].values.x.position.mae[1]: must be a number").
History read_history(const std::string& file);
nlohmann::json to_json(const History& h);
/// Atomically (temporary file, fsync, rename).
void write_history(const std::string& file, const History& h);

struct DecisionOptions {
  double alpha = 1e-4;  // one-sided, per configuration × metric and run
  double position_abs_um = 1.0, orientation_abs_deg = 0.01, rel = 0.05;
  int lookback = 20;  // reference runs at most
};

struct SeriesDecision {
  std::string label, metric;
  std::string verdict;  // "same" | "regression" | "improvement" | "first" (nothing to compare)
  double reference_mean = 0, mean = 0, change = 0, threshold = 0, t = 0, p = 1, noise_sd = 0;
  int64_t reference_runs = 0, reference_seeds = 0, seeds = 0;
  bool tested = false;  // false: no noise estimate (one seed everywhere): threshold only
  /// For a regression: the run at which the lasting shift began, and the one before it.
  std::string first_bad, last_good;
};

struct RunDecision {
  std::string run;
  std::string series_start;  // the first run of the series
  std::string baseline;      // the accepted (or first) run it is judged against
  bool new_series = false;   // the class changed here: nothing to compare
  std::string why_new;       // what changed ("CPU 'x' -> 'y'", "suite hash ...")
  std::vector<SeriesDecision> series;
  int regressions() const;
};

/// Judges runs[index] (0-based) of `h`; runs before it are judged as needed.
RunDecision decide(const History& h, size_t index, const DecisionOptions& o = {});
/// decide() of every run, in one pass over the history (what history.html and
/// `octbench history` show).
std::vector<RunDecision> decide_all(const History& h, const DecisionOptions& o = {});

/// history.html: per configuration × metric a chart of the runs' means with
/// their 95 % intervals across seeds, the baseline, the step of a regression
/// and the series changes; regressions first; then the table of runs.
std::string history_html(const History& h, const DecisionOptions& o = {});

/// The practical threshold of a metric for a reference mean.
double practical_threshold(const std::string& metric, double reference, const DecisionOptions& o);

}  // namespace octb
