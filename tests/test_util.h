// Helpers for tests that run the octbench binary or need scratch files.
#pragma once
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "octbench/dataset.h"
#include "octbench/subprocess.h"

namespace octb_test {

using CommandResult = octb::CommandResult;

/// Runs a shell command line, capturing stdout+stderr.
inline CommandResult run(const std::string& cmd) { return octb::run_command(cmd); }

/// octbench with arguments (the OCTBENCH_PLUGIN_PATH of the environment is cleared).
inline CommandResult octbench(const std::string& args) {
  return run(std::string("env -u OCTBENCH_PLUGIN_PATH ") + OCTB_BINARY + " " + args);
}

/// The rows of a CSV text after its header line, split at commas (no quoting).
inline std::vector<std::vector<std::string>> csv_rows(const std::string& text) {
  std::istringstream lines(text);
  std::string line;
  std::getline(lines, line);
  std::vector<std::vector<std::string>> rows;
  while (std::getline(lines, line)) {
    std::istringstream cells(line);
    rows.emplace_back();
    for (std::string x; std::getline(cells, x, ',');) rows.back().push_back(x);
  }
  return rows;
}

/// A fresh scratch directory under the build tree, removed first if present.
inline std::filesystem::path scratch_dir(const std::string& name) {
  auto d = std::filesystem::path(OCTB_TEST_BUILD_DIR) / "test-scratch" / name;
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

/// The head of a small suite: `name`, any top-level keys in `top` (whole
/// lines), one training epoch, and dataset "b" of 30 simulated marker-B
/// volumes (split 20/5/5, 32^3, simulator seed `seed`); callers add cells.
inline std::string tiny_suite_head(const std::string& name, const std::string& top = "",
                                   int seed = 4) {
  return "name = \"" + name + "\"\n" + top + "[training]\nepochs = 1\n[datasets.b]\n" +
         "simulate = { marker = \"B\", count = 30, split = [20, 5, 5], size = 32, seed = " +
         std::to_string(seed) + " }\n";
}

/// A small simulated marker-B dataset (32^3 stored), made once and reused by
/// every test process that asks for the same name.
inline std::string small_dataset(const std::string& name, int count, const std::string& split,
                                 int seed = 1) {
  auto dir = std::filesystem::path(OCTB_TEST_BUILD_DIR) /
             ("test-data-schema" + std::to_string(octb::kDatasetSchemaVersion));
  std::filesystem::create_directories(dir);
  auto path = dir / (name + ".h5");
  if (!std::filesystem::exists(path))
    run(std::string(OCTB_BINARY) + " --threads 2 simulate --marker B --size 32x32x32 --count " +
        std::to_string(count) + " --split " + split + " --seed " + std::to_string(seed) +
        " --out " + path.string());
  return path.string();
}

inline std::string read_file(const std::filesystem::path& p) {
  FILE* f = fopen(p.c_str(), "rb");
  if (!f) return "";
  std::string s;
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof buf, f)) > 0) s.append(buf, n);
  fclose(f);
  return s;
}

/// Starts `octbench ARGS` (output discarded) in a process group of its own,
/// waits until `file` exists (at most `seconds`), then kills the group with
/// SIGKILL and reaps it: a run stopped as a crash or the OOM killer stops it.
inline void kill_when_exists(const std::string& args, const std::filesystem::path& file,
                             int seconds = 60) {
  const pid_t pid = fork();
  if (pid == 0) {
    setpgid(0, 0);
    execl("/bin/sh", "sh", "-c",
          ("exec env -u OCTBENCH_PLUGIN_PATH " + std::string(OCTB_BINARY) + " " + args +
           " > /dev/null 2>&1")
              .c_str(),
          nullptr);
    _exit(127);
  }
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(seconds);
  while (!std::filesystem::exists(file) && std::chrono::steady_clock::now() < until)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  kill(-pid, SIGKILL);
  kill(pid, SIGKILL);
  int status = 0;
  waitpid(pid, &status, 0);
}

inline std::string shared_dir() { return std::string(OCTB_TEST_SOURCE_DIR) + "/../shared"; }

}  // namespace octb_test
