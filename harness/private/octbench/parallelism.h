// How many cells of a suite run at once, and with how many threads each
// (`run --jobs auto`, `--threads auto`): chosen by measurement, one
// configuration at a time, and kept per machine class (docs/suites.md,
// "Threads and processes").
#pragma once
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

namespace octb {

/// `jobs` cells at a time, each in a process of its own with `threads` threads.
struct Plan {
  int jobs = 1, threads = 1;
  bool operator==(const Plan& o) const { return jobs == o.jobs && threads == o.threads; }
  /// "2 × 1 thread", "1 × 2 threads"
  std::string str() const;
};

/// The plans of at most `budget` threads in all and at most `max_jobs`
/// processes (the cells there are to run): (j, budget / j) for every j that
/// divides `budget` and for the largest j, then that many processes of one
/// thread each when those had more (on 2 cores with one cell: 1 × 2 and
/// 1 × 1; with several: 1 × 2 and 2 × 1). One process first; empty for
/// budget < 1.
std::vector<Plan> candidate_plans(int budget, int max_jobs);

/// What one plan gave for one configuration: the training samples per second
/// of its processes together, while all of them trained at once.
struct PlanTiming {
  Plan plan;
  double samples_per_s = 0;
  std::vector<double> per_process;  // samples/s of each process
};

/// One configuration's calibration: what it is (the method's configuration,
/// the stored volume shape, batch, precision, EMA, with the machine class),
/// each plan's timing, and the weight of the configuration in the run at hand
/// (training samples to go: cells × epochs × training volumes).
struct ConfigTiming {
  std::string key;  // calibration_key(config)
  nlohmann::json config;
  std::vector<PlanTiming> plans;
  std::string date;
  double seconds = 0;       // what measuring it took
  double work = 0;          // set by the caller, not stored
  bool from_cache = false;  // not stored
  const PlanTiming* find(const Plan& p) const;
};

/// The chosen plan, the single-process plan it is compared with, and why.
struct ParallelismChoice {
  Plan plan, baseline;
  /// the baseline's estimated training time over the chosen plan's (1 when the
  /// plan was given or nothing was timed)
  double ratio = 1;
  bool measured = false;  // false: given, or nothing to choose between
  int configs_timed = 0, configs_total = 0, configs_from_cache = 0;
  std::string why;  // one line for the run's output
  nlohmann::json to_json() const;
};

/// The plan with the least estimated training time, sum over the timed
/// configurations of work / samples_per_s (a configuration lacking a plan's
/// timing rules that plan out). With nothing timed: one process with every
/// thread of `budget`.
ParallelismChoice choose_plan(const std::vector<ConfigTiming>& timed, int budget,
                              int configs_total);

/// What a calibration is valid for besides the configuration: CPU model and
/// flags, oneDNN's ISA, LibTorch version, the core count and the OpenMP wait
/// policy and spin count the cells run with.
nlohmann::json machine_class();

/// The file name's key of a configuration (with machine_class()).
std::string calibration_key(const nlohmann::json& config);

/// $OCTBENCH_CALIBRATION_CACHE, else results/cache/calibration.
std::string default_calibration_dir();

/// The stored calibration of `key` in `dir`, or nullopt when there is none
/// or it cannot be read (a damaged entry is measured again: `warning` says so).
std::optional<ConfigTiming> read_calibration(const std::string& dir, const std::string& key,
                                             std::string* warning = nullptr);

/// A configuration's plans as the cache and `calibrate --json` write them:
/// [{jobs, threads, samples_per_s, per_process}, ...].
nlohmann::json plans_to_json(const std::vector<PlanTiming>& plans);

/// Stores `t` as DIR/KEY.json (atomic).
void write_calibration(const std::string& dir, const ConfigTiming& t);

}  // namespace octb
