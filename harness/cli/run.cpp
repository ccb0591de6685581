// `octbench run SUITE.toml`: a suite's cells, in this process or in processes
// of their own (`--jobs`, chosen by measurement with `auto`: calibrate.h).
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
#include "octbench/cell_cache.h"
#include "octbench/cli.h"
#include "octbench/crash_report.h"
#include "octbench/dataset.h"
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
#include "octbench/version.h"
#include "process.h"
#include "run_jobs.h"

namespace fs = std::filesystem;

namespace octb {
namespace {

nlohmann::json load_json(const fs::path& p) {
  std::ifstream f(p);
  if (!f) throw InputError(fmt::format("'{}' is missing", p.string()));
  auto j = nlohmann::json::parse(f, nullptr, false);
  if (j.is_discarded()) throw InputError(fmt::format("'{}' is not valid JSON", p.string()));
  return j;
}

// The training seconds of a cell's networks (its metrics.json summary).
double training_seconds(const nlohmann::json& summary) {
  double secs = 0;
  if (summary.is_object())
    for (const auto& n : summary.value("networks", nlohmann::json::array()))
      secs += n.value("seconds", 0.0);
  return secs;
}
// What `run` was given.
struct RunArgs {
  std::string suite, scale = "paper", out, cells, shard, reporter = "console", seeds;
  std::string cache = default_cell_cache();
  std::string calibration = default_calibration_dir();
  std::vector<std::string> dataset_dirs;
  bool resume = false, cells_only = false, gather = false, no_cache = false;
  bool gather_finished = false;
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

// `run --jobs N`: every cell in a process of its own (`--cells NAME
// --cells-only`), N at a time, run.json and the reports gathered after each;
// at the end the whole run is gathered, as the merge job of a SLURM array does.
int run_in_jobs(const RunArgs& a, const GlobalOptions& g, const Suite& s,
                const std::vector<SuiteCell>& cells, const fs::path& out) {
  // the datasets first, here, with their progress on this terminal (the cells'
  // processes would each wait on the first one's, with their output in a log)
  std::set<std::string> made;
  for (const auto& c : cells)
    if (!made.count(c.dataset) &&
        !(a.resume && cell_state(out.string(), c.name).status == CellStatus::done)) {
      (void)materialize_dataset(s.datasets.at(c.dataset), (fs::path("results") / "cache").string());
      made.insert(c.dataset);
    }
  // the plan's threads per cell (--jobs N: --threads / N)
  const int per_job = std::max(1, a.threads_per_job);
  CellJobs j;
  j.out = out.string();
  j.jobs = a.jobs;
  j.resume = a.resume;
  for (const auto& c : cells) j.cells.push_back(c.name);
  j.command = run_command_for(a, g, per_job, out);
  j.command.push_back("--cells-only");
  if (a.resume) j.command.push_back("--resume");
  if (a.no_cache)
    j.command.push_back("--no-cache");
  else
    j.command.insert(j.command.end(), {"--cache", a.cache});
  // with the cells' thread count, which run.json's provenance then records
  auto gather = run_command_for(a, g, per_job, out);
  gather.insert(gather.end(), {"--gather", "--reporter", a.reporter});
  if (!a.cells.empty()) gather.insert(gather.end(), {"--cells", a.cells});
  if (!a.shard.empty()) gather.insert(gather.end(), {"--shard", a.shard});
  auto wait_for = [](pid_t pid) {
    int status = 0;
    while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
    }
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  };
  fmt::print("{} at a time, {} thread{} each; each cell's output in {}\n", a.jobs, per_job,
             per_job == 1 ? "" : "s", (out / "logs" / "CELL.log").string());
  std::fflush(stdout);
  auto partial = gather;
  partial.push_back("--gather-finished");
  const auto outcome = run_cell_jobs(j, [&] {
    if (!a.cells_only) (void)wait_for(spawn_process(partial, "/dev/null"));
  });
  if (a.cells_only) {  // a SLURM array task: the merge job gathers
    fmt::print(
        "\n{} cells: {} done, {} failed; run.json is written by `octbench run {} --gather "
        "--out {}`\n",
        cells.size(), outcome.done, outcome.failed, a.suite, out.string());
    return outcome.failed ? 1 : 0;
  }
  fmt::print("\n{} cells: {} done, {} failed; gathering them\n", cells.size(), outcome.done,
             outcome.failed);
  std::fflush(stdout);
  const int rc = wait_for(spawn_process(gather, ""));
  if (outcome.failed)
    fmt::print(
        "run the cells not done again: octbench run {} --scale {} --out {} --jobs {} --resume\n",
        a.suite, a.scale, out.string(), a.jobs);
  return rc;
}

// One process's pass over cells of a suite (`run`, `run --cells-only`, `run
// --gather`): each cell's record, which is gathered from its folder, kept from
// an earlier run (--resume), restored from the cell cache, or trained.
class CellsRun {
 public:
  CellsRun(const RunArgs& a, const GlobalOptions& g, const Suite& s, fs::path out, RunRecord& run)
      : a_(a),
        g_(g),
        s_(s),
        out_(std::move(out)),
        run_(run),
        cell_cache_(a.cache),
        use_cache_(!a.no_cache && !a.gather && a.cache != "off") {
    // A cell --resume keeps carries over what the earlier run.json says of it: the
    // seconds it took when it ran, and the cache entry it came from.
    if (a.resume && !a.gather && fs::exists(out_ / "run.json")) {
      try {
        for (auto& c : read_run(out_.string()).cells) earlier_cells_[c.name] = std::move(c);
      } catch (const std::exception& e) {
        fmt::print(
            "note: the earlier {} cannot be read ({}); kept cells get their networks' "
            "training seconds\n",
            (out_ / "run.json").string(), std::string(e.what()).substr(0, 160));
      }
    }
  }

