// The typed result model: what a run measured, per cell, per configuration
// and per claim, with one JSON mapping (run.json, schema_version 2;
// docs/results-format.md). Reporters, report.html, compare and merge read a
// RunRecord; nothing else parses run.json.
#pragma once
#include <array>
#include <cstdint>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "octbench/metric.h"

namespace octb {

/// One label group's figures on one cell's test volumes ("position" in µm,
/// "orientation" in degrees): every registered metric's mean ± std over the
/// volumes, and the MAE of each component.
struct MetricGroup {
  std::string unit;                           // "um" | "deg"
  std::map<std::string, MetricValue> values;  // metric name -> mean ± std over test volumes
  std::vector<double> mae_per_component;
  std::vector<double> acc_per_component;  // Pearson per axis (optional: older files lack it)
  /// The metric, or nullptr when the cell has none of that name.
  const MetricValue* find(const std::string& metric) const;
};

/// A cell's predictive-uncertainty figures (octbench/uncertainty.h), when its
/// method predicts variances: Laves et al.'s NLL and UCE on the normalised
/// labels, uncalibrated, after σ scaling and after their auxiliary
/// recalibration, both fitted on the validation split.
struct UncertaintyFigures {
  std::string kind;  // "gaussian", "mc_dropout", "ensemble", ...
  double nll = 0, uce = 0;
  std::optional<double> sigma_scale, nll_scaled, uce_scaled, nll_aux, uce_aux;
  /// the whole block as metrics.json has it (per component, the calibration
  /// bins, the rejection curve)
  nlohmann::json detail = nlohmann::json::object();
  /// a name of kUncertaintyFigures: the figure, or nullopt
  std::optional<double> figure(const std::string& name) const;
};

/// One figure of UncertaintyFigures as every file and table names it.
struct UncertaintyFigureName {
  const char* key;     // metrics.json, run.json's groups, a suite's [[references]]
  const char* column;  // the table column
  double shown_times;  // the tables show the figure times this (UCE × 100, as Laves et al.'s logs)
};
/// The figures in table order: uncalibrated, σ-scaled, aux, each NLL then UCE.
inline constexpr std::array<UncertaintyFigureName, 6> kUncertaintyFigures{{
    {"nll", "NLL", 1},
    {"uce", "UCE ×100", 100},
    {"nll_scaled", "NLL σ-scaled", 1},
    {"uce_scaled", "UCE ×100 σ-scaled", 100},
    {"nll_aux", "NLL aux", 1},
    {"uce_aux", "UCE ×100 aux", 100},
}};

/// The test figures of one cell (evaluate_poses, plus the failures of a
/// method that registers volume by volume).
struct CellMetrics {
  int64_t n = 0;                              // test volumes
  std::map<std::string, MetricGroup> groups;  // "position", "orientation"
  std::optional<double> nmse;                 // normalised MSE with label_max
  std::vector<double> label_max;
  std::optional<int64_t> failures;  // volumes the method could not register
  std::optional<UncertaintyFigures> uncertainty;
  nlohmann::json extra = nlohmann::json::object();  // fields this version does not model
  const MetricValue* find(const std::string& group, const std::string& metric) const;
};

/// A figure over the seeds of one configuration: mean, std (N−1) and the
/// half-width of the 95 % Student-t interval across seeds; sample_std is the
/// std over test volumes averaged over seeds (what one seed's table shows).
struct Statistic {
  double mean = 0, std = 0, ci95 = 0;
  int64_t n = 0;
  std::optional<double> sample_std;
  /// Of the values of n seeds.
  static Statistic of(const std::vector<double>& values);
};

/// One cell of a run: a configuration (key) at one seed.
struct CellResult {
  std::string name;
  nlohmann::json key;  // the configuration (docs/results-format.md, "The cell key")
  int64_t seed = 0;
  std::string status;  // "ok" | "failed" | "missing"
  std::string error;   // when not ok
  double seconds = 0;
  std::optional<CellMetrics> metrics;  // when ok and evaluated
  nlohmann::json summary;              // the method's training summary, as metrics.json has it
  bool skipped = false;                // --resume kept it
  std::string cached_from;             // restored from the cell cache
  std::string run_dir;                 // merged runs: the run folder the cell's files are in
  nlohmann::json extra = nlohmann::json::object();
  bool ok() const { return status == "ok"; }
  /// The cell's folder: RUN/cells/NAME, RUN being run_dir when set.
  std::filesystem::path dir(const std::string& run_folder) const;
};

/// The cells of one configuration (every seed), aggregated by aggregate_run().
struct GroupResult {
  nlohmann::json key;
  std::vector<std::string> cells;
  int64_t failed = 0;
  /// label group -> metric -> statistic over the group's ok cells; a metric
  /// only when every ok cell has it
  std::map<std::string, std::map<std::string, Statistic>> groups;
  std::optional<Statistic> nmse;
  /// kUncertaintyFigures by key, over the seeds, each only when
  /// every ok cell has it (a method with predictive uncertainty)
  std::map<std::string, Statistic> uncertainty;
  std::optional<double> volume_failures;  // mean over seeds, for methods that report them
  bool best = false;                      // lowest position MAE of its dataset
  const Statistic* find(const std::string& group, const std::string& metric) const;
};

/// One seed's paired (or, across datasets, unpaired) difference of a claim.
struct SeedDifference {
  int64_t seed = 0, volumes = 0;
  double difference = 0, lo = 0, hi = 0, p = 1;
  bool paired = true;  // p: Wilcoxon signed-rank when paired, Welch t otherwise
  std::string better_cell, worse_cell;
  // Paired only: the median of the per-volume differences and on how many
  // volumes the better side's error is lower (-1: not known, e.g. unpaired or
  // a run.json written before these existed). A median of the other sign
  // than the mean says a few volumes carry the mean.
  double median = 0;
  int64_t better_wins = -1;
  // Each side's training budget, from its cell's summary: network-epochs
  // (the networks' epochs added up) and training seconds; 0: not known (a
  // method that trains no network, or a run.json written before these existed).
  int64_t better_epochs = 0, worse_epochs = 0;
  double better_seconds = 0, worse_seconds = 0;
  // Each side's training precision from its cell key ("fp32", "bf16"; "": a
  // method without training settings, or a run.json written before this).
  std::string better_precision, worse_precision;
};

/// An axis of the claim's label group that a paired cell has not learnt: its
/// per-axis aCC is below kLearntAxisAcc (its predictions on that axis barely
/// follow the labels), so the verdict says more about training than about the
/// claim (octbench/findings.h).
struct UnlearntAxis {
  int64_t seed = 0;
  std::string cell, axis;  // axis: t_x … theta_z
  double acc = 0;
};
constexpr double kLearntAxisAcc = 0.5;

/// A network of a paired cell that was still learning when its training
/// ended (octbench/findings.h): its best validation epoch lies in the last
/// 10 % of its epochs, or its validation loss still fell over its last epochs
/// (the least-squares slope over the last max(3, 20 %) epochs is negative and
/// at least 2 standard errors from 0). A verdict resting on it may change
/// with more training.
struct StillLearning {
  int64_t seed = 0;
  std::string cell, network;  // network: its name ("position", ...) or index
  int64_t best_epoch = 0, epochs = 0;
  /// the fitted fall of the validation loss over the window (0: no curve, or
  /// not falling) and its t-statistic (slope over its standard error)
  double decline = 0, t = 0;
  int64_t window = 0;
};

/// A claim of the suite checked on the run (octbench/findings.h).
struct Finding {
  std::string text, metric, source;
  std::optional<std::array<double, 2>> paper;  // the paper's better / worse figures
  bool paired = true;
  std::vector<SeedDifference> seeds;
  std::string verdict;                        // reproduced | reversed | inconclusive | not run
  std::string why;                            // not run: why
  std::string test;                           // the test used, in words
  std::optional<std::array<double, 2>> ours;  // better / worse, mean over seeds
  struct Difference {
    double mean = 0, lo = 0, hi = 0, p = 1;
  };
  std::optional<Difference> difference;
  std::vector<UnlearntAxis> unlearnt;         // the paired cells' axes not learnt, by seed
  std::vector<StillLearning> still_learning;  // the paired cells' networks still learning
  /// With several seeds: how many seeds the across-seed t-test would need for
  /// 80 % power at α = 0.05 (octbench/findings.h).
  struct Power {
    double sd = 0;  // the seed-to-seed standard deviation of the paired differences
    /// seeds for a difference of the observed size (0: more than max_seeds:
    /// indistinguishable from 0 at this scale), and for one of the paper's
    /// relative size (its gap as a fraction of its worse error, applied to our
    /// worse error; -1: the claim has no paper figures)
    int64_t seeds = 0, seeds_paper = -1, max_seeds = 1000;
    double effect = 0, effect_paper = 0;
    /// CPU hours the seeds still to run would take, at the cells' measured
    /// training seconds per seed (both sides; a side without randomness costs nothing more)
    double cpu_hours = 0, cpu_hours_paper = 0;
  };
  std::optional<Power> power;
};

struct Findings {
  std::vector<Finding> findings;
  /// verdict -> count (every verdict present, 0 included)
  std::map<std::string, int64_t> counts;
  /// "k of n reproduced, m reversed, r inconclusive[, x not run]".
  std::string summary_line() const;
};

/// A run: the suite's declarations and every cell, the configurations
/// aggregated, the findings.
struct RunRecord {
  int schema_version = 2;
  std::string kind = "octbench.run", suite, suite_file, description, scale, shard;
  nlohmann::json provenance = nlohmann::json::object();
  /// The suite's `metrics`: the tables' metric columns (empty: the default columns)
  std::vector<std::string> table_metrics;
  /// The suite's [[tables]], [[references]] and [[claims]] as load_suite()
  /// validated them (docs/suites.md).
  nlohmann::json tables = nlohmann::json::array(), references = nlohmann::json::array(),
                 claims = nlohmann::json::array();
  std::vector<CellResult> cells;
  /// By suite dataset name: the first cell's metrics.json "dataset" record
  /// (path, content hash, source, split sizes), its "files" pointing at that
  /// cell's files.csv (every volume's split and source file). Omitted when empty.
  nlohmann::json datasets = nlohmann::json::object();
  std::vector<GroupResult> groups;  // aggregate_run()
  std::optional<Findings> findings;
  nlohmann::json extra = nlohmann::json::object();  // fields this version does not model
};

/// The JSON mapping, one per type. from_json accepts what to_json writes and
/// earlier versions' files (missing fields default); a field of the wrong type
/// throws InputError naming its path, prefixed by `where` (the file).
nlohmann::json to_json(const MetricGroup& g);
nlohmann::json to_json(const CellMetrics& m);
nlohmann::json to_json(const Statistic& s);
nlohmann::json to_json(const CellResult& c);
nlohmann::json to_json(const GroupResult& g);
nlohmann::json to_json(const Finding& f);
nlohmann::json to_json(const Findings& f);
nlohmann::json to_json(const RunRecord& r);
CellMetrics cell_metrics_from_json(const nlohmann::json& j, const std::string& where);
CellResult cell_from_json(const nlohmann::json& j, const std::string& where);
Findings findings_from_json(const nlohmann::json& j, const std::string& where);
RunRecord run_from_json(const nlohmann::json& j, const std::string& where);

}  // namespace octb
