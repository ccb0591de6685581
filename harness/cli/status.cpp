// `octbench status RUN_DIR`: the state of every cell of a run folder, with
// failure reasons and SLURM job ids (docs/cluster.md).
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <filesystem>
#include <fstream>

#include "octbench/cli.h"
#include "octbench/error.h"
#include "octbench/run_plan.h"
#include "octbench/subprocess.h"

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
    nlohmann::json jobs;
    if (std::ifstream f(fs::path(a->dir) / "slurm" / "jobs.json"); f)
      jobs = nlohmann::json::parse(f, nullptr, false);
    const bool all_done = counts["done"] == static_cast<int>(plan.cells.size());
    if (a->json) {
      nlohmann::json out{{"run_dir", fs::absolute(a->dir).string()},
                         {"suite", plan.suite},
                         {"scale", plan.scale},
                         {"counts", counts},
                         {"cells", cells}};
      if (jobs.is_object()) out["slurm"] = jobs;
      fmt::print("{}\n", out.dump(2));
      return all_done ? 0 : 1;
    }
    fmt::print("{}: suite {} at scale {}, {} cells: {} done, {} running, {} failed, {} pending\n",
               a->dir, plan.suite, plan.scale, plan.cells.size(), counts["done"], counts["running"],
               counts["failed"], counts["pending"]);
    if (jobs.is_object() && jobs.contains("submissions")) {
      std::string ids;
      for (const auto& s : jobs["submissions"]) {
        fmt::print("slurm: {}: array job {} ({} tasks), merge job {}\n", s.value("what", "?"),
                   s.value("array_job", "?"), s.value("tasks", 0), s.value("merge_job", "?"));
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
    for (const auto& st : states) {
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