  /// --gather: the record of a cell from its folder (done, failed or missing);
  /// false for a cell not ended yet when only finished cells are gathered.
  bool gather(const SuiteCell& c, const fs::path& dir, CellResult& rec) {
    const CellState st = cell_state(out_.string(), c.name);
    if (a_.gather_finished &&
        (st.status == CellStatus::pending || st.status == CellStatus::running))
      return false;
    if (st.status == CellStatus::done) {
      take_metrics(c, dir, load_json(dir / "metrics.json"), rec);
      // the training time the cell's task spent (the gather itself took none)
      rec.seconds = training_seconds(rec.summary);
    } else if (st.status == CellStatus::failed) {
      rec.status = "failed";
      rec.error = st.reason;
    } else {
      rec.status = "missing";
      rec.error = st.status == CellStatus::running
                      ? fmt::format("still running ({}): gather again when it ends", st.task.dump())
                      : fmt::format(
                            "not run: no metrics.json in '{}' (`octbench submit --retry-failed {}` "
                            "runs it)",
                            dir.string(), out_.string());
    }
    return true;
  }

  /// --resume: a cell that finished in an earlier run is kept (true), with the
  /// seconds it took then.
  bool keep_earlier(const SuiteCell& c, const fs::path& dir, const std::string& tag,
                    CellResult& rec, std::optional<double>& seconds) {
    if (!a_.resume || !fs::exists(dir / "metrics.json")) return false;
    const nlohmann::json earlier = load_json(dir / "metrics.json");
    if (!earlier.is_object() || earlier.value("status", "") != "ok") return false;
    take_metrics(c, dir, earlier, rec);
    rec.skipped = true;
    if (auto e = earlier_cells_.find(c.name);
        e != earlier_cells_.end() && e->second.ok() && e->second.summary == rec.summary) {
      seconds = e->second.seconds;
      rec.cached_from = e->second.cached_from;
    } else {  // no earlier record of it: what its own folder says
      const auto cached =
          fs::exists(dir / "cached.json") ? load_json(dir / "cached.json") : nlohmann::json();
      rec.cached_from = cached.is_object() ? cached.value("entry", "") : "";
      seconds = rec.cached_from.empty() ? training_seconds(rec.summary) : 0.0;
    }
    fmt::print("{}: finished earlier, kept\n", tag);
    return true;
  }

