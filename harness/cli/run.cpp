// `octbench run SUITE.toml`: its flags as a RunRequest for the core's runner
// (octbench/suite_run.h), the split of threads into processes chosen by
// measurement (`--jobs auto`: calibrate.h), and the table printed at the end.
#include <fmt/format.h>
#include <sys/wait.h>

#include <CLI/CLI.hpp>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <optional>
#include <set>
#include <sstream>

#include "calibrate.h"
#include "octbench/atomic_file.h"
#include "octbench/blas_threads.h"
#include "octbench/cell_cache.h"
#include "octbench/cli.h"
#include "octbench/crash_report.h"
#include "octbench/dataset.h"
#include "octbench/decide.h"
#include "octbench/error.h"
#include "octbench/findings.h"
#include "octbench/method.h"
#include "octbench/preemption.h"
#include "octbench/provenance.h"
#include "octbench/reporter.h"
#include "octbench/run_cell.h"
#include "octbench/run_folder.h"
#include "octbench/run_plan.h"
#include "octbench/run_results.h"
#include "octbench/safe_path.h"
#include "octbench/suite.h"
#include "octbench/suite_run.h"
#include "octbench/version.h"
#include "process.h"

namespace fs = std::filesystem;

namespace octb {
namespace {

// What `run` was given.
struct RunArgs {
  std::string suite, scale = "paper", out, cells, shard, reporter = "console", seeds;
  std::string cache = default_cell_cache();
  std::string calibration = default_calibration_dir();
  std::vector<std::string> dataset_dirs;
  bool resume = false, cells_only = false, gather = false, no_cache = false;
  bool gather_finished = false;
  bool decide = false;  // --decide: seeds added to undecided claims (decide.h)
  int max_seeds = 10;
  double futility = 0.10;
  bool decide_all = false;
  double budget_hours = 0;
  /// --jobs: a count, or "auto" (chosen by measurement; calibrate.h); the
  /// default is $OCTBENCH_JOBS, else auto
  std::string jobs_text = default_jobs();
  int jobs = 1, threads_per_job = 1;
  static std::string default_jobs() {
    const char* e = std::getenv("OCTBENCH_JOBS");
    return e && *e ? e : "auto";
  }
};

// The arguments of `octbench run` for the same suite, scale, folder, datasets
// and globals (--plugin, --device, --log-every), with `threads` threads.
std::vector<std::string> run_command_for(const RunArgs& a, const GlobalOptions& g, int threads,
                                         const fs::path& out) {
  std::vector<std::string> c{self_exe()};
  const auto globals = child_global_args(g);
  c.insert(c.end(), globals.begin(), globals.end());
  c.insert(c.end(), {"--threads", std::to_string(threads), "run", a.suite, "--scale", a.scale,
                     "--out", out.string(), "--jobs", "1"});
  for (const auto& d : a.dataset_dirs) c.insert(c.end(), {"--dataset-dir", d});
  return c;
}

// What `run` prints as the runner works: a line as each cell starts and ends.
class ConsoleSink : public RunSink {
 public:
  void cell_started(const CellEvent& e) override {
    fmt::print("{}\n", tag(e));
    std::fflush(stdout);
  }
  void cell_left(const CellEvent& e) override {
    fmt::print("{}: running in another process, left to it\n", tag(e));
  }
  explicit ConsoleSink(bool cells_only) : cells_only_(cells_only) {}
  void jobs_ended(int done, int failed) override {
    if (cells_only_) return;  // the task's summary line follows
    fmt::print("\n{} cells: {} done, {} failed; gathering them\n", done + failed, done, failed);
    std::fflush(stdout);
  }
  void cell_finished(const CellEvent& e, CellEnd how, const CellResult& rec,
                     const RunRecord&) override {
    if (how == CellEnd::gathered) return;  // a gather, or --jobs (which printed its own line)
    if (how == CellEnd::kept)
      fmt::print("{}: finished earlier, kept\n", tag(e));
    else if (how == CellEnd::restored)
      fmt::print("{}: in the cell cache, not trained ({})\n", tag(e), rec.cached_from);
    if (!rec.ok()) {
      fmt::print("    FAILED: {}\n", rec.error);
    } else if (how == CellEnd::trained && rec.metrics) {
      const MetricValue* p = rec.metrics->find("position", "mae");
      const MetricValue* o = rec.metrics->find("orientation", "mae");
      if (p && o)
        fmt::print("    position MAE {:.2f} µm, orientation MAE {:.3f}°\n", p->mean, o->mean);
    }
    std::fflush(stdout);
  }

