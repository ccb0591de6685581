#include "octbench/parallelism.h"

#include <fmt/format.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <thread>

#include "octbench/atomic_file.h"
#include "octbench/provenance.h"
#include "octbench/stable_hash.h"

namespace fs = std::filesystem;

namespace octb {

std::string Plan::str() const {
  return fmt::format("{} × {} thread{}", jobs, threads, threads == 1 ? "" : "s");
}

std::vector<Plan> candidate_plans(int budget, int max_jobs) {
  std::vector<Plan> out;
  if (budget < 1) return out;
  const int most = std::min(budget, std::max(1, max_jobs));
  for (int j = 1; j <= most; ++j)
    if (budget % j == 0 || j == most) out.push_back({j, budget / j});
  // as many processes as there are cells, of one thread each: a process of
  // several threads that waits passively can be slower than one of one thread
  if (out.back().threads > 1) out.push_back({most, 1});
  return out;
}

const PlanTiming* ConfigTiming::find(const Plan& p) const {
  for (const auto& t : plans)
    if (t.plan == p) return &t;
  return nullptr;
}

nlohmann::json ParallelismChoice::to_json() const {
  return {{"jobs", plan.jobs},
          {"threads", plan.threads},
          {"baseline", {{"jobs", baseline.jobs}, {"threads", baseline.threads}}},
          {"ratio", ratio},
          {"measured", measured},
          {"configurations_timed", configs_timed},
          {"configurations", configs_total},
          {"configurations_from_cache", configs_from_cache},
          {"why", why}};
}

ParallelismChoice choose_plan(const std::vector<ConfigTiming>& timed, int budget,
                              int configs_total) {
  ParallelismChoice c;
  c.baseline = {1, std::max(1, budget)};
  c.plan = c.baseline;
  c.configs_total = configs_total;
  std::vector<Plan> plans;
  for (const auto& t : timed) {
    ++c.configs_timed;
    if (t.from_cache) ++c.configs_from_cache;
    for (const auto& p : t.plans)
      if (std::find(plans.begin(), plans.end(), p.plan) == plans.end()) plans.push_back(p.plan);
  }
  // estimated seconds of training per plan; a plan not timed on every configuration is out
  auto cost = [&](const Plan& p) {
    double s = 0;
    for (const auto& t : timed) {
      const PlanTiming* pt = t.find(p);
      if (!pt || !(pt->samples_per_s > 0)) return std::numeric_limits<double>::infinity();
      s += std::max(t.work, 1.0) / pt->samples_per_s;
    }
    return s;
  };
  if (timed.empty() || plans.empty()) {
    c.why = "nothing to time";
    return c;
  }
  double best = std::numeric_limits<double>::infinity();
  for (const auto& p : plans)
    if (const double s = cost(p); s < best) {
      best = s;
      c.plan = p;
    }
  const double base = cost(c.baseline);
  c.measured = std::isfinite(best);
  c.ratio = std::isfinite(base) && best > 0 ? base / best : 1;
  return c;
}

nlohmann::json machine_class() {
  const auto p = provenance(1, 0);
  const char* wait = std::getenv("OMP_WAIT_POLICY");
  const char* spin = std::getenv("GOMP_SPINCOUNT");
  return {{"cpu", p.at("cpu")},
          {"cpu_flags", p.at("cpu_flags")},
          {"onednn_isa", p.at("onednn_isa")},
          {"cpu_count", std::thread::hardware_concurrency()},
          {"libtorch", TORCH_VERSION},
          {"wait_policy", wait && *wait ? wait : "default"},
          {"spin_count", spin && *spin ? spin : "default"}};
}

std::string calibration_key(const nlohmann::json& config) {
  return fmt::format("{:016x}", stable_hash(config.dump()));
}

std::string default_calibration_dir() {
  if (const char* e = std::getenv("OCTBENCH_CALIBRATION_CACHE"); e && *e) return e;
  return (fs::path("results") / "cache" / "calibration").string();
}

namespace {
constexpr int kCalibrationSchema = 1;
}

std::optional<ConfigTiming> read_calibration(const std::string& dir, const std::string& key,
                                             std::string* warning) {
  const fs::path file = fs::path(dir) / (key + ".json");
  std::error_code ec;
  if (!fs::is_regular_file(file, ec)) return std::nullopt;
  auto damaged = [&](const std::string& why) -> std::optional<ConfigTiming> {
    if (warning) *warning = fmt::format("calibration '{}' {}: measuring again", file.string(), why);
    return std::nullopt;
  };
  std::ifstream f(file);
  const auto j = nlohmann::json::parse(f, nullptr, false);
  if (j.is_discarded() || !j.is_object()) return damaged("is not valid JSON");
  try {
    if (j.at("schema_version").get<int>() != kCalibrationSchema)
      return damaged("has another schema_version");
    ConfigTiming t;
    t.key = key;
    t.config = j.at("config");
    if (calibration_key(t.config) != key) return damaged("does not match its name");
    t.date = j.at("date").get<std::string>();
    t.seconds = j.at("seconds").get<double>();
    for (const auto& p : j.at("plans")) {
      PlanTiming pt;
      pt.plan = {p.at("jobs").get<int>(), p.at("threads").get<int>()};
      pt.samples_per_s = p.at("samples_per_s").get<double>();
      pt.per_process = p.at("per_process").get<std::vector<double>>();
      if (pt.plan.jobs < 1 || pt.plan.threads < 1 || !(pt.samples_per_s > 0) ||
          !std::isfinite(pt.samples_per_s))
        return damaged("holds a plan that is not positive");
      t.plans.push_back(pt);
    }
    t.from_cache = true;
    return t;
  } catch (const nlohmann::json::exception& e) {
    return damaged(fmt::format("is malformed ({})", e.what()));
  }
}

nlohmann::json plans_to_json(const std::vector<PlanTiming>& plans) {
  nlohmann::json out = nlohmann::json::array();
  for (const auto& p : plans)
    out.push_back({{"jobs", p.plan.jobs},
                   {"threads", p.plan.threads},
                   {"samples_per_s", p.samples_per_s},
                   {"per_process", p.per_process}});
  return out;
}

void write_calibration(const std::string& dir, const ConfigTiming& t) {
  const nlohmann::json plans = plans_to_json(t.plans);
  const nlohmann::json j{{"schema_version", kCalibrationSchema},
                         {"config", t.config},
                         {"date", t.date},
                         {"seconds", t.seconds},
                         {"octbench_version", octbench_version()},
                         {"git_sha", git_sha()},
                         {"plans", plans}};
  fs::create_directories(dir);
  write_text_atomic((fs::path(dir) / (t.key + ".json")).string(), j.dump(2) + "\n");
}

}  // namespace octb
