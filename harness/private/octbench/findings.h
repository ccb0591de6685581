// Findings: a suite's [[claims]] (the paper's findings it tests, docs/findings.md)
// checked against a run with paired statistics on the per-volume errors.
#pragma once
#include <nlohmann/json.hpp>
#include <string>

#include "octbench/run_results.h"

namespace octb {

/// For every claim of run.claims, the cells of run.cells (status ok)
/// whose key matches `where` and `better`, and those matching `where` and
/// `worse`, are paired by seed; each pair's predictions.csv (in
/// CellResult::dir: RUN/cells/NAME/, or run_dir/cells/NAME/ for merged runs) gives the
/// per-volume differences d = error(worse) − error(better) on the same test
/// volumes (positive: the claim holds).
///  - one seed: the mean of d over volumes with its 95 % t-interval, and the
///    Wilcoxon signed-rank p-value;
///  - several seeds: the mean of the per-seed mean differences with its 95 %
///    t-interval and t-test p-value (each seed's Wilcoxon p is listed too).
/// Verdict: "reproduced" when the interval lies above 0, "reversed" when below,
/// "inconclusive" when it spans 0, "not run" without a complete pair.
/// `run_dir` is the run folder. A claim matching more than one cell per seed
/// and side is "not run", with why.
Findings compute_findings(const RunRecord& run, const std::string& run_dir);

/// The findings as a table every reporter renders (after the run's other
/// tables): claim, the paper's two numbers, ours, the paired difference with
/// its 95 % interval, p, verdict; the summary line as its note.
ResultTable findings_table(const Findings& findings);

/// What deciding a finding would take, in one wording for the findings
/// table's note and the before -> after table of `--decide`: "N seeds for
/// 80 % power at D (seed spread S), H CPU h more", or, past the power's
/// max_seeds, "no effect at this scale: D against a seed spread of S needs
/// more than K seeds for 80 % power". Empty without a power (one seed).
std::string power_statement(const Finding& finding);

/// One run's share of a findings table over several runs.
struct RunFindings {
  std::string suite;                      // the run's suite name, the table's first column
  Findings findings;                      // compute_findings() of that run
  std::vector<std::string> failed_cells;  // cells whose status is not "ok"
  size_t cells = 0;                       // cells in its run.json (finished, ok or not)
  size_t planned = 0;  // cells of its plan.json (0: no plan); more than `cells`: still running
};

/// Several runs' findings as one table (`octbench findings RUN...`): a "suite"
/// column before findings_table()'s columns, findings_table()'s notes of each
/// run prefixed with its suite, a note per run with failed cells or without
/// claims, and first one summary line over all the runs' findings. The
/// summary line names the runs not finished: those of `unfinished` (folders
/// without a run.json yet) and those with fewer cells than planned, so a
/// partial collection never reads as a whole one.
ResultTable findings_table(const std::vector<RunFindings>& runs,
                           const std::vector<std::string>& unfinished);

}  // namespace octb
