#include "cell_jobs.h"

#include <fmt/format.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <thread>

#include "octbench/active_clock.h"
#include "octbench/crash_report.h"
#include "octbench/preemption.h"
#include "octbench/progress.h"
#include "octbench/provenance.h"
#include "octbench/run_plan.h"
#include "octbench/run_progress.h"
#include "octbench/subprocess.h"

namespace fs = std::filesystem;

namespace octb {
namespace {

using Clock = std::chrono::steady_clock;

struct Running {
  size_t index;
  double t0;  // active_seconds(): a stop of this process (and its cells) left out
};

// A cell name as a --cells pattern that matches only itself.
std::string exact_pattern(const std::string& name) {
  std::string p;
  for (char c : name) {
    if (c == '*' || c == '?' || c == '[' || c == ']' || c == '\\') p += '\\';
    p += c;
  }
  return p;
}

// The last line of a log that says something (an error, usually).
std::string last_line(const std::string& path) {
  std::ifstream f(path);
  std::string line, last;
  while (std::getline(f, line))
    if (line.find_first_not_of(" \t\r") != std::string::npos) last = line;
  return last.size() > 300 ? last.substr(0, 300) + " ..." : last;
}

std::string how_it_ended(int status) {
  if (WIFEXITED(status)) return fmt::format("exited with status {}", WEXITSTATUS(status));
  if (WIFSIGNALED(status))
    return fmt::format("killed by signal {} ({})", WTERMSIG(status),
                       fatal_signal_name(WTERMSIG(status)));
  return "ended";
}

}  // namespace

JobsOutcome run_cell_jobs(const CellJobs& j,
                          const std::function<void(const std::string&)>& after_each) {
  const fs::path logs = fs::path(j.out) / "logs";
  fs::create_directories(logs);
  const size_t n = j.cells.size();
  const bool tty = isatty(STDOUT_FILENO);
  JobsOutcome outcome;
  std::map<pid_t, Running> running;
  size_t next = 0, ended = 0;
  bool stopping = false, stopped = false;
  auto last_progress = Clock::now();
  auto log_of = [&](size_t i) { return (logs / (j.cells[i] + ".log")).string(); };
  auto start = [&](size_t i) {
    if (j.resume && cell_state(j.out, j.cells[i]).status == CellStatus::done) {
      ++ended;
      ++outcome.done;
      fmt::print("[{}/{}] {}: finished earlier, kept\n", i + 1, n, j.cells[i]);
      return;
    }
    const std::string log = log_of(i);
    {
      std::ofstream(log, std::ios::app)
          << "== cell " << j.cells[i] << ", started " << iso_time_now() << " ==\n";
    }
    std::vector<std::string> argv = j.command;
    argv.push_back("--cells");
    argv.push_back(exact_pattern(j.cells[i]));
    const pid_t pid = spawn_process(argv, log);
    running[pid] = {i, active_seconds()};
    fmt::print("[{}/{}] {}: started ({} running)\n", i + 1, n, j.cells[i], running.size());
    std::fflush(stdout);
  };
  auto finish = [&](const Running& r, int status) {
    ++ended;
    const std::string& name = j.cells[r.index];
    const double s = active_seconds() - r.t0;
    const CellState st = cell_state(j.out, name);
    const std::string head = fmt::format("[{}/{}] {}", r.index + 1, n, name);
    if (WIFEXITED(status) && WEXITSTATUS(status) == kRequeueExitCode) {
      stopped = true;
      fmt::print("{}: stopped after {:.0f} s, checkpointed; --resume goes on\n", head, s);
    } else if (st.status == CellStatus::running) {
      ++outcome.failed;  // not done by this run
      fmt::print("{}: running in another process, left to it\n", head);
    } else if (st.status == CellStatus::done) {
      ++outcome.done;
      std::string what = "done";
      try {
        std::ifstream f(fs::path(j.out) / "cells" / name / "metrics.json");
        const auto m = nlohmann::json::parse(f);
        what = fmt::format("position MAE {:.2f} µm, orientation MAE {:.3f}°",
                           m.at("metrics").at("position").at("mae").at("mean").get<double>(),
                           m.at("metrics").at("orientation").at("mae").at("mean").get<double>());
      } catch (const std::exception&) {
      }
      fmt::print("{}: {} ({:.0f} s{})\n", head, what, s, st.cached ? ", from the cell cache" : "");
    } else {
      ++outcome.failed;
      const std::string why =
          st.status == CellStatus::failed
              ? st.reason
              : fmt::format("{}: {}", how_it_ended(status), last_line(log_of(r.index)));
      fmt::print("{}: FAILED after {:.0f} s: {} (log: {})\n", head, s, why, log_of(r.index));
    }
    std::fflush(stdout);
    after_each(name);
  };
  while (next < n || !running.empty()) {
    if (!stopping && preemption_requested()) {
      stopping = true;
      for (const auto& [pid, r] : running) ::kill(pid, SIGUSR1);
      fmt::print("stop requested: {} running cells checkpoint, {} not started\n", running.size(),
                 n - next);
      std::fflush(stdout);
    }
    while (!stopping && next < n && running.size() < static_cast<size_t>(j.jobs)) start(next++);
    if (running.empty()) break;
    int status = 0;
    const pid_t pid = ::waitpid(-1, &status, WNOHANG);
    if (pid > 0) {
      auto it = running.find(pid);
      if (it == running.end()) continue;  // not one of ours
      const Running r = it->second;
      running.erase(it);
      finish(r, status);
      continue;
    }
    if (pid < 0 && errno != EINTR) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    const bool due =
        tty ? Clock::now() - last_progress >= std::chrono::seconds(60) : log_line_due();
    if (due) {
      last_progress = Clock::now();
      std::string line;
      for (const auto& [pid_, r] : running) {
        const auto p = read_cell_progress((fs::path(j.out) / "cells" / j.cells[r.index]).string());
        line +=
            fmt::format("{}{}{}", line.empty() ? "" : ", ", j.cells[r.index],
                        p.epochs() ? fmt::format(" (network {}, epoch {} done)", p.network, p.epoch)
                                   : std::string());
      }
      fmt::print("    {} of {} cells ended; running: {}\n", ended, n, line);
      std::fflush(stdout);
    }
  }
  if (stopping || stopped)
    throw Preempted(fmt::format("stopped by signal {} with {} of {} cells ended",
                                preemption_signal(), ended, n));
  return outcome;
}

}  // namespace octb
