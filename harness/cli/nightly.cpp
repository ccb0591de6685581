// `octbench nightly SUITE --history DIR` and `octbench history DIR [accept |
// bisect]`: nightly comparison runs kept as a history, each judged against the
// accepted baseline and the recent runs of its series (octbench/history.h,
// docs/nightly.md).
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <sys/wait.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <numeric>
#include <set>
#include <sstream>

#include "octbench/atomic_file.h"
#include "octbench/cli.h"
#include "octbench/error.h"
#include "octbench/history.h"
#include "octbench/provenance.h"
#include "octbench/read_file.h"
#include "octbench/run_folder.h"
#include "octbench/run_results.h"
#include "octbench/stable_hash.h"
#include "octbench/subprocess.h"
#include "octbench/suite.h"
#include "process.h"

namespace fs = std::filesystem;

namespace octb {
namespace {

constexpr int kExitNotComparable = 3;

// "markerB-inception-vol-6d" of "markerB-inception-vol-6d-s3"
std::string configuration_label(const std::string& cell, int64_t seed) {
  const std::string suffix = "-s" + std::to_string(seed);
  if (cell.size() > suffix.size() &&
      cell.compare(cell.size() - suffix.size(), suffix.size(), suffix) == 0)
    return cell.substr(0, cell.size() - suffix.size());
  return cell;
}

std::string unit_of(const std::string& metric) {
  return metric.rfind("orientation", 0) == 0 ? "°" : "µm";
}

void print_decision(const RunDecision& d, const History& h) {
  if (d.new_series && d.series_start == d.run && h.runs.size() > 1)
    fmt::print("{}: a new series starts here ({}): nothing earlier to compare with\n", d.run,
               d.why_new);
  fmt::print("{}: judged against baseline {} (series from {})\n", d.run, d.baseline,
             d.series_start);
  fmt::print("  {:<48} {:<16} {:>12} {:>12} {:>10} {:>9} {:>8}  {}\n", "configuration", "metric",
             "reference", "this run", "change", "threshold", "p", "verdict");
  for (const auto& s : d.series) {
    const std::string u = unit_of(s.metric);
    std::string verdict = s.verdict;
    if (s.verdict == "regression")
      verdict = fmt::format("REGRESSION, began at {} (last good {})", s.first_bad,
                            s.last_good.empty() ? "-" : s.last_good);
    else if (s.verdict == "first")
      verdict = "first run of its series";
    if (!s.tested && s.verdict != "first") verdict += " (one seed: threshold only)";
    fmt::print("  {:<48} {:<16} {:>12.4g} {:>12.4g} {:>+10.3g} {:>9.3g} {:>8.2g}  {}\n", s.label,
               s.metric + " (" + u + ")", s.reference_mean, s.mean, s.change, s.threshold, s.p,
               verdict);
  }
  fmt::print("{}: {} regression{}\n", d.run, d.regressions(), d.regressions() == 1 ? "" : "s");
}

// The commits between the last good and the first bad run, and the command that reruns the
// regressed cells on a checkout.
void print_bisect(const History& h, const RunDecision& d, const std::string& dir) {
  std::set<std::pair<std::string, std::string>> ranges;
  std::vector<std::string> cells;
  for (const auto& s : d.series)
    if (s.verdict == "regression") {
      ranges.insert({s.last_good, s.first_bad});
      if (const HistoryRun* r = h.find(d.run); r && r->cells.count(s.label))
        for (const auto& c : r->cells.at(s.label)) cells.push_back(c);
    }
  if (ranges.empty()) {
    fmt::print("{}: no regression to bisect\n", d.run);
    return;
  }
  for (const auto& [good, bad] : ranges) {
    const HistoryRun* g = h.find(good);
    const HistoryRun* b = h.find(bad);
    if (!b) continue;
    const auto strip = [](std::string s) {
      const auto p = s.find("-dirty");
      return p == std::string::npos ? s : s.substr(0, p);
    };
    if (!g) {
      fmt::print("the regression began at {} ({}), the first run of its series\n", bad, b->git_sha);
      continue;
    }
    fmt::print("last good {} ({}), first bad {} ({})\n", good, g->git_sha, bad, b->git_sha);
    fmt::print("commits: git log --oneline {}..{}\n", strip(g->git_sha), strip(b->git_sha));
    const auto log = run_command("git log --oneline " + shell_quote(strip(g->git_sha)) + ".." +
                                 shell_quote(strip(b->git_sha)) + " 2>&1");
    if (log.rc == 0) fmt::print("{}", log.output);
    std::sort(cells.begin(), cells.end());
    cells.erase(std::unique(cells.begin(), cells.end()), cells.end());
    std::string seeds;
    for (auto s : b->seeds) seeds += (seeds.empty() ? "" : ",") + std::to_string(s);
    fmt::print(
        "rerun the regressed cells on a checkout of each commit (then build, and compare):\n"
        "  git checkout COMMIT && make build && build/octbench run {} --scale {} --seeds {} "
        "--cells {} --out {}/bisect/COMMIT\n",
        shell_quote(b->suite_file), b->scale, seeds,
        shell_quote(fmt::format("{}", fmt::join(cells, ","))), shell_quote(dir));
    fmt::print("or let octbench do it, commit by commit: octbench history bisect {} --run\n",
               shell_quote(dir));
  }
}

std::string strip_dirty(std::string s) {
  const auto p = s.find("-dirty");
  return p == std::string::npos ? s : s.substr(0, p);
}

// `history bisect DIR --run`: every commit after the last good run up to the first bad
// one, each checked out in a worktree of its own (DIR/bisect/COMMIT/src), built with
// `build`, and the regressed cells run there (DIR/bisect/COMMIT/run); a commit whose run
// is complete is not run again. Then each commit's mean beside the good and bad runs'.
int bisect_run(const History& h, const RunDecision& d, const std::string& dir,
               const std::string& repo, const std::string& build) {
  const SeriesDecision* reg = nullptr;
  for (const auto& s : d.series)
    if (s.verdict == "regression") {
      reg = &s;
      break;
    }
  if (!reg) {
    fmt::print("{}: no regression to bisect\n", d.run);
    return 0;
  }
  const HistoryRun* good = h.find(reg->last_good);
  const HistoryRun* bad = h.find(reg->first_bad);
  const HistoryRun* last = h.find(d.run);
  if (!good || !bad || !last)
    throw InputError(
        "history bisect --run: the regression began at the first run of its series: "
        "no good commit to start from");
  const auto root = run_command("git -C " + shell_quote(repo) + " rev-parse --show-toplevel");
  if (root.rc != 0)
    throw InputError(
        fmt::format("history bisect --run: '{}' is not a git checkout (--repo)", repo));
  const fs::path top = root.output.substr(0, root.output.find('\n'));
  const auto list = run_command("git -C " + shell_quote(repo) + " rev-list --reverse " +
                                shell_quote(strip_dirty(good->git_sha)) + ".." +
                                shell_quote(strip_dirty(bad->git_sha)));
  if (list.rc != 0)
    throw InputError(fmt::format("history bisect --run: git cannot list {}..{} in '{}': {}",
                                 good->git_sha, bad->git_sha, repo, list.output));
  std::vector<std::string> commits;
  std::istringstream in(list.output);
  for (std::string c; std::getline(in, c);)
    if (!c.empty()) commits.push_back(c);
  const fs::path suite_rel = fs::path(last->suite_file).lexically_relative(top);
  if (suite_rel.empty() || suite_rel.native().rfind("..", 0) == 0)
    throw InputError(
        fmt::format("history bisect --run: the suite '{}' is not inside the checkout "
                    "'{}' (--repo)",
                    last->suite_file, top.string()));
  std::vector<std::string> cells =
      last->cells.count(reg->label) ? last->cells.at(reg->label) : std::vector<std::string>{};
  std::string seeds;
  for (auto s : last->seeds) seeds += (seeds.empty() ? "" : ",") + std::to_string(s);
  auto mean = [](const std::vector<double>& v) {
    return v.empty() ? 0.0 : std::accumulate(v.begin(), v.end(), 0.0) / v.size();
  };
  const double mg = mean(good->values.at(reg->label).at(reg->metric));
  const double mb = mean(bad->values.at(reg->label).at(reg->metric));
  fmt::print("bisect {} {}: {} commit{} after {} ({:.4g}) up to {} ({:.4g})\n", reg->label,
             reg->metric, commits.size(), commits.size() == 1 ? "" : "s", good->git_sha, mg,
             bad->git_sha, mb);
  std::string first_bad;
  for (const auto& c : commits) {
    const fs::path base = fs::absolute(fs::path(dir) / "bisect" / c);
    const fs::path src = base / "src", out = base / "run";
    if (!fs::exists(out / "run.json")) {
      if (!fs::exists(src)) {
        fs::create_directories(base);
        const auto wt = run_command("git -C " + shell_quote(repo) + " worktree add --detach " +
                                    shell_quote(src.string()) + " " + shell_quote(c) + " 2>&1");
        if (wt.rc != 0) throw Error(fmt::format("git worktree add {}: {}", c, wt.output));
      }
      fmt::print("{}: building ({})\n", c.substr(0, 12), build);
      std::fflush(stdout);
      const auto b = run_command("cd " + shell_quote(src.string()) + " && " + build + " 2>&1");
      if (b.rc != 0) {
        fmt::print("{}: the build failed (exit {}); skipped\n{}\n", c.substr(0, 12), b.rc,
                   b.output.substr(b.output.size() > 2000 ? b.output.size() - 2000 : 0));
        continue;
      }
      std::string cmd = shell_quote((src / "build" / "octbench").string()) + " run " +
                        shell_quote((src / suite_rel).string()) + " --scale " +
                        shell_quote(last->scale) + " --out " + shell_quote(out.string()) +
                        " --no-cache --jobs 1" + (fs::exists(out) ? " --resume" : "");
      if (!seeds.empty()) cmd += " --seeds " + shell_quote(seeds);
      if (!cells.empty())
        cmd += " --cells " + shell_quote(fmt::format("{}", fmt::join(cells, ",")));
      fmt::print("{}: {}\n", c.substr(0, 12), cmd);
      std::fflush(stdout);
      const auto r = run_command(cmd + " 2>&1");
      if (!fs::exists(out / "run.json")) {
        fmt::print("{}: the run wrote no run.json (exit {}); skipped\n", c.substr(0, 12), r.rc);
        continue;
      }
    }
    RunRecord run = read_run(out.string());
    std::vector<double> v;
    for (const auto& cell : run.cells)
      if (cell.ok() && cell.metrics)
        if (const MetricValue* m =
                cell.metrics->find(reg->metric.substr(0, reg->metric.find('.')), "mae"))
          v.push_back(m->mean);
    if (v.empty()) {
      fmt::print("{}: no finished cell\n", c.substr(0, 12));
      continue;
    }
    const double m = mean(v);
    const bool like_bad = std::abs(m - mb) < std::abs(m - mg);
    if (like_bad && first_bad.empty()) first_bad = c;
    fmt::print("{}: {:.4g} {} (like the {} run)\n", c.substr(0, 12), m, unit_of(reg->metric),
               like_bad ? "bad" : "good");
  }
  if (!first_bad.empty())
    fmt::print("first commit like the bad run: {}\n  git show {}\n", first_bad, first_bad);
  else
    fmt::print("no commit in the range ran like the bad run\n");
  return 0;
}

fs::path history_file(const std::string& dir) { return fs::path(dir) / "history.json"; }

void write_page(const std::string& dir, const History& h, const DecisionOptions& o) {
  write_text_atomic((fs::path(dir) / "history.html").string(), history_html(h, o));
}

void add_decision_options(CLI::App& sub, DecisionOptions& o) {
  sub.add_option("--alpha", o.alpha,
                 "one-sided level of the t-test per configuration × metric (default 1e-4)")
      ->check(CLI::Range(1e-12, 0.5));
  sub.add_option("--rel", o.rel,
                 "practical threshold: a change smaller than this share of the reference is no "
                 "alarm (default 0.05)")
      ->check(CLI::Range(0.0, 10.0));
  sub.add_option("--position-um", o.position_abs_um,
                 "practical threshold floor for position MAE, µm (default 1)")
      ->check(CLI::Range(0.0, 1e6));
  sub.add_option("--orientation-deg", o.orientation_abs_deg,
                 "practical threshold floor for orientation MAE, degrees (default 0.01)")
      ->check(CLI::Range(0.0, 1e3));
}

}  // namespace

OCTB_CLI_COMMAND(nightly,
                 "run a suite into a history of nights and judge it: exit 0 no change, 1 a "
                 "regression, 3 not comparable (machine or suite changed)")
(CLI::App& sub, const GlobalOptions& g) {
  struct Args {
    std::string suite, history, scale = "paper", seeds, date, sha, jobs;
    int64_t rotate = 0;
    DecisionOptions o;
  };
  auto a = std::make_shared<Args>();
  sub.add_option("suite", a->suite, "suite .toml")->required();
  sub.add_option("--history", a->history, "the history folder (history.json, runs/, history.html)")
      ->required();
  sub.add_option(
      "--scale", a->scale,
      "paper (the suite as written, the default) | lite | smoke | one the suite defines");
  sub.add_option("--seeds", a->seeds, "these seeds in place of the suite's, e.g. 4,5,6");
  sub.add_option("--rotate-seeds", a->rotate,
                 "N new seeds each night: night k (0-based, in this history) runs seeds "
                 "kN+1 .. kN+N, so each night is a fresh draw of training noise")
      ->check(CLI::Range(int64_t{1}, int64_t{1000}));
  sub.add_option("--date", a->date,
                 "record the run under this date, YYYY-MM-DD (default today, UTC)");
  sub.add_option("--sha", a->sha,
                 "record the run under this commit (default the build's, `octbench --version`)");
  sub.add_option("--jobs", a->jobs, "passed to `run` (default auto)");
  add_decision_options(sub, a->o);
  return [a, &g] {
    if (!a->seeds.empty() && a->rotate > 0)
      throw InputError("--seeds and --rotate-seeds exclude each other");
    const fs::path dir = a->history;
    fs::create_directories(dir);
    CellLock lock(dir.string());
    if (!lock.try_lock())
      throw InputError(fmt::format(
          "history '{}' is held by another `octbench nightly` (its .lock): wait for it, or use "
          "another --history",
          dir.string()));
    History h = read_history(history_file(dir.string()).string());  // refused if damaged
    std::string sha = a->sha.empty() ? git_sha() : a->sha;
    const bool dirty = sha.find("-dirty") != std::string::npos;
    std::string date = a->date.empty() ? utc_now("%Y-%m-%d") : a->date;
    if (date.size() != 10 || date[4] != '-' || date[7] != '-')
      throw InputError(fmt::format("--date '{}' must be YYYY-MM-DD", date));
    for (char c : sha)
      if (!std::isalnum(static_cast<unsigned char>(c)) && c != '-')
        throw InputError(fmt::format("--sha '{}' must be a commit (letters, digits, '-')", sha));
    const std::string id = date + "-" + sha;
    const HistoryRun* existing = h.find(id);
    std::string seeds = a->seeds;
    if (existing) {
      seeds.clear();
      for (auto s : existing->seeds) seeds += (seeds.empty() ? "" : ",") + std::to_string(s);
    } else if (a->rotate > 0) {
      const int64_t k = static_cast<int64_t>(h.runs.size());
      for (int64_t s = 1; s <= a->rotate; ++s)
        seeds += (seeds.empty() ? "" : ",") + std::to_string(k * a->rotate + s);
    }
    const fs::path out = dir / "runs" / id;
    if (!existing) {
      // `octbench run`, resumable: a night that stopped goes on where it was
      std::vector<std::string> argv{self_exe()};
      for (const auto& x : child_global_args(g)) argv.push_back(x);
      if (g.threads > 0) argv.insert(argv.end(), {"--threads", std::to_string(g.threads)});
      argv.insert(argv.end(), {"run", a->suite, "--scale", a->scale, "--out", out.string(),
                               "--cache", (dir / "cache" / sha).string()});
      if (!seeds.empty()) argv.insert(argv.end(), {"--seeds", seeds});
      if (!a->jobs.empty()) argv.insert(argv.end(), {"--jobs", a->jobs});
      if (fs::exists(out / "run.json") || fs::exists(out / "owner.json"))
        argv.push_back("--resume");
      std::string shown;
      for (const auto& x : argv) shown += (shown.empty() ? "" : " ") + shell_quote(x);
      fmt::print("nightly {}: {}\n", id, shown);
      std::fflush(stdout);
      const pid_t pid = fork();
      if (pid == 0) {
        std::vector<char*> cargv;
        for (auto& x : argv) cargv.push_back(x.data());
        cargv.push_back(nullptr);
        execv(cargv[0], cargv.data());
        _exit(127);
      }
      int status = 0;
      while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
      }
      const int rc = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      if (rc == 2) return 2;  // bad input: the run said why
      if (!fs::exists(out / "run.json"))
        throw Error(
            fmt::format("nightly {}: `octbench run` ended with {} and wrote no run.json "
                        "in {}; run `octbench nightly` again to resume it",
                        id, rc, out.string()));
      RunRecord run = read_run(out.string());
      aggregate_run(run);
      HistoryRun r;
      r.id = id;
      r.date = date;
      r.git_sha = sha;
      r.dirty = dirty;
      const auto& p = run.provenance;
      r.machine = {
          {"cpu", p.value("cpu", std::string())},
          {"isa", p.value("onednn_isa", std::string())},
          {"threads", p.value("threads", 0)},
          {"libtorch", p.contains("libraries") ? p["libraries"].value("libtorch", "") : ""},
          {"device", p.value("device", std::string("cpu"))}};
      r.suite_file = fs::absolute(a->suite).lexically_normal().string();
      r.suite_hash = fmt::format("{:016x}", stable_hash(read_text(a->suite)));
      r.scale = a->scale;
      if (const auto env = seeds_from_environment(); seeds.empty() && env) {
        for (auto s : *env) seeds += (seeds.empty() ? "" : ",") + std::to_string(s);
      }
      std::set<int64_t> seen;
      for (const auto& c : run.cells) seen.insert(c.seed);
      r.seeds.assign(seen.begin(), seen.end());
      for (const auto& [name, ds] : run.datasets.items())
        r.datasets[name] = ds.value("content_hash", std::string());
      r.dir = fs::path("runs") / id;
      r.command = shown;
      int failed = 0;
      for (const auto& c : run.cells) {
        const std::string label = configuration_label(c.name, c.seed);
        r.cells[label].push_back(c.name);
        if (!c.ok() || !c.metrics) {
          ++failed;
          continue;
        }
        for (const char* part : {"position", "orientation"})
          if (const MetricValue* m = c.metrics->find(part, "mae"))
            r.values[label][std::string(part) + ".mae"].push_back(m->mean);
      }
      if (failed)
        fmt::print("nightly {}: {} cell{} failed (their figures are missing from the history)\n",
                   id, failed, failed == 1 ? "" : "s");
      h.runs.push_back(std::move(r));
      write_history(history_file(dir.string()).string(), h);
    } else {
      fmt::print("nightly {}: already in the history; judged again, not run\n", id);
    }
    size_t index = 0;
    for (size_t i = 0; i < h.runs.size(); ++i)
      if (h.runs[i].id == id) index = i;
    const RunDecision d = decide(h, index, a->o);
    print_decision(d, h);
    write_page(dir.string(), h, a->o);
    fmt::print("wrote {} and {}\n", history_file(dir.string()).string(),
               (dir / "history.html").string());
    if (d.regressions() > 0) {
      print_bisect(h, d, dir.string());
      return 1;
    }
    if (d.new_series && index > 0) return kExitNotComparable;
    return 0;
  };
}

