// `octbench status RUN_DIR`: the state of every cell of a run folder, with
// failure reasons and SLURM job ids (docs/cluster.md).
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>

#include "octbench/cli.h"
#include "octbench/error.h"
#include "octbench/read_file.h"
#include "octbench/run_plan.h"
#include "octbench/run_progress.h"
#include "octbench/subprocess.h"
#include "octbench/suite.h"

namespace fs = std::filesystem;

namespace octb {

OCTB_CLI_COMMAND(
    status, "cells of a run folder: done, running, failed, pending (exit 0 only when all done)")
(CLI::App& sub, const GlobalOptions&) {
  struct Args {
    std::string dir;
    bool json = false;
  };
  auto a = std::make_shared<Args>();
  sub.add_option("run_dir", a->dir, "run folder of `octbench run` or `octbench submit`")
      ->required();
  sub.add_flag("--json", a->json, "machine-readable output");
  return [a] {
    const RunPlan plan = read_run_plan(a->dir);
    std::map<std::string, int> counts{{"done", 0}, {"running", 0}, {"failed", 0}, {"pending", 0}};
    nlohmann::json cells = nlohmann::json::array();
    std::vector<CellState> states;
    for (const auto& c : plan.cells) {
      states.push_back(cell_state(a->dir, c));
      const auto& st = states.back();
      ++counts[to_string(st.status)];
      nlohmann::json j{{"name", c}, {"status", to_string(st.status)}};
      if (!st.reason.empty()) j["reason"] = st.reason;
      if (st.checkpointed) j["checkpointed"] = true;
      if (st.cached) j["cached"] = true;
      if (!st.task.is_null()) j["task"] = st.task;
      cells.push_back(j);
    }
    const auto progress = read_run_progress(a->dir, plan.cells);
    nlohmann::json jobs;
    if (std::ifstream f(fs::path(a->dir) / "slurm" / "jobs.json"); f)
      jobs = nlohmann::json::parse(f, nullptr, false);
    // Pending cells that no running octbench selected (`run --cells`, `--shard`) are
    // left out of the time left: nothing will train them. Not under SLURM, whose
    // array tasks not started yet have no selection but will run.
    const auto selected = jobs.is_object() ? std::nullopt : live_cell_selections(a->dir);
    std::vector<CellState> to_train;
    int64_t unselected = 0;
    for (size_t i = 0; i < states.size(); ++i) {
      if (selected && states[i].status == CellStatus::pending && !selected->count(states[i].name)) {
        cells[i]["selected"] = false;
        ++unselected;
      } else {
        to_train.push_back(states[i]);
      }
    }
    // The training left, when the suite file still describes this run.
    std::optional<TimeLeft> left;
    std::string no_estimate;
    try {
      if (plan.suite_file.empty()) throw InputError("plan.json names no suite file");
      const Suite suite = load_suite(plan.suite_file, plan.scale, plan.dataset_dirs);
      nlohmann::json owner;
      if (std::ifstream f(fs::path(a->dir) / "owner.json"); f)
        owner = nlohmann::json::parse(f, nullptr, false);
      if (owner.is_object() &&
          owner.value("suite_hash", "") != run_identity(suite, plan.scale).value("suite_hash", ""))
        no_estimate = fmt::format("{} has changed since this run started", plan.suite_file);
      else
        left = estimate_time_left(suite, to_train, progress);
    } catch (const std::exception& e) {
      no_estimate = plan.suite_file.empty() ? std::string(e.what())
                                            : fmt::format("{} cannot be read ({})", plan.suite_file,
                                                          std::string(e.what()).substr(0, 120));
    }
    for (size_t i = 0; i < states.size(); ++i) {
      const auto& p = progress.at(states[i].name);
      if (p.epochs() > 0 && states[i].status != CellStatus::done)
        cells[i]["progress"] = {{"epochs", p.epochs()},
                                {"seconds", p.seconds()},
                                {"network", p.network},
                                {"epoch", p.epoch}};
    }
    const bool all_done = counts["done"] == static_cast<int>(plan.cells.size());
    // Cells that run side by side now (`run --jobs`, array tasks) share the rest: the
    // training seconds left over them is about the wall time left. Their epoch times,
    // measured side by side, already count the sharing.
    const int64_t at_once = left ? std::min<int64_t>(counts["running"], left->cells) : int64_t{0};
    // the wall time left, when known (0: not)
    const double wall =
        left && left->measured && at_once >= 2 ? left->seconds / static_cast<double>(at_once) : 0.0;
    if (a->json) {
      nlohmann::json out{{"run_dir", fs::absolute(a->dir).string()},
                         {"suite", plan.suite},
                         {"scale", plan.scale},
                         {"counts", counts},
                         {"cells", cells}};
      if (jobs.is_object()) out["slurm"] = jobs;
      if (const auto dj = read_json_or_null((fs::path(a->dir) / "decide.json").string());
          dj.is_object())
        out["decide"] = {{"rounds", dj.value("rounds", nlohmann::json::array()).size()},
                         {"claims", dj.value("claims", nlohmann::json::array())},
                         {"stopped", dj.value("stopped", "")}};
      if (left)
        out["time_left"] = {{"seconds", left->measured ? nlohmann::json(left->seconds) : nullptr},
                            {"epochs", left->epochs},
                            {"cells", left->cells},
                            {"similar_cells", left->similar_cells},
                            {"guessed_cells", left->guessed_cells},
                            {"not_selected", unselected},
                            {"at_most", left->at_most},
                            {"running_at_once", at_once},
                            {"wall_seconds", wall > 0 ? nlohmann::json(wall) : nullptr}};
      else
        out["time_left"] = {{"unknown", no_estimate}};
      fmt::print("{}\n", out.dump(2));
      return all_done ? 0 : 1;
    }
    fmt::print("{}: suite {} at scale {}, {} cells: {} done, {} running, {} failed, {} pending\n",
               a->dir, plan.suite, plan.scale, plan.cells.size(), counts["done"], counts["running"],
               counts["failed"], counts["pending"]);
    if (!left) {
      fmt::print("training left: not estimated ({})\n", no_estimate);
    } else if (left->cells > 0) {
      std::string how = fmt::format(
          "{} epochs in {} cell{}, at the median epoch time of {} configuration here", left->epochs,
          left->cells, left->cells == 1 ? "" : "s", left->cells == 1 ? "its" : "their");
      if (left->similar_cells > 0)
        how += fmt::format(
            "; {} at the epoch time of their configuration on another dataset of the same size",
            left->similar_cells);
      if (left->guessed_cells > 0)
        how += fmt::format(
            "; {} at the whole run's median epoch, as {} no epoch done yet",
            left->guessed_cells == left->cells ? std::string("all")
                                               : std::to_string(left->guessed_cells),
            left->guessed_cells == 1 ? "its configuration has" : "their configurations have");
      if (left->at_most) how += "; at most: the plateau schedule or a time budget may stop earlier";
      if (unselected > 0)
        how += fmt::format(
            "; not counted: {} pending cell{} that no running octbench selected (--cells, "
            "--shard)",
            unselected, unselected == 1 ? "" : "s");
      if (wall > 0)
        how += fmt::format("; {} cells run at a time now, so about {} of wall time", at_once,
                           format_duration(wall));
      fmt::print("training left: {} ({}; cells the cell cache holds take none)\n",
                 left->measured ? "about " + format_duration(left->seconds)
                                : std::string("not yet timed (no epoch done)"),
                 how);
    } else if (unselected > 0) {
      fmt::print(
          "training left: none for the running octbench; {} pending cell{} that it did not "
          "select (--cells, --shard) will not train until a run takes {}\n",
          unselected, unselected == 1 ? "" : "s", unselected == 1 ? "it" : "them");
    }
    // a --decide run (run --decide, submit --slurm --decide): its rounds and where each claim
    // stands
    if (const auto dj = read_json_or_null((fs::path(a->dir) / "decide.json").string());
        dj.is_object() && dj.contains("rounds") && dj["rounds"].is_array()) {
      std::map<std::string, int> verdicts;
      for (const auto& c : dj.value("claims", nlohmann::json::array()))
        if (c.is_object())
          ++verdicts[c.value("verdict", "?") == "continue" ? "undecided" : c.value("verdict", "?")];
      std::string by;
      for (const auto& [v, n] : verdicts)
        by += fmt::format("{}{} {}", by.empty() ? "" : ", ", n, v);
      fmt::print("--decide: {} round{} of added seeds; claims: {}{}\n", dj["rounds"].size(),
                 dj["rounds"].size() == 1 ? "" : "s", by.empty() ? "none judged yet" : by,
                 dj.contains("stopped") && dj["stopped"].is_string()
                     ? fmt::format(" (stopped: {})", dj["stopped"].get<std::string>())
                     : std::string());
    }
    if (jobs.is_object() && jobs.contains("submissions")) {
      std::string ids;
      for (const auto& s : jobs["submissions"]) {
        fmt::print("slurm: {}: array job {} ({} tasks), {} job {}\n", s.value("what", "?"),
                   s.value("array_job", "?"), s.value("tasks", 0), s.value("then", "merge"),
                   s.value("merge_job", "?"));
        ids += (ids.empty() ? "" : ",") + s.value("array_job", "") + "," + s.value("merge_job", "");
      }
      // what the scheduler says of them now (squeue knows only jobs not yet ended)
      const auto q = run_command(fmt::format("squeue -h -j {} -o '%i %T %R' 2>/dev/null", ids));
      if (q.rc == 0 && !q.output.empty()) {
        fmt::print("squeue:\n");
        std::istringstream in(q.output);
        for (std::string line; std::getline(in, line);) fmt::print("  {}\n", line);
      }
    }
    size_t w = 4;
    for (const auto& c : plan.cells) w = std::max(w, c.size());
    fmt::print("\n  {:<{}}  {:<8}  {:<12}  {}\n", "cell", w, "state", "slurm job", "note");
    for (size_t i = 0; i < states.size(); ++i) {
      const CellState& st = states[i];
      std::string job = "-";
      if (st.task.contains("SLURM_ARRAY_JOB_ID"))
        job = st.task.value("SLURM_ARRAY_JOB_ID", "") + "_" +
              st.task.value("SLURM_ARRAY_TASK_ID", "");
      else if (st.task.contains("SLURM_JOB_ID"))
        job = st.task.value("SLURM_JOB_ID", "");
      std::string note;
      if (st.status == CellStatus::failed) note = st.reason;
      if (st.status == CellStatus::running)  // task.json comes once its dataset is ready
        note = st.task.is_object() ? fmt::format("on {} (pid {})", st.task.value("host", "?"),
                                                 st.task.value("pid", 0))
                                   : "starting";
      if (st.status == CellStatus::pending && st.checkpointed) note = "checkpointed, resumes";
      if (cells[i].contains("selected"))
        note += std::string(note.empty() ? "" : "; ") + "no running octbench selected it";
      if (const auto& j = cells[i]; j.contains("progress"))
        note += fmt::format("{}network {}, epoch {} done", note.empty() ? "" : "; ",
                            j["progress"]["network"].get<int64_t>(),
                            j["progress"]["epoch"].get<int64_t>());
      if (st.cached) note = "from the cell cache";
      if (note.size() > 160) note = note.substr(0, 157) + "...";
      fmt::print("  {:<{}}  {:<8}  {:<12}  {}\n", st.name, w, to_string(st.status), job, note);
    }
    if (counts["failed"] + counts["pending"] > 0 && counts["running"] == 0)
      fmt::print(
          "\nrerun what is not done: octbench submit --retry-failed {} (or octbench run {} "
          "--out {} --resume)\n",
          a->dir, plan.suite_file, a->dir);
    return all_done ? 0 : 1;
  };
}

}  // namespace octb
