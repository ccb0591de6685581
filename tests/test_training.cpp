#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <thread>

#include "octbench/dataset.h"
#include "octbench/evaluation.h"
#include "octbench/trainer.h"
#include "octbench/training_settings.h"
#include "test_util.h"

namespace fs = std::filesystem;
using octb_test::octbench;

static const char* kSmallNet =
    " --representation vol --repr-param size=32 --architecture inception --arch-param width=0.25";

static nlohmann::json metrics_of(const fs::path& dir) {
  return nlohmann::json::parse(octb_test::read_file(dir / "metrics.json"));
}

TEST_CASE("the training settings are declared once: defaults, JSON, suite keys and flags",
          "[training][params]") {
  const octb::TrainOptions o;
  std::set<std::string> names, flags;
  for (const auto& s : octb::training_settings()) {
    INFO(s.spec.name);
    CHECK(names.insert(s.spec.name).second);
    if (!s.flag.empty()) CHECK(flags.insert(s.flag).second);
    // the declared default is TrainOptions' own
    CHECK(s.get(o) == nlohmann::json::parse(octb::to_json(s.spec).at("default").dump()));
    CHECK(octb::check_training_value(s, s.spec.default_value, "x").empty());
  }
  CHECK(octb::find_training_setting("epochs")->json == "max_epochs");
  CHECK(octb::find_training_setting("nope") == nullptr);
  // the JSON is the cell cache's input: the keys of every cached cell, unchanged
  CHECK(o.to_json() == nlohmann::json::parse(R"({"adam_eps": 1e-08, "batch": 15, "beta1": 0.9,
      "beta2": 0.999, "device": "cpu", "ema": false, "ema_decay": 0.99, "lr": 0.0001,
      "lr_factor": 0.2, "max_drops": 3, "max_epochs": 1000, "patience": 10, "seed": 1,
      "time_budget_s": 0.0})"));
  octb::TrainOptions c;
  octb::find_training_setting("schedule")->set(c, octb::ParamValue(std::string("cosine")));
  octb::find_training_setting("epochs")->set(c, octb::ParamValue(int64_t{18}));
  octb::find_training_setting("precision")->set(c, octb::ParamValue(std::string("bf16")));
  const auto j = c.to_json();
  CHECK(j.at("max_epochs") == 18);
  CHECK(j.at("schedule") == "cosine");
  CHECK(j.at("warmup_epochs") == 1.0);
  CHECK(j.at("final_lr_factor") == 0.01);
  CHECK(j.at("precision") == "bf16");
  CHECK_FALSE(j.contains("augment_gain"));
  // the same checks a suite's [training] and train's flags get
  const auto& lr = *octb::find_training_setting("lr");
  CHECK(octb::check_training_value(lr, octb::ParamValue(-1.0), "'training.lr'") ==
        "'training.lr' = -1 is out of range [1e-12, 1000]");
  CHECK(octb::check_training_value(*octb::find_training_setting("epochs"), octb::ParamValue(2.5),
                                   "--epochs") == "--epochs = 2.5 must be a whole number");
  CHECK(octb::check_training_value(*octb::find_training_setting("schedule"),
                                   octb::ParamValue(std::string("step")), "--schedule") ==
        "--schedule must be \"plateau\" or \"cosine\", not \"step\"");
  CHECK(octb::check_training_value(*octb::find_training_setting("ema"),
                                   octb::ParamValue(int64_t{1}),
                                   "'training.ema'") == "'training.ema' must be true or false");
  CHECK_FALSE(octb::find_training_setting("beta1")->settable);
  // train's flags come from the declarations, and refuse as a suite does (exit 2)
  auto data = octb_test::small_dataset("settings-flags", 20, "12,4,4", 2);
  auto bad = octb_test::octbench("train --dataset " + data + " --out " +
                                 octb_test::scratch_dir("settings-flags-out").string() +
                                 "/run --lr=-1 --epochs 1");
  CHECK(bad.rc == 2);
  CHECK_THAT(bad.output, Catch::Contains("--lr = -1 is out of range [1e-12, 1000]"));
  auto help = octb_test::octbench("train --help");
  CHECK_THAT(help.output, Catch::Contains("--augment-noise") && Catch::Contains("(default 0.01)"));
  auto list = octb_test::octbench("list training");
  CHECK(list.rc == 0);
  CHECK_THAT(list.output, Catch::Contains("warmup_epochs") && Catch::Contains("(train --epochs)"));
}

