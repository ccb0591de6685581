// `octbench submit SUITE --slurm` and `octbench submit --retry-failed DIR`:
// a suite as a SLURM job array (one task per cell or per group of cells) and a
// merge job that gathers it (docs/cluster.md). With --decide, the job after
// each array is a decide job (`submit --decide-round DIR`): it gathers the
// round, judges every claim (decide.h) and submits the next round's array and
// decide job, until no claim is undecided.
#include <fmt/format.h>
#include <fnmatch.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iostream>

#include "octbench/atomic_file.h"
#include "octbench/cell_cache.h"
#include "octbench/cli.h"
#include "octbench/decide.h"
#include "octbench/error.h"
#include "octbench/preemption.h"
#include "octbench/provenance.h"
#include "octbench/run_folder.h"
#include "octbench/run_plan.h"
#include "octbench/safe_path.h"
#include "octbench/subprocess.h"
#include "octbench/suite.h"
#include "octbench/suite_run.h"
#include "process.h"

namespace fs = std::filesystem;

namespace octb {
namespace {

// What `submit` was given, kept in DIR/slurm/submit.json for --retry-failed.
struct SlurmOptions {
  std::string partition, gres, time, mem, cache, job_name;
  int cpus_per_task = 1, array_parallelism = 0, cells_per_task = 1;
  std::vector<std::string> sbatch_args;
  bool no_cache = false;
  // --decide: the job after each array is a decide job (decide.h)
  bool decide = false;
  int max_seeds = 10;
  double futility = 0.10;
  bool decide_all = false;
  double budget_hours = 0;
  nlohmann::json to_json() const {
    return {{"partition", partition},
            {"gres", gres},
            {"time", time},
            {"mem", mem},
            {"cache", cache},
            {"job_name", job_name},
            {"cpus_per_task", cpus_per_task},
            {"array_parallelism", array_parallelism},
            {"cells_per_task", cells_per_task},
            {"sbatch_args", sbatch_args},
            {"no_cache", no_cache},
            {"decide", decide},
            {"max_seeds", max_seeds},
            {"futility", futility},
            {"decide_all", decide_all},
            {"budget_hours", budget_hours}};
  }
  void from_json(const nlohmann::json& j) {
    partition = j.value("partition", partition);
    gres = j.value("gres", gres);
    time = j.value("time", time);
    mem = j.value("mem", mem);
    cache = j.value("cache", cache);
    job_name = j.value("job_name", job_name);
    cpus_per_task = j.value("cpus_per_task", cpus_per_task);
    array_parallelism = j.value("array_parallelism", array_parallelism);
    cells_per_task = j.value("cells_per_task", cells_per_task);
    sbatch_args = j.value("sbatch_args", sbatch_args);
    no_cache = j.value("no_cache", no_cache);
    decide = j.value("decide", decide);
    max_seeds = j.value("max_seeds", max_seeds);
    futility = j.value("futility", futility);
    decide_all = j.value("decide_all", decide_all);
    budget_hours = j.value("budget_hours", budget_hours);
  }
};

std::string sbatch_header(const SlurmOptions& o, const fs::path& logs, const std::string& name,
                          bool array) {
  std::string h = "#!/bin/bash\n";
  h += fmt::format("#SBATCH --job-name={}\n", name);
  h += fmt::format("#SBATCH --output={}\n", (logs / (array      ? "array-%A_%a.out"
                                                     : o.decide ? "decide-%j.out"
                                                                : "merge-%j.out"))
                                                .string());
  h += "#SBATCH --open-mode=append\n";
  if (!o.partition.empty()) h += fmt::format("#SBATCH --partition={}\n", o.partition);
  if (!o.time.empty()) h += fmt::format("#SBATCH --time={}\n", o.time);
  if (array) {
    h += "#SBATCH --requeue\n";
    // the time-limit warning: checkpoint and requeue two minutes before the end
    h += "#SBATCH --signal=B:USR1@120\n";
    h += fmt::format("#SBATCH --cpus-per-task={}\n", o.cpus_per_task);
    if (!o.gres.empty()) h += fmt::format("#SBATCH --gres={}\n", o.gres);
    if (!o.mem.empty()) h += fmt::format("#SBATCH --mem={}\n", o.mem);
    for (const auto& a : o.sbatch_args) h += fmt::format("#SBATCH {}\n", a);
  } else {
    h += "#SBATCH --cpus-per-task=1\n";
  }
  return h;
}

// The cells as array tasks of `per_task` cells each (the last may have fewer).
std::vector<std::vector<std::string>> array_tasks(const std::vector<std::string>& cells,
                                                  int per_task) {
  std::vector<std::vector<std::string>> tasks;
  const size_t k = static_cast<size_t>(std::max(1, per_task));
  for (size_t i = 0; i < cells.size(); i += k)
    tasks.emplace_back(cells.begin() + static_cast<std::ptrdiff_t>(i),
                       cells.begin() + static_cast<std::ptrdiff_t>(std::min(cells.size(), i + k)));
  return tasks;
}

struct Submission {
  fs::path dir;
  RunPlan plan;
  SlurmOptions opt;
  std::vector<std::string> global_args;  // --threads is the task's own; --plugin, --device
  std::vector<std::vector<std::string>> tasks;
  bool dry_run = false;
};

int submit(const Submission& s, const std::string& label) {
  const fs::path slurm = s.dir / "slurm", logs = slurm / "logs";
  if (!s.dry_run) fs::create_directories(logs);
  int n = 0;
  while (fs::exists(slurm / fmt::format("tasks-{}.txt", n))) ++n;
  const fs::path tasks_file = slurm / fmt::format("tasks-{}.txt", n);
  std::string tasks_text;
  for (const auto& t : s.tasks) {
    std::string line;
    for (const auto& c : t) line += (line.empty() ? "" : ",") + c;
    tasks_text += line + "\n";
  }
  std::string common = shell_quote(self_exe());
  for (const auto& a : s.global_args) common += " " + shell_quote(a);
  std::string run_args = fmt::format("run {} --scale {} --out {}", shell_quote(s.plan.suite_file),
                                     shell_quote(s.plan.scale), shell_quote(s.dir.string()));
  for (const auto& [k, v] : s.plan.dataset_dirs)
    run_args += " --dataset-dir " + shell_quote(k + "=" + fs::absolute(v).string());
  const std::string cache_args =
      s.opt.no_cache ? std::string(" --no-cache") : " --cache " + shell_quote(s.opt.cache);
  const std::string name = s.opt.job_name.empty() ? "octbench-" + s.plan.suite : s.opt.job_name;

  std::string array = sbatch_header(s.opt, logs, name, true);
  array += fmt::format(
      R"(# Written by `octbench submit` ({}). Task $SLURM_ARRAY_TASK_ID runs line
# $SLURM_ARRAY_TASK_ID + 1 of the tasks file given as $1: its cells, into the shared
# run folder. On SIGTERM or SIGUSR1 octbench checkpoints at the next training
# step and exits {}; the task is then requeued and resumes to the same numbers.
set -u
cd {}
TASKS=${{1:?the tasks file}}
CELLS=$(sed -n "$((SLURM_ARRAY_TASK_ID + 1))p" "$TASKS")
THREADS=${{SLURM_CPUS_PER_TASK:-${{SLURM_CPUS_ON_NODE:-1}}}}
echo "octbench task ${{SLURM_ARRAY_JOB_ID}}_${{SLURM_ARRAY_TASK_ID}} (restart ${{SLURM_RESTART_COUNT:-0}}) on $(hostname): $CELLS"
{} --threads "$THREADS" {} --cells "$CELLS" --resume --cells-only{} &
pid=$!
trap 'kill -USR1 $pid 2>/dev/null' USR1 TERM
while :; do
  wait $pid
  rc=$?
  kill -0 $pid 2>/dev/null || break
done
if [ "$rc" -eq {} ]; then
  echo "octbench: checkpointed; requeueing ${{SLURM_ARRAY_JOB_ID}}_${{SLURM_ARRAY_TASK_ID}}"
  scontrol requeue "${{SLURM_ARRAY_JOB_ID}}_${{SLURM_ARRAY_TASK_ID}}" || true
fi
exit $rc
)",
      label, kRequeueExitCode, shell_quote(fs::current_path().string()), common, run_args,
      cache_args, kRequeueExitCode);