 private:
  bool cells_only_ = false;
  static std::string tag(const CellEvent& e) {
    return fmt::format("[{}/{}] {}", e.index + 1, e.of, e.cell.name);
  }
};

}  // namespace

OCTB_CLI_COMMAND(run, "run a suite: train and evaluate every cell, write run.json and tables")
(CLI::App& sub, const GlobalOptions& g) {
  auto a = std::make_shared<RunArgs>();
  sub.add_option("suite", a->suite, "suite .toml")->required();
  sub.add_option("--scale", a->scale, "paper | lite | smoke, or a scale the suite defines");
  sub.add_option("--out", a->out, "run folder (default results/<suite>/<timestamp>-<gitsha>)");
  sub.add_option("--cells", a->cells, "run only these cells: comma-separated cell names or globs");
  sub.add_option("--seeds", a->seeds,
                 "these seeds in place of the suite's, e.g. 4,5,6 (same as $OCTBENCH_SEEDS)");
  sub.add_option("--shard", a->shard, "I/N: run the I-th of N deterministic shares of the cells");
  sub.add_flag("--decide", a->decide,
               "add seeds, round by round, only to the cells of claims still undecided, each "
               "judged by a sequential design (alpha spending; docs/findings.md); resumable");
  sub.add_option("--max-seeds", a->max_seeds, "--decide: the most seeds a claim gets (default 10)")
      ->check(CLI::Range(3, 1000));
  sub.add_flag("--decide-all", a->decide_all,
               "--decide: judge and add seeds to every claim, not only those inconclusive at "
               "the suite's seeds");
  sub.add_option("--futility", a->futility,
                 "--decide: stop a claim as inconclusive once its conditional power (the chance "
                 "the last look decides, on the current trend) is below this (default 0.1; 0: "
                 "never)")
      ->check(CLI::Range(0.0, 0.5));
  sub.add_option("--budget-hours", a->budget_hours,
                 "--decide: CPU hours the added seeds may take at the cells' measured training "
                 "time (default: no limit)")
      ->check(CLI::Range(0.0, 1e6));
  sub.add_option("--reporter", a->reporter,
                 "table printed at the end (console, markdown, csv, latex, json)");
  sub.add_option("--dataset-dir", a->dataset_dirs,
                 "NAME=DIR: the directory an import dataset reads (repeatable)");
  sub.add_flag("--resume", a->resume,
               "skip finished cells, resume unfinished ones from their checkpoints");
  sub.add_option("--cache", a->cache,
                 "cell cache shared across runs and suites (default $OCTBENCH_CELL_CACHE, else "
                 "results/cache/cells; 'off': none; docs/cluster.md)");
  sub.add_flag("--no-cache", a->no_cache, "neither reuse nor store cached cells");
  sub.add_flag("--cells-only", a->cells_only,
               "write only the cell folders, sharing the run folder with other processes "
               "(each cell locked by one); what a SLURM array task runs");
  sub.add_flag("--gather", a->gather,
               "train nothing: collect the finished cells into run.json, tables and "
               "report.html, naming every cell that is missing; what the merge job runs");
  sub.add_option("--jobs", a->jobs_text,
                 "run this many cells at a time, each in its own process with --threads / N "
                 "threads; auto (the default, or $OCTBENCH_JOBS): the split of --threads that "
                 "trains fastest here, measured and cached (docs/suites.md)")
      ->check([](const std::string& v) -> std::string {
        if (v == "auto") return "";
        char* end = nullptr;
        const long n = std::strtol(v.c_str(), &end, 10);
        return end && *end == 0 && n >= 1 && n <= 256 ? ""
                                                      : "--jobs must be auto or a count 1..256";
      });
  sub.add_option("--calibration", a->calibration,
                 "where --jobs auto keeps its measurements (default $OCTBENCH_CALIBRATION_CACHE, "
                 "else results/cache/calibration; 'off': measure every time)");
  // what --jobs runs after each cell: a gather of the cells that ended, none called missing
  sub.add_flag("--gather-finished", a->gather_finished)->group("");
  return [a, &g] {
    a->jobs = a->jobs_text == "auto" ? 0 : std::stoi(a->jobs_text);
    if (a->jobs > 1 && a->gather)
      throw InputError(
          "--jobs runs each cell in a process of its own; it does not go with --gather");
    if (a->gather) a->jobs = 1;
    if (a->gather_finished) a->gather = true;
    if (a->cells_only && a->gather)
      throw InputError(
          "--cells-only and --gather exclude each other (a task runs cells; the "
          "merge job gathers them)");
    if (a->decide &&
        (a->cells_only || a->gather || !a->cells.empty() || !a->shard.empty() || !a->seeds.empty()))
      throw InputError(
          "--decide runs every cell of the suite and chooses the seeds itself: it does not go "
          "with --cells, --shard, --seeds, --cells-only or --gather");
    if (a->decide) a->resume = true;  // a --decide run goes on from where it stopped
    if (!a->gather) install_preemption_handlers();
    const auto& rep = reporters().at(a->reporter);
    const auto dirs = parse_dataset_dirs(a->dataset_dirs);
    // --seeds: through the environment, so that the cells' processes see it too
    if (!a->seeds.empty()) ::setenv("OCTBENCH_SEEDS", a->seeds.c_str(), 1);
    Suite s = load_suite(a->suite, a->scale, dirs);
    const fs::path out =
        a->out.empty() ? fs::path(default_run_folder(s, a->resume || a->gather)) : fs::path(a->out);
    // the folder's identity is the suite's as written; the seeds an earlier --decide added to
    // it (its decide.json) are run by every process that works in it
    const nlohmann::json identity = run_identity(s, a->scale);
    add_decided_cells(s, out.string());
    const std::vector<SuiteCell> cells = select_cells(s, a->suite, a->scale, a->cells, a->shard);
    // --jobs auto: the split of the threads chosen by measurement (cells not done yet)
    std::vector<const SuiteCell*> to_run;
    for (const auto& c : cells)
      if (!(a->resume && cell_state(out.string(), c.name).status == CellStatus::done))
        to_run.push_back(&c);
    const int budget = at::get_num_threads();
    ParallelismChoice choice;
    choice.plan = choice.baseline = {1, budget};
    if (a->jobs > 0) {
      choice.plan = {a->jobs, std::max(1, budget / a->jobs)};
      choice.why = "--jobs as given";
    } else if (g.device != "cpu") {
      choice.why = fmt::format("device {}: one process", g.device);
    } else if (to_run.empty() || budget <= 1 || a->gather) {
      choice.why = to_run.empty() || a->gather ? "no cell to run" : "one thread";
    } else {
      // a folder another run holds (or one of another suite) is refused now, not after timing
      { const RunFolder probe(out.string(), identity, true); }
      CalibrationRequest r;
      r.suite = &s;
      r.suite_file = a->suite;
      r.scale = a->scale;
      r.dataset_dir_args = a->dataset_dirs;
      r.cells = to_run;
      r.budget = budget;
      r.dir = a->calibration;
      choice = calibrate_parallelism(r, g);
    }
    a->jobs = choice.plan.jobs;
    a->threads_per_job = std::max(1, choice.plan.threads);
    // fewer threads than the budget (one cell on one thread): this process trains with them
    if (a->jobs == 1 && choice.plan.threads != budget) set_compute_threads(choice.plan.threads);

    RunRequest req;
    req.suite = &s;
    req.suite_file = a->suite;
    req.scale = a->scale;
    req.cells = a->cells;
    req.shard = a->shard;
    req.out = out.string();
    req.mode = a->gather_finished ? RunMode::gather_finished
               : a->gather        ? RunMode::gather
               : a->cells_only    ? RunMode::cells_only
                                  : RunMode::run;
    req.resume = a->resume;
    req.identity = identity;
    req.cache = a->no_cache ? "off" : a->cache;
    req.device = g.device;
    req.dataset_dirs = dirs;
    req.jobs = a->jobs;
    req.threads = a->jobs > 1 ? a->threads_per_job : at::get_num_threads();
    req.resume_command =
        fmt::format("octbench run {}{} --out {} --resume", a->suite,
                    a->scale == "paper" ? "" : " --scale " + a->scale, out.string());
    if (!a->gather) {
      fmt::print("{}\n", describe_choice(choice));
      req.parallelism = choice.to_json();
    }
    if (a->jobs > 1) {  // each cell an `octbench run --cells NAME --cells-only` of its own
      req.cell_command = run_command_for(*a, g, a->threads_per_job, out);
      req.cell_command.push_back("--cells-only");
      if (a->resume) req.cell_command.push_back("--resume");
      if (a->no_cache)
        req.cell_command.push_back("--no-cache");
      else
        req.cell_command.insert(req.cell_command.end(), {"--cache", a->cache});
    }
    fmt::print("suite {} at scale {}: {} cells -> {}{}\n", s.name, a->scale, cells.size(),
               out.string(), a->gather ? " (gathering)" : "");
    if (a->jobs > 1)
      fmt::print("{} at a time, {} thread{} each; each cell's output in {}\n", a->jobs,
                 a->threads_per_job, a->threads_per_job == 1 ? "" : "s",
                 (out / "logs" / "CELL.log").string());
    std::fflush(stdout);
    ConsoleSink sink(a->cells_only);
    std::optional<DecideOutcome> decided;
    SequentialDesign design;
    design.max_seeds = a->max_seeds;
    design.futility = a->futility;
    if (a->decide) {
      DecideOptions d;
      d.design = design;
      d.budget_hours = a->budget_hours;
      d.all_claims = a->decide_all;
      decided = decide_suite(s, req, d, sink);
    }
    const RunOutcome o = decided ? decided->last : run_suite(req, sink);
    if (a->cells_only) {
      if (a->jobs > 1)
        fmt::print(
            "\n{} cells: {} done, {} failed; run.json is written by `octbench run {} --gather "
            "--out {}`\n",
            cells.size(), o.trained, o.failed, a->suite, out.string());
      else
        fmt::print(
            "\n{} cells: {} trained, {} from the cell cache, {} failed; run.json is written "
            "by `octbench run {} --gather --out {}`\n",
            cells.size(), o.trained, o.reused, o.failed, a->suite, out.string());
      return o.failed ? 1 : 0;
    }
    std::ostringstream table;
    rep.create()->report(o.run, table);
    std::cout << "\n" << table.str();
    if (o.run.findings && !o.run.findings->findings.empty())
      fmt::print("\nfindings: {}\n", o.run.findings->summary_line());
    if (decided) {
      fmt::print(
          "\n--decide: {} round{} of added seeds, {:.2f} CPU hours of training in them; "
          "{}\n",
          decided->rounds, decided->rounds == 1 ? "" : "s", decided->cpu_hours,
          (out / "decide.json").string());
      for (const auto& c : decided->claims) fmt::print("{}\n", describe_course(c, design));
    }
    // the run's cells: with --decide, the suite's and every seed it added
    fmt::print("\nwrote {} ({} cells, {} failed{})\n", (out / "run.json").string(),
               o.run.cells.size(), o.failed,
               o.reused ? fmt::format(", {} from the cell cache", o.reused) : std::string());
    if (o.report_writes > 1)
      fmt::print("reports written {} times (after each cell), {:.2f} s in all\n", o.report_writes,
                 o.report_seconds);
    if (a->jobs > 1 && o.failed)
      fmt::print(
          "run the cells not done again: octbench run {} --scale {} --out {} --jobs {} --resume\n",
          a->suite, a->scale, out.string(), a->jobs);
    return o.failed ? 1 : 0;
  };
}

}  // namespace octb
