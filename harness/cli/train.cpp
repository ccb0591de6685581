// `octbench train`: one method on one dataset, evaluated on its test split.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "label_max.h"
#include "octbench/atomic_file.h"
#include "octbench/cli.h"
#include "octbench/crash_report.h"
#include "octbench/dataset.h"
#include "octbench/error.h"
#include "octbench/evaluation.h"
#include "octbench/method.h"
#include "octbench/plot.h"
#include "octbench/preemption.h"
#include "octbench/provenance.h"
#include "octbench/representation.h"
#include "octbench/run_cell.h"

namespace fs = std::filesystem;

namespace octb {
namespace {

double parse_duration(const std::string& s) {
  if (s.empty()) return 0;
  char unit = 's';
  double v = 0;
  char extra;
  int n = std::sscanf(s.c_str(), "%lf%c%c", &v, &unit, &extra);
  if (n < 1 || n > 2 || v < 0)
    throw InputError(fmt::format("--time-budget '{}' must look like 90s, 30m or 2h", s));
  switch (n == 1 ? 's' : unit) {
    case 's':
      return v;
    case 'm':
      return v * 60;
    case 'h':
      return v * 3600;
    default:
      throw InputError(fmt::format("--time-budget '{}': unit must be s, m or h", s));
  }
}

}  // namespace

OCTB_CLI_COMMAND(train, "train one method on a dataset and evaluate it on the test split")
(CLI::App& sub, const GlobalOptions& g) {
  struct Args {
    std::string dataset, out, method = kDefaultMethod, representation, architecture, split;
    std::vector<std::string> arch_params, repr_params, params;
    std::string time_budget, variant = "paper", label_max;
    int64_t epochs = 0, batch = 15, patience = -1, max_drops = -1;
    double lr = 0;
    uint64_t seed = 1;
    bool resume = false, ema = false;
    std::string precision = "fp32", schedule = "plateau";
    double warmup_epochs = -1, final_lr_factor = -1, augment_gain = 0, augment_noise = 0;
  };
  auto a = std::make_shared<Args>();
  sub.add_option("--dataset", a->dataset, "dataset .h5")->required();
  sub.add_option("--out", a->out, "run folder (metrics.json, curves, checkpoints, model)")
      ->required();
  sub.add_option("--method", a->method, "registered method (default cnn)");
  sub.add_option("--param,--method-param", a->params,
                 "method parameter k=v, a component's as architecture.link=concat (repeatable; "
                 "`octbench list methods --params`)");
  sub.add_option("--architecture", a->architecture, "same as --param architecture=NAME");
  sub.add_option("--arch-param", a->arch_params, "same as --param architecture.k=v (repeatable)");
  sub.add_option("--representation", a->representation, "same as --param representation=NAME");
  sub.add_option("--repr-param", a->repr_params, "same as --param representation.k=v (repeatable)");
  sub.add_option("--split", a->split, "same as --param split=S (6d | 3d | 1d)");
  sub.add_option("--seed", a->seed, "seed (initialisation and shuffling)");
  sub.add_option("--epochs", a->epochs, "epoch budget (default: until the schedule ends)")
      ->check(CLI::NonNegativeNumber);
  sub.add_option("--time-budget", a->time_budget,
                 "wall-clock budget, e.g. 30m (not deterministic)");
  sub.add_option("--batch", a->batch, "batch size")->check(CLI::Range(int64_t{1}, int64_t{4096}));
  sub.add_option("--lr", a->lr, "learning rate (default 1e-4; code variant 5e-4)");
  sub.add_option("--patience", a->patience,
                 "epochs without improvement before the learning rate drops");
  sub.add_option("--max-drops", a->max_drops, "learning-rate drops before stopping");
  sub.add_option("--schedule", a->schedule,
                 "plateau (the paper's drops on stalled validation) | cosine (warm-up, then "
                 "cosine decay to the last of --epochs)")
      ->check(CLI::IsMember({"plateau", "cosine"}));
  sub.add_option("--warmup-epochs", a->warmup_epochs, "cosine: linear warm-up epochs (default 1)")
      ->check(CLI::NonNegativeNumber);
  sub.add_option("--final-lr-factor", a->final_lr_factor,
                 "cosine: the last learning rate as a share of --lr (default 0.01)")
      ->check(CLI::Range(0.0, 1.0));
  sub.add_option("--augment-gain", a->augment_gain,
                 "intensity augmentation: each training volume's input times a factor in "
                 "[1 - G, 1 + G] (default 0, off; labels unchanged)")
      ->check(CLI::Range(0.0, 0.99));
  sub.add_option("--augment-noise", a->augment_noise,
                 "intensity augmentation: Gaussian noise of S x the training inputs' standard "
                 "deviation added to each training input (default 0, off)")
      ->check(CLI::Range(0.0, 10.0));
  sub.add_option("--variant", a->variant,
                 "paper | code (the authors' code: lr 5e-4, eps 1e-6, halving after 150, EMA)")
      ->check(CLI::IsMember({"paper", "code"}));
  sub.add_flag("--ema", a->ema, "evaluate an exponential moving average of weights (decay 0.99)");
  sub.add_option("--precision", a->precision,
                 "fp32, or bf16: training forward passes under CPU autocast (validation and test "
                 "stay fp32)")
      ->check(CLI::IsMember({"fp32", "bf16"}));
  sub.add_option("--label-max", a->label_max,
                 "per-component maxima for the normalised MSE (default: max |label|)");
  sub.add_flag("--resume", a->resume, "continue from the checkpoints in --out");
  return [a, &g] {
    install_preemption_handlers();  // SIGTERM / SIGUSR1: checkpoint, exit 75, --resume goes on
    const MethodEntry& me = methods().at(a->method);
    // the shorthand flags are --param assignments of the parameters they name
    std::vector<std::string> kv;
    const auto shorthand = [&](const char* flag, const char* param, const std::string& value) {
      bool declared = false;
      for (const auto& p : me.params) declared |= p.name == param;
      if (!declared)
        throw InputError(
            fmt::format("{} does not apply to method '{}' (its parameters: {}; "
                        "`octbench list methods --params`)",
                        flag, a->method, [&] {
                          std::string l;
                          for (const auto& p : me.params) l += (l.empty() ? "" : ", ") + p.name;
                          return l.empty() ? std::string("none") : l;
                        }()));
      kv.push_back(std::string(param) + value);
    };
    if (!a->architecture.empty())
      shorthand("--architecture", "architecture", "=" + a->architecture);
    for (const auto& p : a->arch_params) shorthand("--arch-param", "architecture", "." + p);
    if (!a->representation.empty())
      shorthand("--representation", "representation", "=" + a->representation);
    for (const auto& p : a->repr_params) shorthand("--repr-param", "representation", "." + p);
    if (!a->split.empty()) shorthand("--split", "split", "=" + a->split);
    kv.insert(kv.end(), a->params.begin(), a->params.end());
    // The rule suites follow: a representation's 'size' not given is the dataset's lateral size.
    // a file parameter's relative path is taken against the working folder
    const auto mp = absolute_file_params(
        me.params,
        with_context_defaults(me.params, parse_param_assignments(me.params, kv),
                              Dataset::open(a->dataset)->meta().shape[2], std::nullopt),
        ".");
    // every parameter checked before anything is written
    const Params resolved = resolve_params_or_throw(me.params, mp, "method '" + a->method + "'");
    if (me.check)
      for (const auto& i : me.check(resolved)) throw InputError(i.message);
    std::string what;  // inception/vol/3d, or the method's name
    for (const auto& [k, v] : method_columns(me, resolved))
      if (!v.empty() && (k == "architecture" || k == "representation" || k == "split"))
        what += (what.empty() ? "" : "/") + v;
    if (!me.columns) what = a->method;
    CellRequest req(a->dataset, a->out);
    req.method = a->method;
    req.method_params = mp;
    req.train.variant(a->variant);
    req.train.seed = a->seed;
    req.train.batch = a->batch;
    req.train.device = g.device;
    if (a->epochs > 0) req.train.max_epochs = a->epochs;
    req.train.time_budget_s = parse_duration(a->time_budget);
    if (a->lr > 0) req.train.lr = a->lr;
    if (a->patience >= 0) req.train.patience = a->patience;
    if (a->max_drops >= 0) req.train.max_drops = a->max_drops;
    if (a->ema) req.train.ema = true;
    req.train.schedule = a->schedule;
    if (a->warmup_epochs >= 0) req.train.warmup_epochs = a->warmup_epochs;
    if (a->final_lr_factor >= 0) req.train.final_lr_factor = a->final_lr_factor;
    if (a->schedule == "cosine" && a->epochs <= 0)
      throw InputError("--schedule cosine decays to the last epoch: give --epochs N");
    req.train.precision = a->precision;
    req.train.augment_gain = a->augment_gain;
    req.train.augment_noise = a->augment_noise;
    req.resume = a->resume;
    req.require_test = false;
    if (!a->label_max.empty())
      req.label_max = parse_label_max(a->label_max, *Dataset::open(a->dataset));
    // a crash names this run, records it in metrics.json as a failure would be, and
    // says how to go on from the last checkpoint
    const CrashContext crash(
        fmt::format("the training run {}", a->out),
        fmt::format("the same `octbench train ... --out {}` with --resume goes on from its last "
                    "checkpoint",
                    a->out),
        (fs::path(a->out) / "metrics.json").string(),
        "{\n  \"status\": \"failed\",\n  \"error\": \"crashed with ",
        ": a bug in octbench, a plugin or a library; the backtrace is on the terminal\"\n}\n");
    if (const char* f = std::getenv("OCTBENCH_INJECT_CRASH"); f && std::string(f) == "train")
      std::raise(SIGSEGV);
    const CellOutcome cell = run_cell(req);
    nlohmann::json out = cell.file;
    if (!cell.ok()) {
      std::cerr << "octbench: training failed: " << cell.error << " (recorded in "
                << (fs::path(a->out) / "metrics.json").string() << ")\n";
      return 3;
    }
    if (!cell.evaluated) {
      fmt::print(
          "trained; dataset '{}' has no test split, so nothing was evaluated: evaluate the model "
          "on another "
          "file with `octbench evaluate --model {} --dataset FILE`\n",
          a->dataset, a->out);
      return 0;
    }
    const double sps = out["summary"].value("samples_per_s", 0.0);
    fmt::print("{} on {} ({} test volumes){}:\n", what, a->dataset,
               out["metrics"]["n"].get<int64_t>(),
               sps > 0 ? fmt::format(", {:.1f} training samples/s", sps) : "");
    print_metrics(out["metrics"]);
    if (out.contains("per_volume")) print_per_volume(out["per_volume"]);
    if (out["summary"].contains("peak_rss_mib")) {
      std::string per_net;
      for (const auto& n : out["summary"]["networks"])
        per_net +=
            fmt::format("{}{:.0f} -> {:.0f}", per_net.empty() ? "" : ", ",
                        n.value("rss_first_epoch_mib", 0.0), n.value("rss_last_epoch_mib", 0.0));
      fmt::print(
          "memory: peak resident {:.0f} MiB; resident at the first -> last epoch, per network: {} "
          "MiB\n",
          out["summary"]["peak_rss_mib"].get<double>(), per_net);
    }
    fmt::print("wrote {}\n", (fs::path(a->out) / "metrics.json").string());
    return 0;
  };
}

}  // namespace octb
