// `octbench calibrate SUITE`: how many cells at a time and how many threads
// each run a suite's training fastest on this machine, the measurement that
// `run --jobs auto` makes (or takes from the cache); and the hidden
// `calibrate-step` that each timed process runs.
#include "calibrate.h"

#include <fmt/format.h>
#include <sys/wait.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <thread>

#include "octbench/atomic_file.h"
#include "octbench/dataset.h"
#include "octbench/error.h"
#include "octbench/method.h"
#include "octbench/provenance.h"
#include "octbench/run_plan.h"
#include "process.h"

namespace fs = std::filesystem;

namespace octb {
namespace {

using Clock = std::chrono::steady_clock;

const std::string kDatasetCache = (fs::path("results") / "cache").string();

// The configuration a cell trains, as the calibration keys it: the method's
// configuration, the stored volume shape and what changes a step's cost.
nlohmann::json cell_config(const SuiteCell& c, const DatasetMeta& meta,
                           const nlohmann::json& machine) {
  return {{"method", make_method(c.method, c.method_params)->config()},
          {"stored_shape", meta.shape},
          {"batch", c.train.batch},
          {"precision", c.train.precision},
          {"ema", c.train.ema},
          {"machine", machine}};
}

std::string tail_of(const fs::path& log, size_t n = 600) {
  std::ifstream f(log);
  std::string s((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  return s.size() > n ? "..." + s.substr(s.size() - n) : s;
}

int wait_pid(pid_t pid) {
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

// `plan.jobs` processes of `plan.threads` threads, each timing cell `c`'s
// training steps at once (a file barrier starts their timed steps together).
// nullopt (with `error`) when a process failed.
std::optional<PlanTiming> time_plan(const CalibrationRequest& r, const GlobalOptions& g,
                                    const SuiteCell& c, const Plan& plan, const fs::path& work,
                                    std::string& error) {
  fs::remove_all(work);
  fs::create_directories(work);
  std::vector<pid_t> pids;
  for (int i = 0; i < plan.jobs; ++i) {
    std::vector<std::string> argv{self_exe()};
    const auto globals = child_global_args(g);
    argv.insert(argv.end(), globals.begin(), globals.end());
    argv.insert(argv.end(),
                {"--threads", std::to_string(plan.threads), "calibrate-step", r.suite_file,
                 "--scale", r.scale, "--cell", c.name, "--barrier", work.string(), "--index",
                 std::to_string(i), "--seconds", fmt::format("{}", r.seconds)});
    for (const auto& d : r.dataset_dir_args) argv.insert(argv.end(), {"--dataset-dir", d});
    pids.push_back(spawn_process(argv, (work / fmt::format("log-{}.txt", i)).string()));
  }
  // every process warmed up (or one ended early), then the timed steps begin together
  const auto t0 = Clock::now();
  for (;;) {
    int ready = 0;
    bool ended = false;
    for (int i = 0; i < plan.jobs; ++i) {
      ready += fs::exists(work / fmt::format("ready-{}", i));
      int st = 0;
      if (::waitpid(pids[static_cast<size_t>(i)], &st, WNOHANG) == pids[static_cast<size_t>(i)]) {
        ended = true;
        pids[static_cast<size_t>(i)] = -1;
      }
    }
    if (ready == plan.jobs || ended ||
        std::chrono::duration<double>(Clock::now() - t0).count() > 600)
      break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  write_text_atomic((work / "go").string(), "go\n");
  PlanTiming t;
  t.plan = plan;
  bool ok = true;
  for (int i = 0; i < plan.jobs; ++i) {
    const pid_t pid = pids[static_cast<size_t>(i)];
    const int rc = pid > 0 ? wait_pid(pid) : 0;
    const fs::path res = work / fmt::format("result-{}.json", i);
    std::ifstream f(res);
    const auto j = nlohmann::json::parse(f, nullptr, false);
    if (rc != 0 || j.is_discarded() || !j.is_object() || !j.contains("samples_per_s")) {
      if (ok)
        error = fmt::format("{} for cell '{}' failed (exit {}): {}", plan.str(), c.name, rc,
                            tail_of(work / fmt::format("log-{}.txt", i)));
      ok = false;
      continue;
    }
    t.per_process.push_back(j.at("samples_per_s").get<double>());
    t.samples_per_s += t.per_process.back();
  }
  fs::remove_all(work);
  if (!ok) return std::nullopt;
  return t;
}

}  // namespace

std::string describe_choice(const ParallelismChoice& c) {
  const std::string plan =
      fmt::format("{} cell{} at a time, {} thread{} each", c.plan.jobs, c.plan.jobs == 1 ? "" : "s",
                  c.plan.threads, c.plan.threads == 1 ? "" : "s");
  return fmt::format("parallelism: {}: {}", plan, c.why);
}

ParallelismChoice calibrate_parallelism(const CalibrationRequest& r, const GlobalOptions& g,
                                        std::vector<ConfigTiming>* timed_out) {
  // the configurations of the cells, with their work: cells × epochs × training volumes
  struct Group {
    const SuiteCell* cell = nullptr;  // the first cell of the configuration
    ConfigTiming timing;
    int cells = 0;
  };
  std::map<std::string, Group> groups;
  std::vector<std::string> first_seen;  // the keys in the suite's order (ties keep it)
  std::map<std::string, std::shared_ptr<Dataset>> data;
  const nlohmann::json machine = machine_class();  // reads /proc/cpuinfo: once per run
  for (const SuiteCell* c : r.cells) {
    if (!methods().at(c->method).seeded) continue;  // a classical method: nothing to share
    auto& d = data[c->dataset];
    if (!d) d = Dataset::open(materialize_dataset(r.suite->datasets.at(c->dataset), kDatasetCache));
    const auto config = cell_config(*c, d->meta(), machine);
    const std::string key = calibration_key(config);
    auto& grp = groups[key];
    if (!grp.cell) {
      first_seen.push_back(key);
      grp.cell = c;
      grp.timing.key = key;
      grp.timing.config = config;
    }
    ++grp.cells;
    grp.timing.work += static_cast<double>(c->train.max_epochs) *
                       static_cast<double>(std::max<size_t>(1, d->split("train").size()));
  }
  std::vector<Group*> order;
  for (const auto& k : first_seen) order.push_back(&groups.at(k));
  std::stable_sort(order.begin(), order.end(),
                   [](const Group* a, const Group* b) { return a->timing.work > b->timing.work; });
  const auto plans = candidate_plans(r.budget, static_cast<int>(r.cells.size()));
  const std::string cpu = machine.at("cpu").get<std::string>();

  std::vector<ConfigTiming> timed;
  double measuring_s = 0;
  int measured = 0;
  const bool use_cache = r.dir != "off";
  const fs::path work = fs::path(use_cache ? r.dir : kDatasetCache) /
                        fmt::format("tmp-{}-{}", host_name(), ::getpid());
  for (Group* grp : order) {
    ConfigTiming t = grp->timing;
    std::string warning;
    std::optional<ConfigTiming> cached;
    if (use_cache && !r.again) cached = read_calibration(r.dir, t.key, &warning);
    if (!warning.empty()) fmt::print("{}\n", warning);
    bool complete = cached.has_value();
    if (cached)
      for (const auto& p : plans) complete = complete && cached->find(p);
    if (complete) {
      cached->work = t.work;
      timed.push_back(*cached);
      continue;
    }
    // measure only while it is cheap against the training it decides
    if (!timed.empty()) {
      const auto so_far = choose_plan(timed, r.budget, static_cast<int>(groups.size()));
      double secs = 0, work_timed = 0, work_all = 0;
      for (const auto& x : timed) {
        work_timed += x.work;
        secs += x.work / x.find(so_far.plan)->samples_per_s;
      }
      for (const Group* x : order) work_all += x->timing.work;
      const double estimate = work_timed > 0 ? secs * work_all / work_timed : 0;
      // what timing one more takes: as those timed here, else as the cached ones took
      double next = 0;
      if (measured > 0) {
        next = measuring_s / measured;
      } else {
        for (const auto& x : timed) next += x.seconds / static_cast<double>(timed.size());
      }
      if (measuring_s + next > r.max_share * estimate) break;
    }
    const auto t0 = Clock::now();
    fmt::print("calibrating {} ({} cell{}): ", grp->cell->name, grp->cells,
               grp->cells == 1 ? "" : "s");
    std::fflush(stdout);
    t.plans.clear();
    bool timeable = true;
    for (const auto& p : plans) {
      std::string error;
      auto pt = time_plan(r, g, *grp->cell, p, work, error);
      if (!pt) throw Error(fmt::format("calibration: {}", error));
      if (!(pt->samples_per_s >
            0)) {  // the method has nothing to time (Method::training_throughput)
        fmt::print("its method times no training step\n");
        timeable = false;
        break;
      }
      fmt::print("{} {:.1f} samples/s{}", p.str(), pt->samples_per_s,
                 &p == &plans.back() ? "\n" : "; ");
      std::fflush(stdout);
      t.plans.push_back(*pt);
    }
    if (!timeable) continue;
    t.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
    t.date = iso_time_now();
    measuring_s += t.seconds;
    ++measured;
    if (use_cache) write_calibration(r.dir, t);
    timed.push_back(t);
  }
  if (timed_out) *timed_out = timed;
  ParallelismChoice c = choose_plan(timed, r.budget, static_cast<int>(groups.size()));
  if (r.print_table) {
    fmt::print("\n{:<44} {:>6}", "configuration (first cell)", "cells");
    for (const auto& p : plans) fmt::print(" {:>16}", p.str());
    fmt::print("\n");
    for (const Group* grp : order) {
      const ConfigTiming* t = nullptr;
      for (const auto& x : timed)
        if (x.key == grp->timing.key) t = &x;
      fmt::print("{:<44} {:>6}", grp->cell->name, grp->cells);
      for (const auto& p : plans) {
        const PlanTiming* pt = t ? t->find(p) : nullptr;
        fmt::print(" {:>16}", pt ? fmt::format("{:.1f}/s", pt->samples_per_s) : "not timed");
      }
      fmt::print("\n");
    }
    fmt::print("(training samples per second of all processes of a plan together)\n\n");
  }
  if (!c.measured) {
    c.why = groups.empty() ? "no configuration of the run trains a network"
                           : "one plan only (one thread)";
    return c;
  }
  const int cached = c.configs_from_cache;
  c.why = fmt::format(
      "{:.2f}× the training samples/s of {} on this CPU ({}; {} of {} configuration{} timed{})",
      c.ratio, c.baseline.str(), cpu, c.configs_timed, c.configs_total,
      c.configs_total == 1 ? "" : "s",
      cached ? fmt::format(", {} from {}", cached, r.dir) : std::string());
  return c;
}

OCTB_CLI_COMMAND(calibrate,
                 "time a suite's training with every split of the threads into processes; "
                 "what `run --jobs auto` chooses by")
(CLI::App& sub, const GlobalOptions& g) {
  struct Args {
    std::string suite, scale = "paper", cells, cache = default_calibration_dir(), json;
    std::vector<std::string> dataset_dirs;
    bool again = false;
    double seconds = 3;
  };
  auto a = std::make_shared<Args>();
  sub.add_option("suite", a->suite, "suite .toml")->required();
  sub.add_option("--scale", a->scale, "paper | lite | smoke, or a scale the suite defines");
  sub.add_option("--cells", a->cells, "only these cells: comma-separated names or globs");
  sub.add_option("--dataset-dir", a->dataset_dirs, "NAME=DIR for import datasets (repeatable)");
  sub.add_option("--cache", a->cache,
                 "calibration cache (default $OCTBENCH_CALIBRATION_CACHE, else "
                 "results/cache/calibration; 'off': none)");
  sub.add_flag("--again", a->again, "time every configuration, also those the cache holds");
  sub.add_option("--seconds", a->seconds, "timed wall time per plan")
      ->check(CLI::Range(0.5, 600.0));
  sub.add_option("--json", a->json, "write the timings and the choice here");
  return [a, &g] {
    const Suite s = load_suite(a->suite, a->scale, parse_dataset_dirs(a->dataset_dirs));
    CalibrationRequest r;
    r.suite = &s;
    r.suite_file = a->suite;
    r.scale = a->scale;
    r.dataset_dir_args = a->dataset_dirs;
    for (const auto& c : s.cells)
      if (cells_match(a->cells, c.name)) r.cells.push_back(&c);
    if (r.cells.empty())
      throw InputError(fmt::format("no cell of '{}' at scale '{}' matches --cells '{}'", a->suite,
                                   a->scale, a->cells));
    r.budget = at::get_num_threads();
    r.dir = a->cache;
    r.again = a->again;
    r.seconds = a->seconds;
    r.max_share = 1e9;  // every configuration
    r.print_table = true;
    std::vector<ConfigTiming> timed;
    const auto c = calibrate_parallelism(r, g, &timed);
    fmt::print("{}\n", describe_choice(c));
    if (!a->json.empty()) {
      nlohmann::json j{{"schema_version", 1}, {"choice", c.to_json()}};
      j["configurations"] = nlohmann::json::array();
      for (const auto& t : timed)
        j["configurations"].push_back({{"key", t.key},
                                       {"config", t.config},
                                       {"work", t.work},
                                       {"from_cache", t.from_cache},
                                       {"plans", plans_to_json(t.plans)}});
      write_text_atomic(a->json, j.dump(2) + "\n");
    }
    return 0;
  };
}

// What each process of a timed plan runs (hidden): the cell's training steps,
// warm-up first, then `ready-I` in the barrier folder, a wait for `go`, the
// timed steps, and `result-I.json`.
static const bool kCalibrateStepRegistered = add_cli_command(
    {"calibrate-step", "", [](CLI::App& sub, const GlobalOptions&) -> std::function<int()> {
       struct Args {
         std::string suite, scale = "paper", cell, barrier;
         std::vector<std::string> dataset_dirs;
         int index = 0;
         double seconds = 3;
       };
       auto a = std::make_shared<Args>();
       sub.add_option("suite", a->suite)->required();
       sub.add_option("--scale", a->scale);
       sub.add_option("--cell", a->cell)->required();
       sub.add_option("--barrier", a->barrier)->required();
       sub.add_option("--index", a->index);
       sub.add_option("--seconds", a->seconds);
       sub.add_option("--dataset-dir", a->dataset_dirs);
       return [a] {
         const Suite s = load_suite(a->suite, a->scale, parse_dataset_dirs(a->dataset_dirs));
         const SuiteCell* cell = nullptr;
         for (const auto& c : s.cells)
           if (c.name == a->cell) cell = &c;
         if (!cell) throw InputError(fmt::format("no cell '{}' in '{}'", a->cell, a->suite));
         const auto d =
             Dataset::open(materialize_dataset(s.datasets.at(cell->dataset), kDatasetCache));
         auto method = make_method(cell->method, cell->method_params);
         const fs::path dir = a->barrier;
         StepTiming t;
         t.min_seconds = a->seconds;
         t.ready = [&] {
           write_text_atomic((dir / fmt::format("ready-{}", a->index)).string(), "");
         };
         t.go = [&] { return fs::exists(dir / "go"); };
         const auto r = method->training_throughput(d->meta().shape, cell->train, t);
         nlohmann::json j = nlohmann::json::object();
         if (r)
           j = {{"samples_per_s", r->samples_per_s},
                {"steps", r->steps},
                {"batch", r->batch},
                {"seconds", r->seconds}};
         else
           j = {{"samples_per_s", 0}};
         write_text_atomic((dir / fmt::format("result-{}.json", a->index)).string(),
                           j.dump() + "\n");
         return 0;
       };
     }});

}  // namespace octb