OCTB_CLI_COMMAND(history,
                 "a nightly history: every run's verdicts (table or --json), `accept RUN` to make "
                 "a run the baseline, `bisect` for the commits of a regression")
(CLI::App& sub, const GlobalOptions&) {
  struct Args {
    std::string dir, run, reason, repo = ".", build = "make build";
    bool json = false, run_bisect = false;
    DecisionOptions o;
  };
  auto a = std::make_shared<Args>();
  auto* show = &sub;
  show->add_option("dir", a->dir, "the history folder (as given to nightly --history)");
  show->add_flag("--json", a->json, "every run's decision as JSON");
  add_decision_options(sub, a->o);
  auto* accept = sub.add_subcommand("accept", "make a run the baseline of its series (recorded)");
  accept->add_option("run", a->run, "the run's folder, DIR/runs/ID")->required();
  accept->add_option("--reason", a->reason, "why (recorded in history.json)")->required();
  auto* bisect = sub.add_subcommand(
      "bisect",
      "the commits between the last good and the first bad run of the last run's "
      "regressions, and the command that reruns the regressed cells");
  bisect->add_option("dir", a->dir, "the history folder")->required();
  bisect->add_flag("--run", a->run_bisect,
                   "check out, build and run the regressed cells at every commit of the range "
                   "(DIR/bisect/COMMIT; resumable: a commit already run is not run again)");
  bisect->add_option("--repo", a->repo, "the git checkout (default: the working folder)");
  bisect->add_option("--build", a->build,
                     "how to build a checkout, run in it (default \"make build\"; the binary must "
                     "end up at build/octbench)");
  sub.require_subcommand(0, 1);
  return [a, accept, bisect, &sub] {
    if (accept->parsed()) {
      const fs::path run = fs::absolute(a->run).lexically_normal();
      const fs::path dir = run.parent_path().parent_path();
      CellLock lock(dir.string());
      if (!lock.try_lock())
        throw InputError(
            fmt::format("history '{}' is held by a running `octbench nightly`", dir.string()));
      History h = read_history(history_file(dir.string()).string());
      const std::string id = run.filename().string();
      if (!fs::exists(history_file(dir.string())) || !h.find(id))
        throw InputError(fmt::format(
            "'{}' is not a run of a history: give DIR/runs/ID of a run `octbench nightly` "
            "recorded (history '{}')",
            a->run, history_file(dir.string()).string()));
      h.accepted.push_back({id, a->reason, iso_time_now()});
      write_history(history_file(dir.string()).string(), h);
      write_page(dir.string(), h, a->o);
      fmt::print(
          "{}: accepted as the baseline of its series ({}); later runs are judged against it\n", id,
          a->reason);
      return 0;
    }
    if (a->dir.empty()) throw InputError("history: give the history folder (DIR)");
    if (!fs::exists(history_file(a->dir)))
      throw InputError(
          fmt::format("'{}' holds no history.json (make one with `octbench nightly "
                      "SUITE --history {}`)",
                      a->dir, a->dir));
    const History h = read_history(history_file(a->dir).string());
    if (h.runs.empty()) {
      fmt::print("{}: no runs yet\n", a->dir);
      return 0;
    }
    if (bisect->parsed()) {
      const auto d = decide(h, h.runs.size() - 1, a->o);
      print_bisect(h, d, a->dir);
      if (a->run_bisect) {
        CellLock lock(a->dir);
        if (!lock.try_lock())
          throw InputError(
              fmt::format("history '{}' is held by a running `octbench nightly`", a->dir));
        return bisect_run(h, d, a->dir, a->repo, a->build);
      }
      return 0;
    }
    (void)sub;
    const std::vector<RunDecision> all = decide_all(h, a->o);
    if (a->json) {
      nlohmann::json out = nlohmann::json::array();
      for (size_t i = 0; i < h.runs.size(); ++i) {
        const auto& d = all[i];
        nlohmann::json series = nlohmann::json::array();
        for (const auto& s : d.series)
          series.push_back({{"configuration", s.label},
                            {"metric", s.metric},
                            {"verdict", s.verdict},
                            {"reference_mean", s.reference_mean},
                            {"mean", s.mean},
                            {"change", s.change},
                            {"threshold", s.threshold},
                            {"t", s.t},
                            {"p", s.p},
                            {"tested", s.tested},
                            {"noise_sd", s.noise_sd},
                            {"reference_runs", s.reference_runs},
                            {"first_bad", s.first_bad},
                            {"last_good", s.last_good}});
        out.push_back({{"run", d.run},
                       {"git_sha", h.runs[i].git_sha},
                       {"date", h.runs[i].date},
                       {"baseline", d.baseline},
                       {"series_start", d.series_start},
                       {"new_series", d.new_series && i > 0},
                       {"why_new", d.why_new},
                       {"regressions", d.regressions()},
                       {"series", series}});
      }
      std::cout << nlohmann::json{{"schema_version", 1},
                                  {"kind", "octbench.history_decisions"},
                                  {"runs", out}}
                       .dump(2)
                << "\n";
      return 0;
    }
    fmt::print("{:<28} {:<14} {:<6} {:>11}  {}\n", "run", "commit", "seeds", "regressions",
               "notes");
    for (size_t i = 0; i < h.runs.size(); ++i) {
      const auto& d = all[i];
      std::string notes;
      for (const auto& acc : h.accepted)
        if (acc.run == d.run) notes += "accepted: " + acc.reason + "; ";
      if (d.new_series && i > 0) notes += "new series (" + d.why_new + "); ";
      for (const auto& s : d.series)
        if (s.verdict == "regression")
          notes += fmt::format("{} {} {:+.3g} {} (began {}); ", s.label, s.metric, s.change,
                               unit_of(s.metric), s.first_bad);
      fmt::print("{:<28} {:<14} {:<6} {:>11}  {}\n", d.run, h.runs[i].git_sha.substr(0, 14),
                 h.runs[i].seeds.size(), d.regressions(), notes);
    }
    print_decision(all.back(), h);
    return 0;
  };
}

}  // namespace octb
