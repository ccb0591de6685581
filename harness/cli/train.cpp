// `octbench train`: one method on one dataset, evaluated on its test split.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <cmath>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>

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
#include "octbench/training_settings.h"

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
    std::string dataset, out, method, representation, architecture, split;
    std::vector<std::string> arch_params, repr_params, params;
    std::string time_budget, variant = "paper", label_max;
    uint64_t seed = 1;
    bool resume = false;
    /// the training settings' flags as given (training_settings.h), by setting name
    std::map<std::string, std::string> settings;
    std::map<std::string, bool> switches;
  };
  auto a = std::make_shared<Args>();
  sub.add_option("--dataset", a->dataset, "dataset .h5")->required();
  sub.add_option("--out", a->out, "run folder (metrics.json, curves, checkpoints, model)")
      ->required();
  sub.add_option("--method", a->method,
                 "registered method (default: the one registered as the default, cnn)");
  sub.add_option("--param,--method-param", a->params,
                 "method parameter k=v, a component's as architecture.link=concat (repeatable; "
                 "`octbench list methods --params`)");
  sub.add_option("--architecture", a->architecture, "same as --param architecture=NAME");
  sub.add_option("--arch-param", a->arch_params, "same as --param architecture.k=v (repeatable)");
  sub.add_option("--representation", a->representation, "same as --param representation=NAME");
  sub.add_option("--repr-param", a->repr_params, "same as --param representation.k=v (repeatable)");
  sub.add_option("--split", a->split, "same as --param split=S (6d | 3d | 1d)");
  sub.add_option("--seed", a->seed, "seed (initialisation and shuffling)");
  sub.add_option("--time-budget", a->time_budget,
                 "wall-clock budget, e.g. 30m (not deterministic)");
  // one flag per training setting, from their declarations (docs/training.md)
  for (const auto& st : training_settings()) {
    if (!st.settable || st.flag.empty()) continue;
    const std::string help =
        fmt::format("{} (default {})", st.spec.help, format_value(st.spec.default_value));
    if (st.spec.type == ParamType::Bool)
      sub.add_flag(st.flag, a->switches[st.spec.name], help);
    else
      sub.add_option(st.flag, a->settings[st.spec.name], help);
  }
  sub.add_option("--variant", a->variant,
                 "paper | code (the authors' code: lr 5e-4, eps 1e-6, halving after 150, EMA)")
      ->check(CLI::IsMember({"paper", "code"}));
  sub.add_option("--label-max", a->label_max,
                 "per-component maxima for the normalised MSE (default: max |label|)");
  sub.add_flag("--resume", a->resume, "continue from the checkpoints in --out");
  return [a, &g] {
    install_preemption_handlers();  // SIGTERM / SIGUSR1: checkpoint, exit 75, --resume goes on
    if (a->method.empty()) a->method = default_method_name();
    // the training settings first: a bad flag is refused before any file is opened
    TrainOptions train;
    train.variant(a->variant);
    train.seed = a->seed;
    train.device = g.device;
    train.time_budget_s = parse_duration(a->time_budget);
    // the settings' flags given, checked as a suite's [training] is, over the variant
    for (const auto& st : training_settings()) {
      if (!st.settable || st.flag.empty()) continue;
      if (st.spec.type == ParamType::Bool) {
        if (a->switches[st.spec.name]) st.set(train, ParamValue(true));
        continue;
      }
      const std::string& text = a->settings[st.spec.name];
      if (text.empty()) continue;
      ParamValue v(text);
      if (st.spec.type == ParamType::Int || st.spec.type == ParamType::Real) {
        char* end = nullptr;
        const double x = std::strtod(text.c_str(), &end);
        if (end == text.c_str() || *end != '\0')
          throw InputError(fmt::format("{} '{}' must be a number", st.flag, text));
        v = st.spec.type == ParamType::Int && x == std::floor(x) && std::fabs(x) < 9e15
                ? ParamValue(static_cast<int64_t>(x))
                : ParamValue(x);
      }
      if (const std::string problem = check_training_value(st, v, st.flag); !problem.empty())
        throw InputError(problem);
      st.set(train, v);
    }
    if (train.schedule == "cosine" && a->settings["epochs"].empty())
      throw InputError("--schedule cosine decays to the last epoch: give --epochs N");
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
    req.train = train;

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
