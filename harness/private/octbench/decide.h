// `octbench run SUITE --decide`: seeds added, round by round, only to the
// cells of the claims still undecided, each claim judged after every round by
// the sequential design of octbench/sequential.h (docs/findings.md, "Deciding
// with more seeds").
#pragma once
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "octbench/run_results.h"
#include "octbench/sequential.h"
#include "octbench/suite.h"
#include "octbench/suite_run.h"

namespace octb {

struct DecideOptions {
  /// the design: max_seeds is the last look (--max-seeds), first_look the first
  SequentialDesign design;
  /// CPU hours the added seeds may take at the cells' measured training time
  /// (0: no limit; --budget-hours)
  double budget_hours = 0;
  /// false (the default): only the claims inconclusive at the suite's own seeds
  /// are judged by the design and given seeds; the others keep their fixed-seed
  /// verdict (docs/findings.md says what that does to the false-verdict rate).
  /// true (--decide-all): every claim.
  bool all_claims = false;
};

/// One claim's course under --decide.
struct ClaimCourse {
  std::string text;
  std::string before;  // the fixed-seed verdict of the first round (findings.h)
  SequentialVerdict verdict;
  std::vector<int64_t> seeds;  // the seeds its paired differences came from
  double cpu_hours = 0;  // training time of the cells --decide added for it (cache restores: 0)
  std::string why;  // why it stopped without a decision ("", "budget", "futile: ...", "no ...")
  bool targeted = true;  // judged by the design (false: decided by the suite's seeds)
};

/// The line `run --decide` and the decide job print for a claim's course:
/// "  BEFORE -> NOW  N seeds, mean difference M, p P at level L (why): TEXT",
/// or "no look yet (the first is at K seeds)" before the first look.
std::string describe_course(const ClaimCourse& c, const SequentialDesign& d);

struct DecideOutcome {
  std::vector<ClaimCourse> claims;
  int rounds = 0;        // rounds of added seeds
  double cpu_hours = 0;  // training time of every added cell (cache restores: 0)
  RunOutcome last;       // the last round's run
};

/// The cells an earlier --decide added to the run folder `out` (its
/// decide.json), added to `s`: each a copy of a suite cell with another
/// seed. No decide.json: nothing. A decide.json that names a cell `s` does
/// not have: InputError naming it.
void add_decided_cells(Suite& s, const std::string& out);

/// Runs `base` (its suite as loaded; `base.identity` set from it), then, while
/// a claim is undecided (its sequential verdict "continue") and the budget
/// allows, adds the next seed to the configurations the undecided claims
/// compare (cheapest expected decision first: fewest seeds still needed for
/// 80 % power, times their CPU hours), records the round in OUT/decide.json
/// and runs again with resume (cells done are kept; the cell cache restores
/// any it holds). Resumable: run again with the same folder and it goes on
/// from decide.json. Writes OUT/decide.json with every claim's course.
DecideOutcome decide_suite(Suite& suite, const RunRequest& base, const DecideOptions& o,
                           RunSink& sink);

/// The rounds of added seeds OUT/decide.json records (0: none, or no file).
int decide_rounds_recorded(const std::string& out);

/// One look of a --decide run whose rounds run elsewhere (the SLURM decide job
/// of `submit --slurm --decide`, which runs after each round's array).
struct DecideStep {
  DecideOutcome outcome;
  std::vector<std::string> added;     // the next round's cells; none: the run is decided
  std::vector<std::string> not_done;  // cells failed or missing: no look was taken
};

/// Gathers the run folder (`gather`: a RunRequest in RunMode::gather, its
/// suite with add_decided_cells applied), and when every cell is done judges
/// each claim as decide_suite() does after a round and records the next round
/// in decide.json, its cells added to `suite`. A cell failed or missing: no
/// look, decide.json says so (`stopped`), and `not_done` names them.
DecideStep decide_step(Suite& suite, const RunRequest& gather, const DecideOptions& o,
                       RunSink& sink);

/// One --decide run folder's share of decided_table().
struct DecidedRun {
  std::string suite;
  nlohmann::json decide;  // its decide.json
  Findings findings;      // compute_findings() of its run (power, cells still learning)
  /// "CPU (oneDNN ISA), N thread(s)" -> how many of its finished cells ran so
  /// (from each cell's metrics.json provenance); a note under the table
  std::map<std::string, int> machines;
};

/// The before -> after table of `octbench findings` over --decide run folders:
/// a row per claim of each decide.json (suite, finding, the fixed-seed verdict
/// before, the sequential verdict after and why it stopped, the seeds it rests
/// on, the mean difference, p against the look's level, the CPU hours of the
/// seeds added for it, how many of the cells it rests on are still learning,
/// and for a claim not decided its power statement and conditional power),
/// a summary note first, and a note under each claim decided on cells still
/// learning.
ResultTable decided_table(const std::vector<DecidedRun>& runs);

}  // namespace octb