  std::string merge =
      sbatch_header(s.opt, logs, name + (s.opt.decide ? "-decide" : "-merge"), false);
  if (s.opt.decide)
    merge += fmt::format(
        R"(# Written by `octbench submit --decide` ({}). Runs after every array task
# has ended (afterany): gathers the cells into run.json, the tables and
# report.html, judges every claim (decide.json) and, while one is undecided,
# submits the next round's array and another decide job.
set -u
cd {}
{} --threads 1 submit --decide-round {}
rc=$?
{} --threads 1 status {} || true
exit $rc
)",
        label, shell_quote(fs::current_path().string()), common, shell_quote(s.dir.string()),
        common, shell_quote(s.dir.string()));
  else
    merge += fmt::format(
        R"(# Written by `octbench submit` ({}). Runs after every array task has ended
# (afterany): gathers the cells into run.json, the tables and report.html, and
# names every cell that is missing or failed.
set -u
cd {}
{} --threads 1 {} --gather
rc=$?
{} --threads 1 status {} || true
exit $rc
)",
        label, shell_quote(fs::current_path().string()), common, run_args, common,
        shell_quote(s.dir.string()));

  const fs::path array_path = slurm / "array.sbatch",
                 merge_path = slurm / (s.opt.decide ? "decide.sbatch" : "merge.sbatch");
  std::string array_cmd = fmt::format(
      "sbatch --parsable --array=0-{}{} {} {}", s.tasks.size() - 1,
      s.opt.array_parallelism > 0 ? fmt::format("%{}", s.opt.array_parallelism) : std::string(),
      shell_quote(array_path.string()), shell_quote(tasks_file.string()));
  const std::string merge_cmd_fmt = "sbatch --parsable --dependency=afterany:{} {}";
  if (s.dry_run) {
    fmt::print("# {}\n{}\n# {}\n{}\n# {}\n{}\n# commands\n{}\n{}\n", array_path.string(), array,
               merge_path.string(), merge, tasks_file.string(), tasks_text, array_cmd,
               fmt::format(fmt::runtime(merge_cmd_fmt), "<array job id>",
                           shell_quote(merge_path.string())));
    return 0;
  }
  write_text_atomic(array_path.string(), array);
  write_text_atomic(merge_path.string(), merge);
  fs::permissions(array_path, fs::perms::owner_exec | fs::perms::group_exec, fs::perm_options::add);
  fs::permissions(merge_path, fs::perms::owner_exec | fs::perms::group_exec, fs::perm_options::add);
  write_text_atomic(tasks_file.string(), tasks_text);
  write_text_atomic((slurm / "submit.json").string(), s.opt.to_json().dump(2) + "\n");

  auto sbatch = [](const std::string& cmd) {
    const auto r = run_command(cmd);
    std::string out = r.output;
    while (!out.empty() && (out.back() == '\n' || out.back() == ' ')) out.pop_back();
    if (r.rc != 0 || out.empty() || out.find_first_not_of("0123456789;") != std::string::npos)
      throw InputError(
          fmt::format("`{}` failed (exit {}): {}\n(is SLURM reachable here? `sinfo` should list a "
                      "partition; scripts/slurm-local.sh up starts a local one)",
                      cmd, r.rc, out.empty() ? "no output" : out));
    return out.substr(0, out.find(';'));  // "id;cluster" on federated setups
  };
  const std::string array_id = sbatch(array_cmd);
  const std::string merge_id =
      sbatch(fmt::format(fmt::runtime(merge_cmd_fmt), array_id, shell_quote(merge_path.string())));
  nlohmann::json jobs = nlohmann::json::object();
  if (std::ifstream f(slurm / "jobs.json"); f) {
    jobs = nlohmann::json::parse(f, nullptr, false);
    if (!jobs.is_object()) jobs = nlohmann::json::object();
  }
  if (!jobs.contains("submissions")) jobs["submissions"] = nlohmann::json::array();
  nlohmann::json cells = nlohmann::json::array();
  for (const auto& t : s.tasks)
    for (const auto& c : t) cells.push_back(c);
  jobs["submissions"].push_back({{"time", iso_time_now()},
                                 {"what", label},
                                 {"array_job", array_id},
                                 {"merge_job", merge_id},
                                 {"then", s.opt.decide ? "decide" : "merge"},
                                 {"tasks_file", tasks_file.string()},
                                 {"tasks", s.tasks.size()},
                                 {"cells", cells}});
  write_text_atomic((slurm / "jobs.json").string(), jobs.dump(2) + "\n");
  fmt::print("submitted array job {} ({} tasks, {} cells) and {} job {} (after it)\n", array_id,
             s.tasks.size(), cells.size(), s.opt.decide ? "decide" : "merge", merge_id);
  fmt::print("  scripts: {}, {}\n  watch:   octbench status {}\n", array_path.string(),
             merge_path.string(), s.dir.string());
  return 0;
}

