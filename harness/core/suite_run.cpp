// The suite runner (octbench/suite_run.h).
#include "octbench/suite_run.h"

#include <fmt/format.h>
#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <set>

#include "cell_jobs.h"
#include "octbench/active_clock.h"
#include "octbench/atomic_file.h"
#include "octbench/cell_cache.h"
#include "octbench/crash_report.h"
#include "octbench/dataset.h"
#include "octbench/error.h"
#include "octbench/method.h"
#include "octbench/param.h"
#include "octbench/preemption.h"
#include "octbench/provenance.h"
#include "octbench/read_file.h"
#include "octbench/run_cell.h"
#include "octbench/run_folder.h"
#include "octbench/run_plan.h"
#include "octbench/run_results.h"
#include "octbench/safe_path.h"
#include "run_counters.h"

namespace fs = std::filesystem;

namespace octb {
namespace detail {
std::atomic<int64_t> datasets_opened{0}, methods_built{0};
}  // namespace detail

RunCounters run_counters() {
  return {detail::datasets_opened.load(), detail::methods_built.load()};
}

namespace {

nlohmann::json load_json(const fs::path& p) {
  auto j = read_json_or_null(p.string());
  if (j.is_null()) {
    if (!fs::exists(p)) throw InputError(fmt::format("'{}' is missing", p.string()));
    throw InputError(fmt::format("'{}' is not valid JSON", p.string()));
  }
  return j;
}

// Where a kept cell's recorded configuration (`was`, from its metrics.json)
// and the suite's (`now`) disagree: "training.max_epochs: 18 in the folder,
// 30 in the suite", or "" when they agree. A key only the suite has is a
// setting added since the cell ran, at its default, and agrees; a key only
// the folder has, or two different values, do not.
std::string configuration_conflict(const nlohmann::json& was, const nlohmann::json& now,
                                   const std::string& path) {
  if (was.is_object() && now.is_object()) {
    for (const auto& [k, v] : was.items()) {
      const std::string at = path.empty() ? k : path + "." + k;
      if (!now.contains(k))
        return fmt::format("{}: {} in the folder, not set in the suite", at, v.dump());
      if (auto c = configuration_conflict(v, now[k], at); !c.empty()) return c;
    }
    return "";
  }
  if (was == now) return "";
  return fmt::format("{}: {} in the folder, {} in the suite", path, was.dump(), now.dump());
}

// The training seconds of a cell's networks (its metrics.json summary).
double training_seconds(const nlohmann::json& summary) {
  double secs = 0;
  if (summary.is_object())
    for (const auto& n : summary.value("networks", nlohmann::json::array()))
      secs += n.value("seconds", 0.0);
  return secs;
}

bool gathering(RunMode m) { return m == RunMode::gather || m == RunMode::gather_finished; }

// One pass over cells of a suite: each cell's record, which is gathered from
// its folder, kept from an earlier run (resume), restored from the cell
// cache, or trained. Each dataset is opened once and each cell's method built
// once.
class Runner {
 public:
  Runner(const RunRequest& r, RunRecord& run, RunSink& sink)
      : r_(r),
        s_(*r.suite),
        out_(r.out),
        run_(run),
        sink_(sink),
        cell_cache_(r.cache.empty() || r.cache == "off" ? std::string("off") : r.cache),
        use_cache_(!gathering(r.mode) && !r.cache.empty() && r.cache != "off") {
    // A cell --resume keeps carries over what the earlier run.json says of it: the
    // seconds it took when it ran, and the cache entry it came from.
    if (r.resume && !gathering(r.mode) && fs::exists(out_ / "run.json")) {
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

  /// A finished cell's folder must hold the suite's cell: its metrics.json
  /// records the method, its parameters and (a seeded method) the training
  /// settings and seed it ran with. A folder renamed, copied from another
  /// configuration or left from before the suite changed is refused (exit 2),
  /// never taken under the suite's key.
  void check_same_configuration(const SuiteCell& c, const nlohmann::json& earlier,
                                const fs::path& metrics) const {
    std::string conflict;
    if (earlier.contains("method") && earlier["method"].is_object()) {
      const auto& m = earlier["method"];
      if (m.contains("method") && m["method"] != c.method)
        conflict = fmt::format("method: {} in the folder, \"{}\" in the suite", m["method"].dump(),
                               c.method);
      else if (m.contains("params") && c.key.contains("params"))
        conflict = configuration_conflict(m["params"], c.key["params"], "params");
    }
    const auto* me = methods().find(c.method);
    if (conflict.empty() && me && me->seeded && earlier.contains("training") &&
        c.ensemble_of.empty()) {
      nlohmann::json was = earlier["training"], now = c.train.to_json();
      was.erase("device");  // where it ran, not what it is (provenance records it)
      now.erase("device");
      conflict = configuration_conflict(was, now, "training");
    }
    if (conflict.empty()) return;
    throw InputError(fmt::format(
        "{}: cell '{}' in this folder was run with another configuration than {} gives it "
        "({}); its results are not this cell's. Remove the folder '{}' to run the cell again, "
        "or give --out a new folder",
        metrics.string(), c.name, s_.path.empty() ? "the suite" : s_.path, conflict,
        metrics.parent_path().string()));
  }

  /// The cell cache entry a cell folder was restored from (its cached.json), or "".
  static std::string cached_entry(const fs::path& dir) {
    if (!fs::exists(dir / "cached.json")) return "";
    const auto cached = read_json_or_null((dir / "cached.json").string());
    return cached.is_object() ? cached.value("entry", "") : "";
  }

  /// A gather: the record of a cell from its folder (done, failed or missing);
  /// false for a cell not ended yet when only finished cells are gathered.
  bool gather(const SuiteCell& c, const fs::path& dir, CellResult& rec) {
    const CellState st = cell_state(out_.string(), c.name);
    if (r_.mode == RunMode::gather_finished &&
        (st.status == CellStatus::pending || st.status == CellStatus::running))
      return false;
    if (st.status == CellStatus::done) {
      const nlohmann::json m = load_json(dir / "metrics.json");
      check_same_configuration(c, m, dir / "metrics.json");
      take(c, CellOutcome::from_json(m, (dir / "metrics.json").string()), rec);
      // the training time the cell's task spent (the gather itself took none); a
      // cell its task restored from the cell cache took none either
      rec.cached_from = cached_entry(dir);
      rec.seconds = rec.cached_from.empty() ? training_seconds(rec.summary) : 0.0;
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

  /// Resume: a cell that finished in an earlier run is kept (true), with the
  /// seconds it took then.
  bool keep_earlier(const SuiteCell& c, const fs::path& dir, CellResult& rec,
                    std::optional<double>& seconds) {
    if (!r_.resume || !fs::exists(dir / "metrics.json")) return false;
    const nlohmann::json earlier = load_json(dir / "metrics.json");
    if (!earlier.is_object() || earlier.value("status", "") != "ok") return false;
    check_same_configuration(c, earlier, dir / "metrics.json");
    take(c, CellOutcome::from_json(earlier, (dir / "metrics.json").string()), rec);
    rec.skipped = true;
    ++kept;
    if (auto e = earlier_cells_.find(c.name);
        e != earlier_cells_.end() && e->second.ok() && e->second.summary == rec.summary) {
      seconds = e->second.seconds;
      rec.cached_from = e->second.cached_from;
    }
    if (rec.cached_from.empty()) {  // what its own folder says (a run.json may predate it)
      rec.cached_from = cached_entry(dir);
      if (!rec.cached_from.empty() || !seconds)
        seconds = rec.cached_from.empty() ? training_seconds(rec.summary) : 0.0;
    }
    return true;
  }

  /// The cell from the cell cache when it holds the cell's key, else trained
  /// (and stored in the cache when it ends ok).
  CellEnd restore_or_train(const CellEvent& ev, const fs::path& dir, CellResult& rec) {
    const SuiteCell& c = ev.cell;
    OpenDataset& d = dataset(c.dataset);
    std::shared_ptr<Method> method = make_method(c.method, c.method_params);
    std::optional<CellKey> key;
    if (use_cache_ && c.train.time_budget_s <= 0) {  // a wall-clock budget is not repeatable
      TrainOptions t = c.train;
      t.device = r_.device;
      const auto& me = methods().at(c.method);
      key = cell_cache_key(
          method->config(), d.hash, s_.datasets.at(c.dataset).label_max, t.to_json(),
          at::get_num_threads(),
          file_param_hashes(me.params, resolve_params_or_throw(me.params, c.method_params,
                                                               "method '" + c.method + "'")));
    }
    if (const auto entry = key ? cell_cache_.find(key->hex) : std::nullopt) {
      cell_cache_.restore(key->hex, dir.string());
      take(c,
           CellOutcome::from_json(load_json(dir / "metrics.json"), (dir / "metrics.json").string()),
           rec);
      rec.cached_from = fs::absolute(*entry).string();
      ++reused;
      return CellEnd::restored;
    }
    sink_.cell_started(ev);
    std::error_code ec;
    fs::remove(dir / "failed.json", ec);
    const nlohmann::json task = current_task();
    write_text_atomic((dir / "task.json").string(), task.dump(2) + "\n");
    // For trying a cluster setup's failure path (docs/cluster.md).
    if (const char* f = std::getenv("OCTBENCH_INJECT_FAILURE"); f && *f && cells_match(f, c.name))
      throw Error(
          fmt::format("injected failure (OCTBENCH_INJECT_FAILURE={}): the cell was not run", f));
    CellRequest req(d.path, dir.string());
    req.data = d.data;
    req.method = c.method;
    req.method_params = c.method_params;
    req.built = method;
    req.train = c.train;
    req.train.device = r_.device;
    req.resume = r_.resume;
    req.print_epochs = false;
    req.on_epoch = [&](const EpochRecord& e) { sink_.epoch(ev, e); };
    const auto& lm = s_.datasets.at(c.dataset).label_max;
    if (lm.size() == 6) req.label_max = Eigen::Map<const Eigen::VectorXd>(lm.data(), 6);
    // a crash (SIGSEGV, an abort in a library) names this cell; the cells
    // finished before it are on disk already
    const std::string resume =
        r_.resume_command.empty()
            ? fmt::format("`octbench run {} --out {} --resume`", r_.suite_file, out_.string())
            : "`" + r_.resume_command + "`";
    const CrashContext crash(
        fmt::format("cell {} of suite {}", c.name, s_.name),
        r_.mode == RunMode::cells_only
            ? fmt::format("`octbench submit --retry-failed {}` (a SLURM run) or {} runs it again",
                          out_.string(), resume)
            : resume + " goes on from this cell",
        (dir / "failed.json").string(), "{\n  \"error\": \"crashed with ",
        ": a bug in octbench, a plugin or a library; the backtrace is in the run's "
        "log\",\n  \"task\": " +
            task.dump() + "\n}\n");
    if (const char* f = std::getenv("OCTBENCH_INJECT_CRASH"); f && *f && cells_match(f, c.name))
      std::raise(SIGSEGV);
    const CellOutcome m = run_cell(req);
    take(c, m, rec);
    ++trained;
    if (m.ok() && key) cell_cache_.store(*key, dir.string(), s_.name, c.name);
    return CellEnd::trained;
  }

  /// An ensemble cell (SuiteCell::ensemble_of): its members' models combined,
  /// once every member has ended ok, in this run or an earlier one.
  CellEnd ensemble(const SuiteCell& c, const fs::path& dir, CellResult& rec) {
    std::error_code ec;
    fs::remove(dir / "failed.json", ec);
    EnsembleRequest q;
    for (const auto& m : c.ensemble_of) {
      const CellState st = cell_state(out_.string(), m);
      if (st.status != CellStatus::done)
        throw InputError(fmt::format(
            "ensemble member '{}' has not ended ok ({}{}): the ensemble combines the trained "
            "models of its members, so run them first",
            m, to_string(st.status), st.reason.empty() ? "" : ": " + st.reason));
      q.members.push_back(join_inside(out_ / "cells", m, "cell name").string());
    }
    OpenDataset& d = dataset(c.dataset);
    q.dataset = d.path;
    q.data = d.data;
    q.out_dir = dir.string();
    const auto& lm = s_.datasets.at(c.dataset).label_max;
    if (lm.size() == 6) q.label_max = Eigen::Map<const Eigen::VectorXd>(lm.data(), 6);
    take(c, run_ensemble_cell(q), rec);
    ++ensembled;
    return CellEnd::trained;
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

  /// Every dataset the cells use, made (simulated or imported) and opened
  /// once, before any cell's process starts (--jobs: the processes would each
  /// wait on the first one's, with their output in a log).
  void make_datasets(const std::vector<SuiteCell>& cells) {
    for (const auto& c : cells)
      if (!(r_.resume && cell_state(out_.string(), c.name).status == CellStatus::done))
        (void)materialize_dataset(s_.datasets.at(c.dataset), r_.dataset_cache);
  }

  int trained = 0, reused = 0, kept = 0;  // cells trained, restored, kept from before
  int ensembled = 0;                      // ensemble cells combined

 private:
  struct OpenDataset {
    std::string path, hash;
    std::shared_ptr<Dataset> data;
  };

  OpenDataset& dataset(const std::string& name) {
    auto& d = datasets_[name];
    if (!d.data) {
      d.path = materialize_dataset(s_.datasets.at(name), r_.dataset_cache);
      d.data = Dataset::open(d.path);
      if (use_cache_) d.hash = dataset_content_hash(*d.data);
    }
    return d;
  }

  // the cell's outcome (as run_cell returned it, or read back) into its record
  void take(const SuiteCell& c, const CellOutcome& m, CellResult& rec) {
    rec.status = m.status;
    if (!run_.datasets.contains(c.dataset) && m.dataset.is_object()) {
      nlohmann::json d = m.dataset;
      if (d.contains("files") && d["files"].is_object())
        d["files"]["file"] = (fs::path("cells") / c.name / "files.csv").generic_string();
      run_.datasets[c.dataset] = d;
    }
    if (rec.ok()) {
      rec.metrics = m.metrics;
      rec.summary = m.summary;
    } else {
      rec.error = m.error;
    }
  }

  const RunRequest& r_;
  const Suite& s_;
  const fs::path out_;
  RunRecord& run_;  // its datasets are filled in from the cells' metrics
  RunSink& sink_;
  const CellCache cell_cache_;
  const bool use_cache_;
  std::map<std::string, CellResult> earlier_cells_;
  std::map<std::string, OpenDataset> datasets_;
};

RunRecord new_record(const RunRequest& r) {
  const Suite& s = *r.suite;
  RunRecord run;
  run.suite = s.name;
  run.suite_file = fs::absolute(r.suite_file).string();
  run.description = s.description;
  run.scale = r.scale;
  run.shard = r.shard.empty() ? "1/1" : r.shard;
  run.provenance = provenance(r.threads, 0, r.device);
  run.tables = s.tables;
  run.references = s.references;
  run.claims = s.claims;
  run.table_metrics = s.table_metrics;
  return run;
}

CellResult new_cell(const SuiteCell& c) {
  CellResult rec;
  rec.name = c.name;
  rec.key = c.key;
  rec.seed = static_cast<int64_t>(c.train.seed);
  return rec;
}

}  // namespace

std::vector<SuiteCell> select_cells(const Suite& s, const std::string& suite_file,
                                    const std::string& scale, const std::string& patterns,
                                    const std::string& shard) {
  int64_t shard_i = 1, shard_n = 1;
  if (!shard.empty() && (std::sscanf(shard.c_str(), "%ld/%ld", &shard_i, &shard_n) != 2 ||
                         shard_n < 1 || shard_i < 1 || shard_i > shard_n))
    throw InputError(fmt::format("--shard '{}' must be I/N with 1 <= I <= N", shard));
  std::vector<SuiteCell> cells;
  for (size_t i = 0; i < s.cells.size(); ++i) {
    if (!cells_match(patterns, s.cells[i].name)) continue;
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
        suite_file, scale, patterns, shard_n > 1 ? fmt::format(" in shard {}", shard) : "",
        names.size(), fmt::join(names.begin(), names.begin() + static_cast<long>(shown), ", "),
        shown < names.size() ? ", ..." : ""));
  }
  return cells;
}

std::string default_run_folder(const Suite& s, bool newest) {
  const fs::path base = fs::path("results") / s.name;
  if (newest && fs::is_directory(base)) {
    std::vector<fs::path> runs;
    for (const auto& e : fs::directory_iterator(base))
      if (e.is_directory()) runs.push_back(e.path());
    std::sort(runs.begin(), runs.end());
    if (!runs.empty()) return runs.back().string();
  }
  return (base / (utc_now("%Y%m%dT%H%M%SZ") + "-" + git_sha())).string();
}

RunOutcome run_suite(const RunRequest& r, RunSink& sink) {
  if (!r.suite) throw Error("run_suite: the request has no suite");
  const Suite& s = *r.suite;
  const fs::path out = r.out;
  const std::vector<SuiteCell> cells = select_cells(s, r.suite_file, r.scale, r.cells, r.shard);
  const RunFolder folder(out.string(), r.identity.is_null() ? run_identity(s, r.scale) : r.identity,
                         r.mode != RunMode::run || r.jobs > 1);
  fs::create_directories(out / "cells");
  write_run_plan(out.string(), make_run_plan(s, r.suite_file, r.scale, r.dataset_dirs));
  // which cells this process will run, for `status` (removed when it ends)
  std::optional<CellSelection> selection;
  if (!gathering(r.mode)) {
    std::vector<std::string> names;
    for (const auto& c : cells) names.push_back(c.name);
    selection.emplace(out.string(), names);
  }
  RunOutcome o;
  o.cells = cells.size();
  o.run = new_record(r);
  if (!r.parallelism.is_null() && !gathering(r.mode) &&
      (r.mode != RunMode::cells_only || r.jobs > 1))
    write_text_atomic((out / "parallelism.json").string(), r.parallelism.dump(2) + "\n");
  if (const auto pj = read_json_or_null((out / "parallelism.json").string()); !pj.is_null())
    o.run.provenance["parallelism"] = pj;
  sink.run_started(r, cells.size());
  Runner runner(r, o.run, sink);
  // --resume: every finished cell's folder holds the suite's cell, checked before
  // anything trains (a conflict is exit 2, not a failed cell after hours of training)
  if (r.resume && !gathering(r.mode))
    for (const auto& c : cells) {
      const fs::path m = join_inside(out / "cells", c.name, "cell name") / "metrics.json";
      if (const auto j = read_json_or_null(m.string());
          j.is_object() && j.value("status", "") == "ok")
        runner.check_same_configuration(c, j, m);
    }
  // run.json, tables and report.html of `run`, timed
  auto reports = [&](const RunRecord& run) {
    const auto t0 = std::chrono::steady_clock::now();
    RunRecord written = write_run_reports(out.string(), run);
    ++o.report_writes;
    o.report_seconds +=
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return written;
  };

  // every cell's folder read as it is now (done, failed, missing; with
  // gather_finished only those that ended), in the suite's order
  // a cell's record read from its folder (false: not ended yet, with gather_finished)
  auto gather_one = [&](Runner& gatherer, const SuiteCell& c, CellResult& rec) {
    rec = new_cell(c);
    try {
      return gatherer.gather(c, join_inside(out / "cells", c.name, "cell name"), rec);
    } catch (const std::exception& e) {
      rec.status = "failed";
      rec.error = e.what();
      return true;
    }
  };
  auto gathering_request = [&](RunMode mode) {
    RunRequest g = r;
    g.mode = mode;
    return g;
  };
  const RunRequest finished_request = gathering_request(RunMode::gather_finished);

  if (r.jobs > 1 && !gathering(r.mode)) {
    runner.make_datasets(cells);
    CellJobs j;
    j.out = out.string();
    j.jobs = r.jobs;
    j.resume = r.resume;
    for (const auto& c : cells)
      if (c.ensemble_of.empty()) j.cells.push_back(c.name);  // ensembles: after the jobs, here
    j.command = r.cell_command;
    // each cell as it ends: its record to the sink, and (run) the reports of
    // the cells ended so far. Each cell's folder is read once here, when it
    // ends (or, resumed, before the first starts); predictions.csv once per
    // process (findings.h).
    RunRecord partial = new_record(r);
    partial.provenance = o.run.provenance;
    Runner gatherer(finished_request, partial, sink);
    std::map<std::string, CellResult> ended;
    if (r.resume)
      for (const auto& c : cells)
        if (cell_state(out.string(), c.name).status == CellStatus::done) {
          CellResult rec;
          if (gather_one(gatherer, c, rec)) ended[c.name] = rec;
        }
    const auto outcome = run_cell_jobs(j, [&](const std::string& name) {
      size_t i = 0;
      while (i < cells.size() && cells[i].name != name) ++i;
      if (i == cells.size()) return;
      CellResult rec;
      if (!gather_one(gatherer, cells[i], rec)) return;
      ended[name] = rec;
      partial.cells.clear();  // in the suite's order, as a gather of the whole run has them
      for (const auto& c : cells)
        if (auto e = ended.find(c.name); e != ended.end()) partial.cells.push_back(e->second);
      sink.cell_finished({cells[i], i, cells.size()}, CellEnd::gathered, rec, partial);
      if (r.mode != RunMode::run) return;
      try {
        (void)reports(partial);
      } catch (const std::exception& e) {
        fmt::print("note: the reports after cell {} were not written: {}\n", name, e.what());
      }
    });
    o.failed = outcome.failed;
    o.trained = outcome.done;
    sink.jobs_ended(outcome.done, outcome.failed);
    if (r.mode == RunMode::cells_only) {
      sink.run_finished(o.run);
      return o;
    }
    // the ensemble cells, in this process, once the cells they combine have ended
    for (size_t i = 0; i < cells.size(); ++i) {
      const auto& c = cells[i];
      if (c.ensemble_of.empty()) continue;
      const fs::path dir = join_inside(out / "cells", c.name, "cell name");
      CellResult rec = new_cell(c);
      std::optional<double> seconds;
      CellLock lock(dir.string());
      const CellEvent ev{c, i, cells.size()};
      CellEnd how = CellEnd::kept;
      try {
        if (!lock.try_lock()) continue;
        if (!runner.keep_earlier(c, dir, rec, seconds)) {
          sink.cell_started(ev);
          how = runner.ensemble(c, dir, rec);
        }
      } catch (const std::exception& e) {
        Runner::record_failure(dir, e, rec);
        how = CellEnd::trained;
      }
      sink.cell_finished(ev, how, rec, o.run);  // its line, as the cells of the jobs had theirs
    }
    // the whole run gathered, as the merge job of a SLURM array does
    const RunRequest whole_request = gathering_request(RunMode::gather);
    Runner whole(whole_request, o.run, sink);
    o.failed = 0;
    for (const auto& c : cells) {
      CellResult rec;
      (void)gather_one(whole, c, rec);
      if (!rec.ok()) ++o.failed;
      o.run.cells.push_back(rec);
    }
    o.run = reports(o.run);
    sink.run_finished(o.run);
    return o;
  }

  std::optional<RunRecord> last;  // the aggregated run, with findings, as last written
  for (size_t i = 0; i < cells.size(); ++i) {
    const auto& c = cells[i];
    if (preemption_requested())
      throw Preempted(
          fmt::format("stopped by signal {} before cell '{}'", preemption_signal(), c.name));
    const fs::path dir = join_inside(out / "cells", c.name, "cell name");
    CellResult rec = new_cell(c);
    const double t0 = active_seconds();  // pauses of the process left out
    std::optional<double> seconds;       // set for a cell that took its time in an earlier run
    const CellEvent ev{c, i, cells.size()};
    CellEnd how = CellEnd::trained;
    CellLock lock(dir.string());
    try {
      if (!c.ensemble_of.empty() && r.mode == RunMode::cells_only) {
        continue;  // an array task: the merge job (gather) combines the ensemble
      } else if (!c.ensemble_of.empty() && r.mode == RunMode::gather &&
                 cell_state(out.string(), c.name).status != CellStatus::done && lock.try_lock()) {
        sink.cell_started(ev);
        how = runner.ensemble(c, dir, rec);  // the merge job of a SLURM array
      } else if (gathering(r.mode)) {
        if (!runner.gather(c, dir, rec)) continue;  // not ended yet (gather_finished)
        how = CellEnd::gathered;
      } else if (!lock.try_lock()) {
        sink.cell_left(ev);
        continue;
      } else if (runner.keep_earlier(c, dir, rec, seconds)) {
        how = CellEnd::kept;
      } else if (!c.ensemble_of.empty()) {
        sink.cell_started(ev);
        how = runner.ensemble(c, dir, rec);
      } else {
        how = runner.restore_or_train(ev, dir, rec);
      }
    } catch (const Preempted&) {
      throw;  // the checkpoint is written; the cell resumes when the task runs again
    } catch (const std::exception& e) {  // one cell's failure never loses the others
      Runner::record_failure(dir, e, rec);
    }
    if (!rec.ok()) ++o.failed;
    const bool gathered = how == CellEnd::gathered;
    if (!gathered) rec.seconds = seconds ? *seconds : active_seconds() - t0;
    o.run.cells.push_back(rec);
    sink.cell_finished(ev, how, rec, o.run);
    // after every cell: a crash keeps what is done (a gather writes once, at the end)
    if (r.mode == RunMode::run) last = reports(o.run);
  }
  o.trained = runner.trained;
  o.reused = runner.reused;
  o.kept = runner.kept;
  if (r.mode != RunMode::cells_only) o.run = last ? std::move(*last) : reports(o.run);
  sink.run_finished(o.run);
  return o;
}

}  // namespace octb