TEST_CASE("the default thread count (--threads 0) is every core the machine reports",
          "[training][heavy]") {
  auto data = octb_test::small_dataset("learn", 160, "128,16,16");
  for (const char* t : {"", "--threads 1 "}) {
    auto d = octb_test::scratch_dir(std::string("train-threads") + (*t ? "-1" : "-default"));
    auto r = octbench(std::string(t) + "train --dataset " + data + kSmallNet +
                      " --split 3d --epochs 1 --seed 1 --out " + d.string());
    INFO(r.output);
    REQUIRE(r.rc == 0);
    const int want = *t ? 1 : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
    REQUIRE(metrics_of(d)["provenance"]["threads"].get<int>() == want);
    // OpenBLAS's own pool follows (0: a LibTorch without OpenBLAS)
    const int blas = metrics_of(d)["provenance"]["blas_threads"].get<int>();
    if (blas != 0) CHECK(blas == want);
  }
}

TEST_CASE("a small training run learns: test MAE well below predicting the training mean",
          "[training][heavy]") {
  auto data = octb_test::small_dataset("learn", 160, "128,16,16");
  auto d = octb_test::scratch_dir("train-learns");
  auto r = octbench(std::string("--threads 2 train --dataset ") + data + kSmallNet +
                    " --split 3d --epochs 10 --lr 1e-3 --seed 1 --out " + d.string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  auto m = metrics_of(d);
  REQUIRE(m.at("status") == "ok");
  // Baseline: predict the training mean for every test volume.
  auto ds = octb::Dataset::open(data);
  Eigen::MatrixXd train(ds->split("train").size(), 6), test(ds->split("test").size(), 6);
  for (size_t i = 0; i < ds->split("train").size(); ++i)
    train.row(i) = ds->poses().row(ds->split("train")[i]);
  for (size_t i = 0; i < ds->split("test").size(); ++i)
    test.row(i) = ds->poses().row(ds->split("test")[i]);
  Eigen::MatrixXd mean_pred = test;
  mean_pred.rowwise() = train.colwise().mean();
  auto base = octb::evaluate_poses(mean_pred, test, octb::label_maxima(ds->poses()));
  const double mae = m["metrics"]["position"]["mae"]["mean"],
               base_mae = base["position"]["mae"]["mean"];
  INFO("position MAE " << mae << " µm vs training-mean baseline " << base_mae << " µm");
  CHECK(mae < 0.6 * base_mae);
  // Curves and model were written.
  CHECK(fs::exists(d / "curves.svg"));
  CHECK(octb_test::read_file(d / "curves.csv")
            .rfind("network,epoch,train_loss,val_loss,lr,seconds,rss_mib\n", 0) == 0);
  CHECK(fs::exists(d / "model" / "method.json"));
  CHECK(m["provenance"].contains("git_sha"));
  // Resident memory is reported per epoch and does not grow across epochs.
  REQUIRE(m["summary"]["peak_rss_mib"].get<double>() > 10);
  {
    std::vector<double> rss;  // network 0, epochs 2.. (epoch 1 includes allocator warm-up)
    for (const auto& f : octb_test::csv_rows(octb_test::read_file(d / "curves.csv")))
      if (f.size() == 7 && f[0] == "0" && f[1] != "1") rss.push_back(std::stod(f[6]));
    REQUIRE(rss.size() >= 5);
    const double growth = *std::max_element(rss.begin(), rss.end()) - rss.front();
    INFO("resident memory at epoch 2: " << rss.front() << " MiB, growth after it " << growth
                                        << " MiB");
    CHECK(rss.front() > 10);
    CHECK(growth < 16 + 0.05 * rss.front());
  }

  SECTION("evaluate re-computes the same test metrics from the saved model") {
    auto e = octbench("evaluate --model " + d.string() + " --dataset " + data + " --out " +
                      (d / "eval.json").string());
    REQUIRE(e.rc == 0);
    auto ej = nlohmann::json::parse(octb_test::read_file(d / "eval.json"));
    CHECK(ej["metrics"]["position"]["mae"]["mean"].get<double>() == Approx(mae).epsilon(1e-6));
  }
  SECTION("an existing run is not overwritten without --resume") {
    auto again = octbench(std::string("train --dataset ") + data + kSmallNet +
                          " --epochs 1 --out " + d.string());
    CHECK(again.rc == 2);
    CHECK_THAT(again.output, Catch::Contains("already holds a run: add --resume"));
  }
}

// Polls `done` every 20 ms for up to `seconds`; whether it became true.
static bool wait_for(const std::function<bool()>& done, double seconds = 24) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (!done()) {
    if (std::chrono::steady_clock::now() >= end) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return true;
}

// Starts `octbench ARGS` in the background with its output to `log` (in folder
// `cwd` when one is given); its pid.
static pid_t start_octbench(const std::string& args, const std::string& log,
                            const fs::path& cwd = {}) {
  const pid_t pid = fork();
  if (pid == 0) {
    if (!cwd.empty() && chdir(cwd.c_str()) != 0) _exit(126);
    execl("/bin/sh", "sh", "-c",
          ("exec " + std::string(OCTB_BINARY) + " " + args + " > " + log + " 2>&1").c_str(),
          nullptr);
    _exit(127);
  }
  return pid;
}

// Starts `octbench ARGS OUT`, sends SIGTERM once its first checkpoint exists
// (inside an epoch: the checkpoint is written at a step), checks that it
// exits 75 with the resume message, then resumes it to the end.
static void stop_and_resume(const std::string& args, const fs::path& stopped) {
  const fs::path log = stopped.string() + ".log";
  const pid_t pid = start_octbench(args + stopped.string(), log.string());
  wait_for([&] { return fs::exists(stopped / "checkpoint-0.pt"); });
  kill(pid, SIGTERM);
  int status = 0;
  waitpid(pid, &status, 0);
  std::ifstream f(log);
  const std::string out((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  INFO(out);
  REQUIRE(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 75);
  CHECK_THAT(out, Catch::Contains("resumes here") && Catch::Contains("exiting with 75"));
  CHECK_FALSE(fs::exists(stopped / "metrics.json"));

  auto resumed = octbench(args + stopped.string() + " --resume");
  INFO(resumed.output);
  REQUIRE(resumed.rc == 0);
}

TEST_CASE("a run killed with SIGKILL resumes to the same metrics as an uninterrupted run",
          "[training]") {
  auto data = octb_test::small_dataset("resume", 72, "48,12,12", 2);
  const std::string args = std::string("--threads 1 train --dataset ") + data + kSmallNet +
                           " --split 3d --epochs 4 --lr 1e-3 --seed 3 --out ";
  auto full = octb_test::scratch_dir("resume-full");
  auto r = octbench(args + full.string());
  REQUIRE(r.rc == 0);

  auto killed = octb_test::scratch_dir("resume-killed");
  // Kill it once the second network has started (checkpoint-1.pt exists).
  octb_test::kill_when_exists(args + killed.string(), killed / "checkpoint-1.pt");
  REQUIRE(fs::exists(killed / "checkpoint-0.pt"));
  CHECK_FALSE(fs::exists(killed / "metrics.json"));

  auto resumed = octbench(args + killed.string() + " --resume");
  INFO(resumed.output);
  REQUIRE(resumed.rc == 0);
  auto a = metrics_of(full)["metrics"], b = metrics_of(killed)["metrics"];
  CHECK(a.dump() == b.dump());

  SECTION("a checkpoint from another configuration is refused") {
    auto other = octb_test::scratch_dir("resume-other");
    fs::copy_file(killed / "checkpoint-0.pt", other / "checkpoint-0.pt");
    auto x = octbench(std::string("--threads 1 train --dataset ") + data + kSmallNet +
                      " --split 3d --epochs 4 --lr 2e-3 --seed 3 --resume --out " + other.string());
    CHECK(x.rc == 2);
    CHECK_THAT(x.output, Catch::Contains("was written by a different configuration"));
  }
}

TEST_CASE(
    "SIGTERM (SLURM's preemption) checkpoints at a step, exits 75, and resumes to the same "
    "metrics",
    "[training]") {
  auto data = octb_test::small_dataset("resume", 72, "48,12,12", 2);
  const std::string args = std::string("--threads 1 train --dataset ") + data + kSmallNet +
                           " --split 3d --epochs 6 --lr 1e-3 --seed 3 --batch 4 --out ";
  auto full = octb_test::scratch_dir("preempt-full");
  REQUIRE(octbench(args + full.string()).rc == 0);

  auto stopped = octb_test::scratch_dir("preempt-stopped");
  stop_and_resume(args, stopped);
  CHECK(metrics_of(full)["metrics"].dump() == metrics_of(stopped)["metrics"].dump());
}

// The bits of SIGTERM and SIGUSR1 in a /proc/PID/task/TID/status mask line.
static bool blocks_preemption_signals(const fs::path& status_file) {
  std::ifstream f(status_file);
  for (std::string line; std::getline(f, line);)
    if (line.rfind("SigBlk:", 0) == 0) {
      const unsigned long long m = std::stoull(line.substr(7), nullptr, 16);
      const unsigned long long both = (1ULL << (SIGTERM - 1)) | (1ULL << (SIGUSR1 - 1));
      return (m & both) == both;
    }
  return false;
}

TEST_CASE(
    "SIGTERM and SIGUSR1 go to a thread of their own, never to a training thread, a command that "
    "does not checkpoint still ends by SIGTERM",
    "[training]") {
  // Signals that interrupted a training step corrupted the heap in 3 of 42 tries
  // (LibTorch 1.13, oneDNN; scripts/signal-stress.sh): the threads that compute block both.
  auto data = octb_test::small_dataset("resume", 72, "48,12,12", 2);
  auto d = octb_test::scratch_dir("signal-thread");
  pid_t pid = start_octbench("--threads 2 train --dataset " + data + kSmallNet +
                                 " --split 3d --epochs 20 --batch 4 --out " + d.string(),
                             d.string() + ".log");
  wait_for([&] { return fs::exists(d / "checkpoint-0.pt"); });
  const fs::path tasks = fs::path("/proc") / std::to_string(pid) / "task";
  int threads = 0, blocking = 0;
  for (const auto& t : fs::directory_iterator(tasks)) {
    ++threads;
    if (blocks_preemption_signals(t.path() / "status")) ++blocking;
  }
  CHECK(blocks_preemption_signals(tasks / std::to_string(pid) / "status"));  // the main thread
  CHECK(threads >= 2);  // the main thread and the watcher at least
  // every thread but the watcher (whose mask sigwait opens while it waits)
  CHECK(blocking >= threads - 1);
  kill(pid, SIGUSR1);
  int status = 0;
  waitpid(pid, &status, 0);
  REQUIRE(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 75);

  // `simulate` does not checkpoint: SIGTERM ends it as it ends any program, and the
  // dataset it was writing is not left behind
  const fs::path out = d / "big.h5";
  pid = start_octbench(
      "--threads 1 simulate --marker B --size 64x64x64 --count 100000 --split 99998,1,1 --out " +
          out.string(),
      "/dev/null");
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  kill(pid, SIGTERM);
  status = 0;
  waitpid(pid, &status, 0);
  REQUIRE(WIFSIGNALED(status));
  CHECK(WTERMSIG(status) == SIGTERM);
  CHECK_FALSE(fs::exists(out));
}

TEST_CASE(
    "SIGTERM while `octbench run` writes a suite's dataset exits 75 and leaves no partial "
    "dataset, one a killed writer left is removed by the next",
    "[training]") {
  // The datasets are written before the first cell trains; a job preempted then
  // used to go on simulating until the job system killed it.
  auto d = octb_test::scratch_dir("signal-simulating");
  std::ofstream(d / "s.toml") << "name = \"sim\"\n[datasets.b]\nsimulate = { marker = \"B\", "
                                 "count = 100000, split = [99998, 1, 1], size = 32 }\n"
                                 "[[cells]]\ndataset = \"b\"\n";
  const fs::path log = d / "run.log";
  const auto output = [&] {
    std::ifstream f(log);
    return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  };
  // the files in the dataset cache whose names `keep`
  const auto cache_files = [&](const std::function<bool(const std::string&)>& keep) {
    int n = 0;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(d / "results" / "cache", ec))
      if (keep(e.path().filename().string())) ++n;
    return n;
  };
  // those `run` writes before renaming them
  const auto partial_files = [&] {
    return cache_files(
        [](const std::string& f) { return f.find(".partial-") != std::string::npos; });
  };
  // `run` until it is simulating, then `signal`; its wait status
  const auto run_and_signal = [&](int signal) {
    fs::remove(log);
    const pid_t pid = start_octbench("--threads 1 run s.toml --out out", log.string(), d);
    wait_for([&] { return output().find("simulating dataset") != std::string::npos; }, 30);
    wait_for([&] { return partial_files() > 0; }, 30);  // the writer has its file
    kill(pid, signal);
    int status = 0;
    waitpid(pid, &status, 0);
    return status;
  };
  const auto files_left = [&] {  // the lock file stays, empty
    return cache_files([](const std::string& f) { return fs::path(f).extension() != ".lock"; });
  };
  // SIGKILL leaves the partial file behind; the next writer of the dataset removes it
  int status = run_and_signal(SIGKILL);
  REQUIRE(WIFSIGNALED(status));
  CHECK(files_left() == 1);

  status = run_and_signal(SIGTERM);
  const std::string out = output();
  INFO(out);
  REQUIRE(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 75);
  CHECK_THAT(out, Catch::Contains("stopped by signal 15 while writing dataset") &&
                      Catch::Contains("of 100000 volumes written); the partial file is removed "
                                      "and --resume writes it again"));
  CHECK(files_left() == 0);
}

TEST_CASE(
    "a crash in `octbench train` names the run, records it in metrics.json, and --resume "
    "goes on",
    "[training]") {
  auto data = octb_test::small_dataset("resume", 72, "48,12,12", 2);
  auto d = octb_test::scratch_dir("train-crash");
  const std::string args = std::string("--threads 1 train --dataset ") + data + kSmallNet +
                           " --split 3d --epochs 1 --out " + d.string();
  auto r = octb_test::run("OCTBENCH_INJECT_CRASH=train " + std::string(OCTB_BINARY) + " " + args);
  INFO(r.output);
  CHECK(r.rc == 139);
  CHECK_THAT(r.output, Catch::Contains("crashed with signal 11 (SIGSEGV, invalid memory access) "
                                       "in the training run " +
                                       d.string()) &&
                           Catch::Contains("with --resume goes on from its last checkpoint") &&
                           Catch::Contains("backtrace"));
  const auto m = metrics_of(d);
  CHECK(m["status"] == "failed");
  CHECK_THAT(m["error"].get<std::string>(), Catch::StartsWith("crashed with signal 11 (SIGSEGV"));
  auto resumed = octbench(args + " --resume");
  INFO(resumed.output);
  CHECK(resumed.rc == 0);
  CHECK(metrics_of(d)["status"] == "ok");
}

TEST_CASE("bf16 training runs under CPU autocast and is recorded", "[training][heavy]") {
  auto data = octb_test::small_dataset("resume", 72, "48,12,12", 2);
  auto d = octb_test::scratch_dir("train-bf16");
  auto r = octbench(std::string("--threads 2 train --dataset ") + data + kSmallNet +
                    " --epochs 3 --lr 1e-3 --precision bf16 --out " + d.string());
  INFO(r.output);
  if (!octb::cpu_has_bf16_convolutions()) {  // refused up front, with the fix
    CHECK(r.rc != 0);
    CHECK_THAT(r.output, Catch::Contains("use fp32"));
    return;
  }
  REQUIRE(r.rc == 0);
  auto m = metrics_of(d);
  REQUIRE(m["status"] == "ok");
  CHECK(m["training"]["precision"] == "bf16");
  CHECK(std::isfinite(m["metrics"]["position"]["mae"]["mean"].get<double>()));
  // the default leaves the recorded settings (and config hashes) as before
  auto d32 = octb_test::scratch_dir("train-fp32");
  REQUIRE(octbench(std::string("--threads 2 train --dataset ") + data + kSmallNet +
                   " --epochs 1 --out " + d32.string())
              .rc == 0);
  CHECK_FALSE(metrics_of(d32)["training"].contains("precision"));
  auto bad = octbench(std::string("train --dataset ") + data + kSmallNet +
                      " --precision fp8 --out " + (d / "x").string());
  CHECK(bad.rc != 0);
  CHECK_THAT(bad.output, Catch::Contains("fp8"));
}

TEST_CASE("a non-finite loss stops the run with the error recorded", "[training]") {
  auto data = octb_test::small_dataset("resume", 72, "48,12,12", 2);
  auto d = octb_test::scratch_dir("train-diverges");
  auto r = octbench(std::string("--threads 2 train --dataset ") + data + kSmallNet +
                    " --epochs 3 --lr 1000 --out " + d.string());
  CHECK(r.rc == 3);
  CHECK_THAT(r.output, Catch::Contains("non-finite"));
  auto m = metrics_of(d);
  CHECK(m["status"] == "failed");
  CHECK_THAT(m["error"].get<std::string>(), Catch::Contains("non-finite"));
}

TEST_CASE("train names the problem with bad arguments", "[training]") {
  auto data = octb_test::small_dataset("resume", 72, "48,12,12", 2);
  auto d = octb_test::scratch_dir("train-bad");
  auto r = octbench("train --dataset " + data + " --architecture inceptoin --out " + d.string());
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("unknown architecture 'inceptoin' (registered: inception"));
  r = octbench("train --dataset " + data + " --arch-param widht=2 --out " + (d / "b").string());
  CHECK_THAT(r.output, Catch::Contains("unknown parameter 'widht'"));
  r = octbench("train --dataset " + data + " --time-budget 3x --out " + (d / "c").string());
  CHECK_THAT(r.output, Catch::Contains("unit must be s, m or h"));
}

TEST_CASE(
    "train --param sets a component's parameters, method.json holds the resolved tree, and a "
    "version-1 method.json still loads",
    "[training]") {
  auto data = octb_test::small_dataset("resume", 72, "48,12,12", 2);
  auto d = octb_test::scratch_dir("train-param-tree");
  auto r = octbench("--threads 2 train --dataset " + data +
                    " --param architecture=inception --param architecture.width=0.25"
                    " --param architecture.link=concat --param split=6d --epochs 1 --out " +
                    (d / "a").string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  CHECK_THAT(r.output, Catch::Contains("inception/vol/6d on "));
  auto mj = nlohmann::json::parse(octb_test::read_file(d / "a" / "model" / "method.json"));
  CHECK(mj["schema_version"] == 2);
  CHECK(mj["method"] == "cnn");
  CHECK(mj["params"]["architecture"]["name"] == "inception");
  CHECK(mj["params"]["architecture"]["params"]["link"] == "concat");
  CHECK(mj["params"]["architecture"]["params"]["width"] == 0.25);
  // the representation's size is the dataset's lateral size, as suites do
  CHECK(mj["params"]["representation"]["params"]["size"] == 32);
  CHECK(mj["params"]["split"] == "6d");
  auto before = octbench("evaluate --model " + (d / "a").string() + " --dataset " + data);
  REQUIRE(before.rc == 0);

  // the same model folder as version 1 wrote it: parameters flat, components as NAME + NAME_params
  nlohmann::json v1 = mj;
  v1.erase("params");
  v1["schema_version"] = 1;
  v1["architecture"] = "inception";
  v1["architecture_params"] = mj["params"]["architecture"]["params"];
  v1["representation"] = "vol";
  v1["representation_params"] = mj["params"]["representation"]["params"];
  v1["split"] = "6d";
  std::ofstream(d / "a" / "model" / "method.json") << v1.dump(2);
  auto after = octbench("evaluate --model " + (d / "a").string() + " --dataset " + data);
  INFO(after.output);
  REQUIRE(after.rc == 0);
  CHECK(after.output == before.output);

  // shorthand flags name the parameters they set; a method without them refuses them
  r = octbench("train --dataset " + data + " --method zhang_woern --architecture inception --out " +
               (d / "z").string());
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("--architecture does not apply to method 'zhang_woern'"));
  r = octbench("train --dataset " + data + " --param architecture.lnk=concat --out " +
               (d / "b").string());
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("architecture 'inception': unknown parameter 'lnk'"));
  CHECK_FALSE(fs::exists(d / "b"));
}