// What the decide job runs (`submit --decide-round DIR`): the round that ended
// gathered and judged; the next round submitted while a claim is undecided.
int decide_round(const fs::path& dir, const std::vector<std::string>& global_args) {
  Submission s;
  s.dir = fs::absolute(dir);
  s.global_args = global_args;
  s.plan = read_run_plan(s.dir.string());
  const fs::path opts = s.dir / "slurm" / "submit.json";
  if (std::ifstream f(opts); f) {
    auto j = nlohmann::json::parse(f, nullptr, false);
    if (j.is_object()) s.opt.from_json(j);
  }
  if (!s.opt.decide)
    throw InputError(fmt::format(
        "{}: not a `submit --slurm --decide` run folder ({} does not say decide): gather it "
        "with `octbench run {} --gather --out {}`",
        s.dir.string(), opts.string(), s.plan.suite_file, s.dir.string()));
  Suite suite = load_suite(s.plan.suite_file, s.plan.scale, s.plan.dataset_dirs);
  const nlohmann::json identity = run_identity(suite, s.plan.scale);
  add_decided_cells(suite, s.dir.string());
  RunRequest req;
  req.suite = &suite;
  req.suite_file = s.plan.suite_file;
  req.scale = s.plan.scale;
  req.out = s.dir.string();
  req.mode = RunMode::gather;
  req.identity = identity;
  req.dataset_dirs = s.plan.dataset_dirs;
  req.threads = 1;
  DecideOptions d;
  d.design.max_seeds = s.opt.max_seeds;
  d.design.futility = s.opt.futility;
  d.all_claims = s.opt.decide_all;
  d.budget_hours = s.opt.budget_hours;
  RunSink quiet;
  const int looked_after = decide_rounds_recorded(s.dir.string());
  const DecideStep step = decide_step(suite, req, d, quiet);
  const DecideOutcome& o = step.outcome;
  fmt::print("{}: {} gathered, {} cells; {}\n", s.dir.string(),
             looked_after == 0 ? std::string("the suite's seeds")
                               : fmt::format("round {} of added seeds", looked_after),
             o.last.run.cells.size(), (s.dir / "decide.json").string());
  if (!step.not_done.empty()) {
    std::string names;
    for (const auto& n : step.not_done) names += (names.empty() ? "" : ", ") + n;
    fmt::print(
        "--decide waits: {} cells are not done ({}); `octbench submit --retry-failed {}` runs "
        "them and then this look again\n",
        step.not_done.size(), names, s.dir.string());
    return 1;
  }
  for (const auto& c : o.claims) fmt::print("{}\n", describe_course(c, d.design));
  if (step.added.empty()) {
    fmt::print(
        "--decide: done after {} round{} of added seeds, {:.2f} CPU hours of training in them\n",
        o.rounds, o.rounds == 1 ? "" : "s", o.cpu_hours);
    return 0;
  }
  // the next round: its cells in plan.json (status, --retry-failed), one array task each
  for (const auto& n : step.added)
    if (std::find(s.plan.cells.begin(), s.plan.cells.end(), n) == s.plan.cells.end())
      s.plan.cells.push_back(n);
  write_run_plan(s.dir.string(), s.plan);
  if (s.opt.cache == "off") s.opt.no_cache = true;
  s.tasks = array_tasks(step.added, s.opt.cells_per_task);
  return submit(
      s, fmt::format("{} at scale {}, --decide round {}", s.plan.suite, s.plan.scale, o.rounds));
}

}  // namespace