  /// The cell from the cell cache when it holds the cell's key, else trained
  /// (and stored in the cache when it ends ok).
  void restore_or_train(const SuiteCell& c, const fs::path& dir, const std::string& tag,
                        CellResult& rec) {
    if (!dataset_paths_.count(c.dataset))
      dataset_paths_[c.dataset] =
          materialize_dataset(s_.datasets.at(c.dataset), (fs::path("results") / "cache").string());
    std::optional<CellKey> key;
    if (use_cache_ && c.train.time_budget_s <= 0) {  // a wall-clock budget is not repeatable
      if (!dataset_hashes_.count(c.dataset))
        dataset_hashes_[c.dataset] =
            dataset_content_hash(*Dataset::open(dataset_paths_[c.dataset]));
      TrainOptions t = c.train;
      t.device = g_.device;
      const auto& me = methods().at(c.method);
      key = cell_cache_key(
          make_method(c.method, c.method_params)->config(), dataset_hashes_[c.dataset],
          s_.datasets.at(c.dataset).label_max, t.to_json(), at::get_num_threads(),
          file_param_hashes(me.params, resolve_params_or_throw(me.params, c.method_params,
                                                               "method '" + c.method + "'")));
    }
    if (const auto entry = key ? cell_cache_.find(key->hex) : std::nullopt) {
      cell_cache_.restore(key->hex, dir.string());
      take_metrics(c, dir, load_json(dir / "metrics.json"), rec);
      rec.cached_from = fs::absolute(*entry).string();
      ++reused;
      fmt::print("{}: in the cell cache, not trained ({})\n", tag, rec.cached_from);
      return;
    }
    fmt::print("{}\n", tag);
    std::fflush(stdout);
    std::error_code ec;
    fs::remove(dir / "failed.json", ec);
    const nlohmann::json task = current_task();
    write_text_atomic((dir / "task.json").string(), task.dump(2) + "\n");
    // For trying a cluster setup's failure path (docs/cluster.md).
    if (const char* f = std::getenv("OCTBENCH_INJECT_FAILURE"); f && *f && cells_match(f, c.name))
      throw Error(
          fmt::format("injected failure (OCTBENCH_INJECT_FAILURE={}): the cell was not run", f));
    CellRequest req(dataset_paths_[c.dataset], dir.string());
    req.method = c.method;
    req.method_params = c.method_params;
    req.train = c.train;
    req.train.device = g_.device;
    req.resume = a_.resume;
    req.print_epochs = false;
    const auto& lm = s_.datasets.at(c.dataset).label_max;
    if (lm.size() == 6) req.label_max = Eigen::Map<const Eigen::VectorXd>(lm.data(), 6);
    // a crash (a plugin's bug, say) names this cell, records it as failed and
    // says how to go on; the cells finished before it are on disk already
    const std::string resume =
        fmt::format("`octbench run {}{} --out {} --resume`", a_.suite,
                    a_.scale == "paper" ? "" : " --scale " + a_.scale, out_.string());
    const CrashContext crash(
        fmt::format("cell {} of suite {}", c.name, s_.name),
        a_.cells_only ? fmt::format("`octbench submit --retry-failed {}` (a SLURM run) or {} runs "
                                    "it again",
                                    out_.string(), resume)
                      : resume + " goes on from this cell",
        (dir / "failed.json").string(), "{\n  \"error\": \"crashed with ",
        ": a bug in octbench, a plugin or a library; the backtrace is in the run's "
        "log\",\n  \"task\": " +
            task.dump() + "\n}\n");
    if (const char* f = std::getenv("OCTBENCH_INJECT_CRASH"); f && *f && cells_match(f, c.name))
      std::raise(SIGSEGV);
    auto m = run_cell(req);
    take_metrics(c, dir, m, rec);
    ++trained;
    if (m["status"] == "ok") {
      fmt::print("    position MAE {:.2f} µm, orientation MAE {:.3f}°\n",
                 m["metrics"]["position"]["mae"]["mean"].get<double>(),
                 m["metrics"]["orientation"]["mae"]["mean"].get<double>());
      if (key) cell_cache_.store(*key, dir.string(), s_.name, c.name);
    }
  }

  /// A cell that threw: failed, with its error in CELL_DIR/failed.json.
  static void record_failure(const fs::path& dir, const std::exception& e, CellResult& rec) {
    rec.status = "failed";
    rec.error = e.what();
    try {
      write_text_atomic(
          (dir / "failed.json").string(),
          nlohmann::json{{"error", e.what()}, {"task", current_task()}, {"time", iso_time_now()}}
                  .dump(2) +
              "\n");
    } catch (const std::exception&) {
    }
  }

  int trained = 0, reused = 0;  // cells trained, and restored from the cell cache