TEST_CASE("the cosine schedule warms up, decays to its final learning rate and is recorded",
          "[training]") {
  octb::TrainOptions o;
  o.schedule = "cosine";
  o.lr = 1e-3;
  o.max_epochs = 10;
  o.warmup_epochs = 2;
  o.final_lr_factor = 0.01;
  CHECK(o.cosine_lr(1) == Approx(0.5e-3));                      // half-way through the warm-up
  CHECK(o.cosine_lr(2) == Approx(1e-3));                        // the peak
  CHECK(o.cosine_lr(6) == Approx(1e-5 + (1e-3 - 1e-5) * 0.5));  // half-way through the decay
  CHECK(o.cosine_lr(10) == Approx(1e-5));
  CHECK(o.cosine_lr(0) > 0);
  CHECK(o.to_json()["schedule"] == "cosine");
  CHECK_FALSE(octb::TrainOptions().to_json().contains("schedule"));  // old config hashes hold

  auto data = octb_test::small_dataset("resume", 72, "48,12,12", 2);
  auto d = octb_test::scratch_dir("train-cosine");
  auto r = octbench(std::string("--threads 2 train --dataset ") + data + kSmallNet +
                    " --split 3d --epochs 4 --lr 1e-3 --schedule cosine --warmup-epochs 1"
                    " --final-lr-factor 0.1 --out " +
                    d.string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  auto m = metrics_of(d);
  CHECK(m["training"]["schedule"] == "cosine");
  CHECK(m["training"]["final_lr_factor"] == 0.1);
  // it trains every epoch it was given, whatever the validation does
  for (const auto& n : m["summary"]["networks"]) CHECK(n["epochs"] == 4);
  // the last batch's learning rate, per network and epoch: warm-up, then decreasing
  std::ifstream csv(d / "curves.csv");
  std::string line;
  std::getline(csv, line);
  std::map<int, std::vector<double>> lr;
  while (std::getline(csv, line)) {
    std::vector<std::string> f;
    std::stringstream ls(line);
    for (std::string x; std::getline(ls, x, ',');) f.push_back(x);
    lr[std::stoi(f[0])].push_back(std::stod(f[4]));
  }
  REQUIRE(lr.size() == 2);
  for (const auto& [net, v] : lr) {
    REQUIRE(v.size() == 4);
    CHECK(v[0] > 0.5e-3);  // the last batch of the warm-up epoch is past half the peak
    CHECK(v[1] < v[0]);
    CHECK(v[2] < v[1]);
    CHECK(v[3] < v[2]);
    CHECK(v[3] > 1e-4 * 0.99);  // never below lr x final_lr_factor
  }
  auto bad = octbench(std::string("train --dataset ") + data + kSmallNet +
                      " --schedule cosine --out " + (d / "x").string());
  CHECK(bad.rc == 2);
  CHECK_THAT(bad.output, Catch::Contains("give --epochs N"));
}

TEST_CASE("evaluate: the trained label maxima by default, and several models as an ensemble",
          "[training]") {
  auto data = octb_test::small_dataset("ensemble", 60, "40,10,10");
  auto d = octb_test::scratch_dir("evaluate-ensemble");
  const std::string lm = "1,1,0.6,6,6,8";
  for (const char* seed : {"1", "2"}) {
    auto r = octbench(std::string("--threads 2 train --dataset ") + data + kSmallNet +
                      " --split 6d --epochs 2 --lr 1e-3 --label-max " + lm + " --seed " + seed +
                      " --out " + (d / seed).string());
    INFO(r.output);
    REQUIRE(r.rc == 0);
  }
  // one model: the label maxima it was trained with, so its nMSE is metrics.json's
  auto e = octbench("evaluate --model " + (d / "1").string() + " --dataset " + data + " --out " +
                    (d / "e1.json").string());
  INFO(e.output);
  REQUIRE(e.rc == 0);
  CHECK_THAT(e.output, Catch::Contains("label maxima (" + (d / "1").string() + "/metrics.json)"));
  const double trained = metrics_of(d / "1")["metrics"]["nmse"];
  const auto e1 = nlohmann::json::parse(octb_test::read_file(d / "e1.json"));
  CHECK(e1["metrics"]["nmse"].get<double>() == Approx(trained).epsilon(1e-9));
  CHECK(e1["dataset"]["split"]["test"] == 10);

  // two models: the poses of both predictions.csv averaged, then scored
  e = octbench("evaluate --model " + (d / "1").string() + " --model " + (d / "2").string() +
               " --dataset " + data + " --out " + (d / "e12.json").string() + " --predictions " +
               (d / "p12.csv").string());
  INFO(e.output);
  REQUIRE(e.rc == 0);
  CHECK_THAT(e.output, Catch::Contains("ensemble of 2 models"));
  auto p1 = octb_test::csv_rows(octb_test::read_file(d / "1" / "predictions.csv"));
  auto p2 = octb_test::csv_rows(octb_test::read_file(d / "2" / "predictions.csv"));
  REQUIRE(p1.size() == 10);  // csv_rows skips the header
  REQUIRE(p2.size() == 10);
  Eigen::MatrixXd mean(10, 6), truth(10, 6);
  for (int i = 0; i < 10; ++i)
    for (int k = 0; k < 6; ++k) {
      REQUIRE(p1[i][0] == p2[i][0]);
      truth(i, k) = std::stod(p1[i][1 + k]);
      mean(i, k) = 0.5 * (std::stod(p1[i][7 + k]) + std::stod(p2[i][7 + k]));
    }
  Eigen::VectorXd max(6);
  max << 1, 1, 0.6, 6, 6, 8;
  const double want = octb::evaluate_poses(mean, truth, max)["nmse"];
  const auto e12 = nlohmann::json::parse(octb_test::read_file(d / "e12.json"));
  // predictions.csv keeps 6 decimals, so the two agree to rounding
  CHECK(e12["metrics"]["nmse"].get<double>() == Approx(want).epsilon(1e-4));
  CHECK(e12["ensemble"]["models"].size() == 2);
  CHECK(e12["per_volume"]["volumes"] == 10);
  auto rows = octb_test::csv_rows(octb_test::read_file(d / "p12.csv"));
  REQUIRE(rows.size() == 10);
  CHECK(std::stod(rows[0][7]) == Approx(mean(0, 0)).margin(2e-6));
  // the frozen paths, each compared with eager volume by volume: fp32 to rounding,
  // bf16 (where the CPU has it) by a small, non-zero amount
  e = octbench("evaluate --model " + (d / "1").string() + " --dataset " + data +
               " --inference frozen --out " + (d / "ef.json").string());
  INFO(e.output);
  REQUIRE(e.rc == 0);
  CHECK_THAT(e.output, Catch::Contains("inference frozen against eager, per volume"));
  auto ef = nlohmann::json::parse(octb_test::read_file(d / "ef.json"));
  CHECK(ef["inference"] == "frozen");
  CHECK(ef["inference_difference"]["position_um"]["max"].get<double>() < 0.05);
  for (const char* g : {"position_um", "largest_angle_deg"}) {
    const auto& q = ef["inference_difference"][g];
    CHECK(q["median"].get<double>() <= q["p90"].get<double>());
    CHECK(q["p90"].get<double>() <= q["max"].get<double>());
  }
  CHECK(ef["metrics"]["nmse"].get<double>() == Approx(trained).epsilon(1e-4));
  if (octb::cpu_has_bf16_convolutions()) {
    e = octbench("evaluate --model " + (d / "1").string() + " --dataset " + data +
                 " --inference frozen-bf16 --out " + (d / "eb.json").string());
    INFO(e.output);
    REQUIRE(e.rc == 0);
    auto eb = nlohmann::json::parse(octb_test::read_file(d / "eb.json"));
    const double pos = eb["inference_difference"]["position_um"]["max"].get<double>();
    CHECK(pos > 0);
    CHECK(pos < 500);  // bf16 rounding, not a different network
  }
  e = octbench("evaluate --model " + (d / "1").string() + " --dataset " + data +
               " --inference fast");
  CHECK(e.rc == 2);
  CHECK_THAT(e.output, Catch::Contains("frozen-bf16"));
  // a missing model folder is named
  e = octbench("evaluate --model " + (d / "1").string() + " --model " + (d / "nope").string() +
               " --dataset " + data);
  CHECK(e.rc == 2);
  CHECK_THAT(e.output, Catch::Contains("nope' holds no trained model"));
}

TEST_CASE("intensity augmentation: per-volume gain and noise, seeded, labels untouched",
          "[training]") {
  const auto x = torch::randn({6, 1, 4, 5, 5});
  CHECK(octb::augment_intensity(x, 0, 0, 7).data_ptr() == x.data_ptr());  // off: the input itself

  const auto g = octb::augment_intensity(x, 0.2, 0, 7);
  CHECK(torch::equal(g, octb::augment_intensity(x, 0.2, 0, 7)));
  CHECK_FALSE(torch::equal(g, octb::augment_intensity(x, 0.2, 0, 8)));
  // gain alone: one factor per volume, within [0.8, 1.2], not the same for all
  const auto ratio = (g / x).reshape({6, -1});
  const auto lo = std::get<0>(ratio.min(1)), hi = std::get<0>(ratio.max(1));
  CHECK((hi - lo).abs().max().item<double>() < 1e-5);
  CHECK(lo.min().item<double>() >= 0.8 - 1e-6);
  CHECK(hi.max().item<double>() <= 1.2 + 1e-6);
  CHECK(hi.max().item<double>() - lo.min().item<double>() > 0.01);

  const auto big = torch::zeros({8, 1, 16, 32, 32});
  const double sd = (octb::augment_intensity(big, 0, 0.5, 3) - big).std().item<double>();
  CHECK(sd == Approx(0.5).epsilon(0.02));

  // through `train`: recorded, deterministic, not the unaugmented run, and a
  // run stopped inside an epoch resumes to the same metrics
  auto data = octb_test::small_dataset("resume", 72, "48,12,12", 2);
  const std::string base = std::string("--threads 1 train --dataset ") + data + kSmallNet +
                           " --split 3d --epochs 3 --lr 1e-3 --seed 3 --batch 4";
  const std::string args = base + " --augment-gain 0.2 --augment-noise 0.3 --out ";
  auto a = octb_test::scratch_dir("augment-a"), b = octb_test::scratch_dir("augment-b"),
       plain = octb_test::scratch_dir("augment-off");
  REQUIRE(octbench(args + a.string()).rc == 0);
  REQUIRE(octbench(base + " --out " + plain.string()).rc == 0);
  const auto m = metrics_of(a);
  CHECK(m["training"]["augment_gain"] == 0.2);
  CHECK(m["training"]["augment_noise"] == 0.3);
  CHECK_FALSE(metrics_of(plain)["training"].contains("augment_gain"));  // old config hashes hold
  CHECK(m["metrics"].dump() != metrics_of(plain)["metrics"].dump());
  stop_and_resume(args, b);
  CHECK(m["metrics"].dump() == metrics_of(b)["metrics"].dump());

  auto r = octbench(base + " --augment-gain 1.5 --out " + (a / "x").string());
  CHECK(r.rc == 2);
  CHECK_THAT(r.output, Catch::Contains("--augment-gain"));
}
