#include "octbench/run_plan.h"

#include <fmt/format.h>
#include <fnmatch.h>
#include <unistd.h>

#include <cctype>
#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "octbench/atomic_file.h"
#include "octbench/error.h"
#include "octbench/provenance.h"
#include "octbench/read_file.h"
#include "octbench/run_folder.h"
#include "octbench/safe_path.h"
#include "octbench/stable_hash.h"
#include "octbench/subprocess.h"
#include "octbench/suite.h"

namespace fs = std::filesystem;

namespace octb {
namespace {}  // namespace

nlohmann::json RunPlan::to_json() const {
  return {{"schema_version", 1}, {"kind", "octbench.plan"},
          {"suite", suite},      {"suite_file", suite_file},
          {"scale", scale},      {"dataset_dirs", dataset_dirs},
          {"cells", cells}};
}

RunPlan make_run_plan(const Suite& suite, const std::string& suite_file, const std::string& scale,
                      const std::map<std::string, std::string>& dataset_dirs) {
  RunPlan p;
  p.suite = suite.name;
  p.suite_file = fs::absolute(suite_file).string();
  p.scale = scale;
  p.dataset_dirs = dataset_dirs;
  for (const auto& c : suite.cells) p.cells.push_back(c.name);
  return p;
}

nlohmann::json run_identity(const Suite& suite, const std::string& scale) {
  nlohmann::json cells = nlohmann::json::array();
  for (const auto& c : suite.cells)
    cells.push_back({{"name", c.name}, {"key", c.key}, {"seed", c.train.seed}});
  return {{"suite", suite.name},
          {"scale", scale},
          {"suite_hash", fmt::format("{:016x}", stable_hash(cells.dump()))}};
}

std::map<std::string, std::string> parse_dataset_dirs(const std::vector<std::string>& values) {
  std::map<std::string, std::string> dirs;
  for (const auto& kv : values) {
    const auto eq = kv.find('=');
    if (eq == std::string::npos || eq == 0)
      throw InputError(
          fmt::format("--dataset-dir '{}' must be NAME=DIR (NAME: a dataset of the suite)", kv));
    dirs[kv.substr(0, eq)] = kv.substr(eq + 1);
  }
  return dirs;
}

void write_run_plan(const std::string& dir, const RunPlan& plan) {
  const fs::path p = fs::path(dir) / "plan.json";
  const auto j = plan.to_json();
  if (read_json_or_null(p) == j) return;
  write_text_atomic(p.string(), j.dump(2) + "\n");
}

std::vector<std::string> planned_cell_names(const std::string& dir) {
  std::error_code ec;
  return fs::exists(fs::path(dir) / "plan.json", ec) ? read_run_plan(dir).cells
                                                     : std::vector<std::string>{};
}

size_t planned_cells(const std::string& dir) { return planned_cell_names(dir).size(); }

RunPlan read_run_plan(const std::string& dir) {
  const fs::path p = fs::path(dir) / "plan.json";
  if (!fs::exists(p))
    throw InputError(fmt::format(
        "'{}' is missing: '{}' is not a run folder written by `octbench run` or `octbench "
        "submit` (give the folder that holds run.json or slurm/)",
        p.string(), dir));
  const auto j = read_json_or_null(p);
  RunPlan r;
  try {
    if (!j.is_object() || j.value("kind", "") != "octbench.plan") throw std::runtime_error("kind");
    r.suite = j.at("suite").get<std::string>();
    r.suite_file = j.at("suite_file").get<std::string>();
    r.scale = j.at("scale").get<std::string>();
    r.dataset_dirs = j.at("dataset_dirs").get<std::map<std::string, std::string>>();
    r.cells = j.at("cells").get<std::vector<std::string>>();
  } catch (const std::exception&) {
    throw InputError(
        fmt::format("'{}' is damaged (not an octbench plan): run the suite again into a new --out",
                    p.string()));
  }
  return r;
}

const char* to_string(CellStatus s) {
  switch (s) {
    case CellStatus::done:
      return "done";
    case CellStatus::failed:
      return "failed";
    case CellStatus::running:
      return "running";
    case CellStatus::pending:
      return "pending";
  }
  return "?";
}

CellState cell_state(const std::string& run_dir, const std::string& cell) {
  CellState s;
  s.name = cell;
  const fs::path d = join_inside(fs::path(run_dir) / "cells", cell, "cell name");
  std::error_code ec;
  s.checkpointed = fs::exists(d / "checkpoint-0.pt", ec);
  s.cached = fs::exists(d / "cached.json", ec);
  if (auto t = read_json_or_null(d / "task.json"); t.is_object()) s.task = t;
  const auto m = read_json_or_null(d / "metrics.json");
  if (m.is_object() && m.value("status", "") == "ok") {
    s.status = CellStatus::done;
    return s;
  }
  if (CellLock::held_elsewhere(d.string())) {
    s.status = CellStatus::running;
    return s;
  }
  if (m.is_object() && m.value("status", "") == "failed") {
    s.status = CellStatus::failed;
    s.reason = m.value("error", "failed");
    return s;
  }
  if (auto f = read_json_or_null(d / "failed.json"); f.is_object()) {
    s.status = CellStatus::failed;
    s.reason = f.value("error", "failed");
    if (f.contains("task")) s.task = f["task"];
  }
  return s;
}

bool cells_match(const std::string& patterns, const std::string& name) {
  if (patterns.empty()) return true;
  size_t at = 0;
  while (at <= patterns.size()) {
    const size_t comma = std::min(patterns.find(',', at), patterns.size());
    const std::string p = patterns.substr(at, comma - at);
    if (!p.empty() && fnmatch(p.c_str(), name.c_str(), 0) == 0) return true;
    at = comma + 1;
  }
  return false;
}

nlohmann::json current_task() {
  nlohmann::json t{{"host", host_name()}, {"pid", getpid()}, {"started", iso_time_now()}};
  for (const char* k :
       {"SLURM_JOB_ID", "SLURM_ARRAY_JOB_ID", "SLURM_ARRAY_TASK_ID", "SLURM_RESTART_COUNT"})
    if (const char* v = std::getenv(k)) t[k] = v;
  return t;
}

namespace {

// A host name as a file-name part: letters, digits, '.', '-' and '_' only.
std::string file_part(std::string s) {
  for (char& c : s)
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '.' && c != '-' && c != '_') c = '_';
  return s.empty() ? std::string("host") : s;
}

// A selection file as CellSelection writes it: host, pid and cells.
bool well_formed(const nlohmann::json& j) {
  return j.is_object() && j.contains("host") && j["host"].is_string() && j.contains("pid") &&
         j["pid"].is_number_integer() && j.contains("cells") && j["cells"].is_array();
}

// Whether a selection file names a process of this host that has ended.
bool ended_here(const nlohmann::json& j, const std::string& host) {
  return well_formed(j) && j["host"] == host && !process_alive(j["pid"].get<int64_t>());
}

}  // namespace

CellSelection::CellSelection(const std::string& run_dir, const std::vector<std::string>& cells) {
  const fs::path dir = fs::path(run_dir) / "selections";
  fs::create_directories(dir);
  const std::string host = host_name();
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {  // what killed processes left here
    if (ended_here(read_json_or_null(e.path()), host)) fs::remove(e.path(), ec);
  }
  path_ = (dir / fmt::format("{}-{}.json", file_part(host), getpid())).string();
  nlohmann::json j = current_task();
  j["cells"] = cells;
  write_text_atomic(path_, j.dump(2) + "\n");
}

CellSelection::~CellSelection() {
  std::error_code ec;
  fs::remove(path_, ec);
}

std::optional<std::set<std::string>> live_cell_selections(const std::string& run_dir) {
  const fs::path dir = fs::path(run_dir) / "selections";
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return std::nullopt;
  const std::string host = host_name();
  std::optional<std::set<std::string>> cells;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const auto j = read_json_or_null(e.path());
    if (!well_formed(j) || ended_here(j, host)) continue;  // a damaged file names no one
    if (!cells) cells.emplace();
    for (const auto& c : j["cells"])
      if (c.is_string()) cells->insert(c.get<std::string>());
  }
  return cells;
}

}  // namespace octb