OCTB_CLI_COMMAND(submit, "submit a suite to SLURM as a job array and a merge job (docs/cluster.md)")
(CLI::App& sub, const GlobalOptions& g) {
  struct Args {
    std::string suite, scale = "paper", out, cells, retry, decide_round;
    std::vector<std::string> dataset_dirs;
    SlurmOptions o;
    bool slurm = false, dry_run = false;
  };
  auto a = std::make_shared<Args>();
  a->o.cache = default_cell_cache();
  sub.add_option("suite", a->suite, "suite .toml");
  sub.add_flag("--slurm", a->slurm, "submit with sbatch (the scheduler octbench submits to)");
  sub.add_option("--retry-failed", a->retry,
                 "RUN_DIR: resubmit only its failed or missing cells (same options as before "
                 "unless given again)");
  sub.add_flag("--decide", a->o.decide,
               "one array per round of seeds: after each, a decide job judges every claim "
               "(run --decide's sequential design; docs/findings.md) and submits the next round");
  sub.add_option("--max-seeds", a->o.max_seeds,
                 "--decide: the most seeds a claim gets (default 10)")
      ->check(CLI::Range(3, 1000));
  sub.add_flag("--decide-all", a->o.decide_all,
               "--decide: judge and add seeds to every claim, not only those inconclusive at "
               "the suite's seeds");
  sub.add_option("--futility", a->o.futility,
                 "--decide: stop a claim as inconclusive once its conditional power is below "
                 "this (default 0.1; 0: never)")
      ->check(CLI::Range(0.0, 0.5));
  sub.add_option("--budget-hours", a->o.budget_hours,
                 "--decide: CPU hours the added seeds may take (default: no limit)")
      ->check(CLI::Range(0.0, 1e6));
  sub.add_option("--decide-round", a->decide_round,
                 "DIR: what the decide job runs: gather DIR, judge its claims, submit the next "
                 "round while one is undecided");
  sub.add_option("--scale", a->scale, "paper | lite | smoke, or a scale the suite defines");
  sub.add_option("--out", a->out,
                 "run folder shared by the tasks (default results/<suite>/<time>-<sha>)");
  sub.add_option("--cells", a->cells, "submit only these cells: comma-separated names or globs");
  sub.add_option("--dataset-dir", a->dataset_dirs, "NAME=DIR for import datasets (repeatable)");
  auto* cpt = sub.add_option("--cells-per-task", a->o.cells_per_task, "cells each array task runs")
                  ->check(CLI::Range(1, 100000));
  auto* par = sub.add_option("--array-parallelism", a->o.array_parallelism,
                             "at most K tasks at once (sbatch --array=...%K)")
                  ->check(CLI::Range(0, 100000));
  auto* part = sub.add_option("--partition", a->o.partition, "sbatch --partition");
  auto* gres = sub.add_option("--gres", a->o.gres, "sbatch --gres, e.g. gpu:1");
  auto* tim = sub.add_option("--time", a->o.time, "sbatch --time per task, e.g. 4:00:00");
  auto* cpus = sub.add_option("--cpus-per-task", a->o.cpus_per_task,
                              "sbatch --cpus-per-task; also the task's --threads")
                   ->check(CLI::Range(1, 1024));
  auto* mem = sub.add_option("--mem", a->o.mem, "sbatch --mem per task, e.g. 16G");
  auto* extra =
      sub.add_option("--sbatch-arg", a->o.sbatch_args,
                     "one more #SBATCH line for the array, e.g. --account=x (repeatable)");
  auto* cache = sub.add_option("--cache", a->o.cache, "cell cache on the shared file system");
  auto* nocache = sub.add_flag("--no-cache", a->o.no_cache, "neither reuse nor store cached cells");
  sub.add_option("--job-name", a->o.job_name, "SLURM job name (default octbench-<suite>)");
  sub.add_flag("--dry-run", a->dry_run,
               "print the scripts and the sbatch commands; submit nothing");
  return [a, &g, cpt, par, part, gres, tim, cpus, mem, extra, cache, nocache] {
    if (!a->decide_round.empty()) {
      if (!a->suite.empty() || !a->retry.empty())
        throw InputError(
            "--decide-round DIR takes the suite from DIR/plan.json: give no suite and no "
            "--retry-failed");
      return decide_round(a->decide_round, child_global_args(g));
    }
    if (a->o.decide && (!a->cells.empty() || !a->retry.empty()))
      throw InputError(
          "--decide runs every cell of the suite and chooses the seeds itself: it does not go "
          "with --cells or --retry-failed (a retry of a --decide run submits its decide job "
          "again by itself)");
    if (!a->slurm && a->retry.empty())  // a retry goes where the first submission went
      throw InputError(
          "submit needs --slurm (the scheduler it submits to); `octbench run` runs "
          "a suite here");
    Submission s;
    s.dry_run = a->dry_run;
    s.global_args = child_global_args(g);
    std::map<std::string, std::string> dirs;
    for (const auto& [name, dir] : parse_dataset_dirs(a->dataset_dirs))
      dirs[name] = fs::absolute(dir).string();
    std::vector<std::string> todo;
    std::string label;
    if (!a->retry.empty()) {
      if (!a->suite.empty())
        throw InputError("--retry-failed DIR takes the suite from DIR/plan.json: give no suite");
      s.dir = fs::absolute(a->retry);
      s.plan = read_run_plan(s.dir.string());
      SlurmOptions given = a->o;
      if (std::ifstream f(s.dir / "slurm" / "submit.json"); f) {
        auto j = nlohmann::json::parse(f, nullptr, false);
        if (j.is_object()) s.opt.from_json(j);
      } else {
        s.opt = given;
      }
      // options given again replace the first submission's
      if (cpt->count()) s.opt.cells_per_task = given.cells_per_task;
      if (par->count()) s.opt.array_parallelism = given.array_parallelism;
      if (part->count()) s.opt.partition = given.partition;
      if (gres->count()) s.opt.gres = given.gres;
      if (tim->count()) s.opt.time = given.time;
      if (cpus->count()) s.opt.cpus_per_task = given.cpus_per_task;
      if (mem->count()) s.opt.mem = given.mem;
      if (extra->count()) s.opt.sbatch_args = given.sbatch_args;
      if (cache->count()) s.opt.cache = given.cache;
      if (nocache->count()) s.opt.no_cache = given.no_cache;
      int running = 0;
      for (const auto& c : s.plan.cells) {
        const auto st = cell_state(s.dir.string(), c);
        if (st.status == CellStatus::running) ++running;
        if (st.status == CellStatus::failed || st.status == CellStatus::pending) {
          if (!cells_match(a->cells, c)) continue;
          todo.push_back(c);
        }
      }
      if (todo.empty()) {
        fmt::print("{}: no failed or missing cell{}; nothing submitted\n", s.dir.string(),
                   running ? fmt::format(" ({} still running)", running) : std::string());
        return 0;
      }
      label = fmt::format("retry of {} failed or missing cells", todo.size());
    } else {
      if (a->suite.empty()) throw InputError("submit needs a suite .toml (or --retry-failed DIR)");
      Suite suite = load_suite(a->suite, a->scale, dirs);
      s.opt = a->o;
      s.plan = make_run_plan(suite, a->suite, a->scale, dirs);
      fs::path out = a->out;
      if (out.empty()) out = default_run_folder(suite, false);
      s.dir = fs::absolute(out);
      if (!a->dry_run) {
        // the same owner check as `run`: a folder holds the cells of one suite
        const RunFolder folder(s.dir.string(), run_identity(suite, a->scale), true);
        fs::create_directories(s.dir / "cells");
        write_run_plan(s.dir.string(), s.plan);
      }
      for (const auto& c : suite.cells) {
        if (!cells_match(a->cells, c.name)) continue;
        if (!c.ensemble_of.empty()) continue;  // an ensemble cell: the merge job combines it
        todo.push_back(c.name);
      }
      if (todo.empty())
        throw InputError(fmt::format("no cell of '{}' matches --cells '{}'", a->suite, a->cells));
      label = fmt::format("{} at scale {}", suite.name, a->scale);
    }
    if (s.opt.cache == "off") s.opt.no_cache = true;
    if (!s.opt.no_cache) s.opt.cache = fs::absolute(s.opt.cache).string();
    s.tasks = array_tasks(todo, s.opt.cells_per_task);
    return submit(s, label);
  };
}

}  // namespace octb
