// The octbench command line: global options, plugin loading, and dispatch to
// the registered commands (octbench/cli.h). Each command lives in its own file
// here, named after it; plugins may add more.
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <cstdlib>
#include <iostream>

#include "list.h"
#include "octbench/cli.h"
#include "octbench/crash_report.h"
#include "octbench/error.h"
#include "octbench/plugin_loader.h"
#include "octbench/preemption.h"
#include "octbench/progress.h"
#include "octbench/provenance.h"
#include "octbench/registry.h"

namespace octb {

int run_cli(int argc, char** argv) {
  if (!startup_errors().empty()) {
    for (const auto& e : startup_errors()) std::cerr << "octbench: " << e << "\n";
    return 2;
  }
  CLI::App app{"octbench: benchmark harness for deep-learning pose estimation from volumetric OCT"};
  app.require_subcommand(1);
  app.set_version_flag("--version", octbench_version() + " (" + git_sha() + ")");
  GlobalOptions g;
  app.add_option("--plugin", g.plugins, "load an external plugin .so (repeatable)")
      ->type_name("PATH");
  app.add_option("--threads", g.threads,
                 "compute threads (0 or auto = all cores); for `run` and `submit` the threads in "
                 "all, which --jobs shares among its processes")
      ->transform(CLI::Transformer(std::map<std::string, std::string>{{"auto", "0"}}))
      ->check(CLI::Range(0, 1024));
  app.add_option("--device", g.device, "cpu or cuda")->check(CLI::IsMember({"cpu", "cuda"}));
  app.add_option("--log-every", g.log_every,
                 "seconds between progress lines when stdout is not a terminal (a log); 0: "
                 "every batch and epoch")
      ->type_name("S")
      ->check(CLI::Range(0.0, 86400.0));

  std::function<int()> runner;
  {
    auto* sub = app.add_subcommand("list", "list registered plugins with help and parameters");
    static std::string kind;
    static bool params = false, json = false, counts = false, flops = false;
    sub->add_option(
        "kind", kind,
        "architectures | representations | methods | metrics | reporters | datasets | commands");
    sub->add_flag("--params", params, "show declared parameters");
    sub->add_flag("--json", json, "machine-readable output");
    sub->add_flag("--counts,!--no-counts", counts,
                  "build each architecture to report parameter_count (default on with --params)");
    sub->add_flag("--flops", flops,
                  "architectures: FLOPs per forward pass at the paper's input sizes");
    sub->callback(
        [&] { runner = [&] { return run_list(kind, params, json, counts || params, flops); }; });
  }
  for (const auto& c : cli_commands()) {
    auto* sub = app.add_subcommand(c.name, c.help);
    if (c.help.empty()) sub->group("");  // internal: what octbench starts in its children
    auto fn = c.setup(*sub, g);
    sub->callback([&runner, fn] { runner = fn; });
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help and --version exit 0; a bad option or value is bad input: exit 2
    // like every other input error, after CLI11's message naming the option
    return app.exit(e) == 0 ? 0 : 2;
  }
  try {
    apply_threads(g.threads);
    set_log_every_s(g.log_every);
    if (const char* env = std::getenv("OCTBENCH_PLUGIN_PATH"); env && *env) load_plugin_dirs(env);
    for (const auto& p : g.plugins) load_plugin(p);
    return runner ? runner() : 0;
  } catch (const Preempted& e) {
    std::cerr << "octbench: " << e.what() << "; exiting with " << kRequeueExitCode
              << " (requeue me)\n";
    return kRequeueExitCode;
  } catch (const InputError& e) {
    std::cerr << "octbench: error: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "octbench: error: " << e.what() << "\n";
    return 1;
  }
}

}  // namespace octb

namespace {

// Commands that keep the cores busy for long. On a shared machine their
// OpenMP threads should sleep when idle instead of spinning (libgomp spins
// about 300,000 times first): two training runs on 2 cores took 3.6-4.8x the
// time of one with spinning, 1.8-2.0x with OMP_WAIT_POLICY=PASSIVE (README,
// "Sharing the machine"). libgomp reads the policy once, when it is loaded,
// so the process starts itself again with it set. A policy the user set is
// kept; `bench` keeps libgomp's default (it times against PyTorch's).
bool wants_passive_wait(int argc, char** argv) {
  if (std::getenv("OMP_WAIT_POLICY") || std::getenv("GOMP_SPINCOUNT")) return false;
  static const char* heavy[] = {"run",      "train", "evaluate",  "import",        "simulate",
                                "saliency", "track", "calibrate", "calibrate-step"};
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    // one thread has no other to wait for: no need to start again (a `run --jobs` cell)
    if (a == "--threads" && i + 1 < argc && std::string(argv[i + 1]) == "1") return false;
    if (a.empty() || a[0] == '-') {
      if ((a == "--threads" || a == "--device" || a == "--plugin" || a == "--log-every") &&
          i + 1 < argc)
        ++i;
      continue;
    }
    for (const char* h : heavy)
      if (a == h) return true;
    return false;  // the first word that is not an option is the command
  }
  return false;
}

}  // namespace

int main(int argc, char** argv) {
  if (wants_passive_wait(argc, argv)) {
    setenv("OMP_WAIT_POLICY", "PASSIVE", 1);
    execv("/proc/self/exe", argv);  // returns only on failure: go on as we are
  }
  octb::install_crash_report();  // a crash names what was running and prints a backtrace
  // SIGTERM and SIGUSR1 go to one thread of their own, never to a computing one
  octb::start_signal_watcher();
  return octb::run_cli(argc, argv);
}