 private:
  // the cell's metrics.json (as run_cell returned it, or read back) into its record
  void take_metrics(const SuiteCell& c, const fs::path& dir, const nlohmann::json& m,
                    CellResult& rec) {
    rec.status = m.value("status", "failed");
    if (!run_.datasets.contains(c.dataset) && m.contains("dataset") && m["dataset"].is_object()) {
      nlohmann::json d = m["dataset"];
      if (d.contains("files") && d["files"].is_object())
        d["files"]["file"] = (fs::path("cells") / c.name / "files.csv").generic_string();
      run_.datasets[c.dataset] = d;
    }
    if (rec.ok()) {
      if (m.contains("metrics"))
        rec.metrics =
            cell_metrics_from_json(m.at("metrics"), (dir / "metrics.json").string() + ": metrics");
      rec.summary = m.value("summary", nlohmann::json());
    } else {
      rec.error = m.value("error", "failed");
    }
  }

  const RunArgs& a_;
  const GlobalOptions& g_;
  const Suite& s_;
  const fs::path out_;
  RunRecord& run_;  // its datasets are filled in from the cells' metrics
  const CellCache cell_cache_;
  const bool use_cache_;
  std::map<std::string, CellResult> earlier_cells_;
  std::map<std::string, std::string> dataset_paths_, dataset_hashes_;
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
    if (!a->gather) install_preemption_handlers();
    const auto& rep = reporters().at(a->reporter);
    const auto dirs = parse_dataset_dirs(a->dataset_dirs);
    // --seeds: through the environment, so that the cells' processes see it too
    if (!a->seeds.empty()) ::setenv("OCTBENCH_SEEDS", a->seeds.c_str(), 1);
    Suite s = load_suite(a->suite, a->scale, dirs);
    std::vector<SuiteCell> cells;
    int64_t shard_i = 1, shard_n = 1;
    if (!a->shard.empty() && (std::sscanf(a->shard.c_str(), "%ld/%ld", &shard_i, &shard_n) != 2 ||
                              shard_n < 1 || shard_i < 1 || shard_i > shard_n))
      throw InputError(fmt::format("--shard '{}' must be I/N with 1 <= I <= N", a->shard));
    for (size_t i = 0; i < s.cells.size(); ++i) {
      if (!cells_match(a->cells, s.cells[i].name)) continue;
      if (static_cast<int64_t>(i % static_cast<size_t>(shard_n)) != shard_i - 1) continue;
      cells.push_back(s.cells[i]);
    }
    if (cells.empty()) {
      std::vector<std::string> names;
      for (const auto& c : s.cells) names.push_back(c.name);
      const size_t shown = std::min<size_t>(names.size(), 12);
      throw InputError(fmt::format(
          "no cell of '{}' at scale '{}' matches --cells '{}'{}; its {} cells: {}{} (give "
          "names or globs of these, or run without --cells)",
          a->suite, a->scale, a->cells, shard_n > 1 ? fmt::format(" in shard {}", a->shard) : "",
          names.size(), fmt::join(names.begin(), names.begin() + static_cast<long>(shown), ", "),
          shown < names.size() ? ", ..." : ""));
    }
    fs::path out = a->out;
    if (out.empty()) {
      const fs::path base = fs::path("results") / s.name;
      if ((a->resume || a->gather) && fs::is_directory(base)) {  // the newest run of this suite
        std::vector<fs::path> runs;
        for (const auto& e : fs::directory_iterator(base))
          if (e.is_directory()) runs.push_back(e.path());
        std::sort(runs.begin(), runs.end());
        if (!runs.empty()) out = runs.back();
      }
      if (out.empty()) out = base / (utc_now("%Y%m%dT%H%M%SZ") + "-" + git_sha());
    }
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
    } else if (to_run.empty() || budget <= 1) {
      choice.why = to_run.empty() ? "no cell to run" : "one thread";
    } else {
      // a folder another run holds (or one of another suite) is refused now, not after timing
      { const RunFolder probe(out.string(), run_identity(s, a->scale), true); }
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
    a->threads_per_job = choice.plan.threads;
    // fewer threads than the budget (one cell on one thread): this process trains with them
    if (a->jobs == 1 && choice.plan.threads != budget) torch::set_num_threads(choice.plan.threads);
    const RunFolder folder(out.string(), run_identity(s, a->scale),
                           a->cells_only || a->gather || a->jobs > 1);
    fs::create_directories(out / "cells");
    write_run_plan(out.string(), make_run_plan(s, a->suite, a->scale, dirs));
    // which cells this process will run, for `status` (removed when it ends)
    std::optional<CellSelection> selection;
    if (!a->gather) {
      std::vector<std::string> names;
      for (const auto& c : cells) names.push_back(c.name);
      selection.emplace(out.string(), names);
    }
    RunRecord run;
    run.suite = s.name;
    run.suite_file = fs::absolute(a->suite).string();
    run.description = s.description;
    run.scale = a->scale;
    run.shard = a->shard.empty() ? "1/1" : a->shard;
    run.provenance = provenance(at::get_num_threads(), 0, g.device);
    run.tables = s.tables;
    run.references = s.references;
    run.claims = s.claims;
    if (!a->gather) {
      fmt::print("{}\n", describe_choice(choice));
      if (!a->cells_only || a->jobs > 1)
        write_text_atomic((out / "parallelism.json").string(), choice.to_json().dump(2) + "\n");
    }
    if (const auto pj = out / "parallelism.json"; fs::is_regular_file(pj)) {
      std::ifstream f(pj);
      const auto j = nlohmann::json::parse(f, nullptr, false);
      if (!j.is_discarded()) run.provenance["parallelism"] = j;
    }
    fmt::print("suite {} at scale {}: {} cells -> {}{}\n", s.name, a->scale, cells.size(),
               out.string(), a->gather ? " (gathering)" : "");
    if (a->jobs > 1) return run_in_jobs(*a, g, s, cells, out);
    CellsRun cells_run(*a, g, s, out, run);
    std::optional<RunRecord> reported;  // the aggregated run, with findings, as last written
    int failed = 0;
    for (size_t i = 0; i < cells.size(); ++i) {
      const auto& c = cells[i];
      if (preemption_requested())
        throw Preempted(
            fmt::format("stopped by signal {} before cell '{}'", preemption_signal(), c.name));
      const fs::path dir = join_inside(out / "cells", c.name, "cell name");
      const std::string tag = fmt::format("[{}/{}] {}", i + 1, cells.size(), c.name);
      CellResult rec;
      rec.name = c.name;
      rec.key = c.key;
      rec.seed = static_cast<int64_t>(c.train.seed);
      const auto t0 = std::chrono::steady_clock::now();
      std::optional<double> seconds;  // set for a cell that took its time in an earlier run
      bool gathered = false;
      CellLock lock(dir.string());
      try {
        if (a->gather) {
          if (!cells_run.gather(c, dir, rec)) continue;  // not ended yet (--gather-finished)
          gathered = true;
        } else if (!lock.try_lock()) {
          fmt::print("{}: running in another process, left to it\n", tag);
          continue;
        } else if (!cells_run.keep_earlier(c, dir, tag, rec, seconds)) {
          cells_run.restore_or_train(c, dir, tag, rec);
        }
      } catch (const Preempted&) {
        throw;  // the checkpoint is written; the cell resumes when the task runs again
      } catch (const std::exception& e) {  // one cell's failure never loses the others
        CellsRun::record_failure(dir, e, rec);
      }
      if (!rec.ok()) ++failed;
      if (gathered) {  // the reports are written once, when all are gathered
        run.cells.push_back(rec);
        continue;
      }
      if (!rec.ok()) fmt::print("    FAILED: {}\n", rec.error);
      rec.seconds =
          seconds ? *seconds
                  : std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      run.cells.push_back(rec);
      // after every cell: a crash keeps what is done (the tasks of an array leave it to --gather)
      if (!a->cells_only) reported = write_run_reports(out.string(), run);
    }
    if (a->cells_only) {
      fmt::print(
          "\n{} cells: {} trained, {} from the cell cache, {} failed; run.json is written "
          "by `octbench run {} --gather --out {}`\n",
          cells.size(), cells_run.trained, cells_run.reused, failed, a->suite, out.string());
      return failed ? 1 : 0;
    }
    run = a->gather || !reported ? write_run_reports(out.string(), run) : *reported;
    std::ostringstream table;
    rep.create()->report(run, table);
    std::cout << "\n" << table.str();
    if (run.findings && !run.findings->findings.empty())
      fmt::print("\nfindings: {}\n", run.findings->summary_line());
    fmt::print("\nwrote {} ({} cells, {} failed{})\n", (out / "run.json").string(), cells.size(),
               failed,
               cells_run.reused ? fmt::format(", {} from the cell cache", cells_run.reused)
                                : std::string());
    return failed ? 1 : 0;
  };
}

}  // namespace octb
