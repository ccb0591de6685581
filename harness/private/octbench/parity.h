// `octbench parity A B`: two runs of one suite whose cells differ only in
// their training settings (bf16 against fp32, another thread count's numbers,
// a new optimiser default), compared configuration by configuration: each
// one's MAE in both, their difference paired by seed against the
// seed-to-seed spread, and every claim's verdict in both (docs/findings.md,
// "Is a training setting harmless?").
//
// Contract: configurations are matched by their cell key without its
// `training` (the method's resolved parameters and the dataset); the training
// fields that differ are reported, not required to be one. A configuration in
// one run only is listed, not compared. Claims are recomputed from each
// run's cells (compute_findings) and matched by their text. Reads only.
#pragma once
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "octbench/paired_stats.h"
#include "octbench/results.h"
#include "octbench/run_results.h"

namespace octb {

/// One configuration and one MAE (position or orientation) in both runs.
struct ParityRow {
  std::string config;          // its cells' name without the seed ("markerA-inception-vol-3d")
  std::string metric;          // "position.mae" | "orientation.mae"
  std::string unit;            // "µm" | "°"
  std::vector<int64_t> seeds;  // the seeds both runs have (ok cells)
  Statistic a, b;              // the MAE over those seeds in each run
  MeanInterval difference;     // B − A paired by seed: mean, 95 % t-interval over seeds, p
  double seed_sd = 0;          // the seed-to-seed sample sd of A's MAE (0: one seed)
  double ratio = 0;            // |difference| / seed_sd (0 when seed_sd is 0)
};

/// One claim's verdict in both runs.
struct ParityClaim {
  std::string text, a, b;  // verdicts ("not run" when a run lacks the claim)
  double a_mean = 0, b_mean = 0;
  bool changed = false;
};

struct ParityReport {
  std::string a_dir, b_dir;
  /// training field -> {"a": value, "b": value} for every field that differs
  /// between matched configurations (a field a key leaves out: its default,
  /// written "fp32 (default)")
  nlohmann::json training_differs = nlohmann::json::object();
  std::vector<ParityRow> rows;
  std::vector<ParityClaim> claims;
  std::vector<std::string> only_a, only_b;  // configurations in one run only
  int verdicts_changed() const;
  /// The row with the largest ratio (nullptr: none with a seed spread).
  const ParityRow* largest() const;
  nlohmann::json to_json() const;
  /// The configurations table and the claims table, with the summary first in
  /// the notes.
  std::vector<ResultTable> tables() const;
};

/// A and B compared; InputError when no configuration is in both.
ParityReport compare_parity(const RunRecord& a, const std::string& a_dir, const RunRecord& b,
                            const std::string& b_dir);

}  // namespace octb
