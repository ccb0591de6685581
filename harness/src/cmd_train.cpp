// `octbench train` and `octbench evaluate`.
#include <filesystem>
#include <fstream>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include "octbench/atomic_file.h"
#include "octbench/cli.h"
#include "octbench/dataset.h"
#include "octbench/error.h"
#include "octbench/evaluation.h"
#include "octbench/method.h"
#include "octbench/plot.h"
#include "octbench/provenance.h"

namespace fs = std::filesystem;

namespace octb {
namespace {

double parse_duration(const std::string& s) {
  if (s.empty()) return 0;
  char unit = 's';
  double v = 0;
  char extra;
  int n = std::sscanf(s.c_str(), "%lf%c%c", &v, &unit, &extra);
  if (n < 1 || n > 2 || v < 0) throw InputError(fmt::format("--time-budget '{}' must look like 90s, 30m or 2h", s));
  switch (n == 1 ? 's' : unit) {
    case 's': return v;
    case 'm': return v * 60;
    case 'h': return v * 3600;
    default: throw InputError(fmt::format("--time-budget '{}': unit must be s, m or h", s));
  }
}

std::string kv_text(const nlohmann::json& obj) {
  std::string s;
  for (auto it = obj.begin(); it != obj.end(); ++it) {
    if (!s.empty()) s += ",";
    s += it.key() + "=" + (it.value().is_string() ? it.value().get<std::string>() : it.value().dump());
  }
  return s;
}

void write_curves(const std::string& dir, const std::vector<EpochRecord>& curve) {
  std::string csv = "network,epoch,train_loss,val_loss,lr,seconds\n";
  std::map<int64_t, std::pair<Series, Series>> by_net;
  for (const auto& r : curve) {
    csv += fmt::format("{},{},{:.8g},{:.8g},{:.6g},{:.3f}\n", r.network, r.epoch, r.train_loss, r.val_loss, r.lr, r.seconds);
    auto& [tr, va] = by_net[r.network];
    tr.label = fmt::format("net {} train", r.network);
    va.label = fmt::format("net {} val", r.network);
    tr.x.push_back(static_cast<double>(r.epoch)); tr.y.push_back(r.train_loss);
    va.x.push_back(static_cast<double>(r.epoch)); va.y.push_back(r.val_loss);
  }
  write_text_atomic((fs::path(dir) / "curves.csv").string(), csv);
  std::vector<Series> series;
  for (auto& [k, p] : by_net) { series.push_back(p.first); series.push_back(p.second); }
  write_svg_plot((fs::path(dir) / "curves.svg").string(), "training curves (MSE on targets scaled to [0, 1])", "epoch",
                 "MSE", series, true);
}

void print_metrics(const nlohmann::json& m) {
  for (const char* g : {"position", "orientation"}) {
    const auto& x = m.at(g);
    fmt::print("  {:<12} MAE {:.4g} ± {:.3g} {}   rMAE {:.3f} ± {:.3f}   aCC {:.4f}\n", g, x["mae"]["mean"].get<double>(),
               x["mae"]["std"].get<double>(), x["unit"].get<std::string>(), x["rmae"]["mean"].get<double>(),
               x["rmae"]["std"].get<double>(), x["acc"]["mean"].get<double>());
  }
  fmt::print("  normalised MSE {:.5g}\n", m.at("nmse").get<double>());
}

Eigen::MatrixXd rows(const Eigen::MatrixXd& m, const std::vector<int64_t>& idx) {
  Eigen::MatrixXd out(static_cast<Eigen::Index>(idx.size()), m.cols());
  for (size_t i = 0; i < idx.size(); ++i) out.row(static_cast<Eigen::Index>(i)) = m.row(idx[i]);
  return out;
}

Eigen::VectorXd parse_label_max(const std::string& s, const Dataset& d) {
  if (s.empty()) return label_maxima(d.poses());
  Eigen::VectorXd v(6);
  if (std::sscanf(s.c_str(), "%lf,%lf,%lf,%lf,%lf,%lf", &v(0), &v(1), &v(2), &v(3), &v(4), &v(5)) != 6 ||
      (v.array() <= 0).any())
    throw InputError(fmt::format("--label-max '{}' must be six positive numbers", s));
  return v;
}

}  // namespace

OCTB_CLI_COMMAND(train, "train one method on a dataset and evaluate it on the test split")
(CLI::App& sub, const GlobalOptions& g) {
  struct Args {
    std::string dataset, out, method = "cnn", representation = "vol", architecture = "inception", split = "3d";
    std::vector<std::string> arch_params, repr_params;
    std::string time_budget, variant = "paper", label_max;
    int64_t epochs = 0, batch = 15, patience = -1, max_drops = -1;
    double lr = 0;
    uint64_t seed = 1;
    bool resume = false, ema = false;
  };
  auto a = std::make_shared<Args>();
  sub.add_option("--dataset", a->dataset, "dataset .h5")->required();
  sub.add_option("--out", a->out, "run folder (metrics.json, curves, checkpoints, model)")->required();
  sub.add_option("--method", a->method, "registered method");
  sub.add_option("--representation", a->representation, "representation (cnn)");
  sub.add_option("--architecture", a->architecture, "architecture (cnn)");
  sub.add_option("--split", a->split, "label split 6d | 3d | 1d (cnn)");
  sub.add_option("--arch-param", a->arch_params, "architecture parameter k=v (repeatable)");
  sub.add_option("--repr-param", a->repr_params, "representation parameter k=v (repeatable)");
  sub.add_option("--seed", a->seed, "seed (initialisation and shuffling)");
  sub.add_option("--epochs", a->epochs, "epoch budget (default: until the schedule ends)")->check(CLI::NonNegativeNumber);
  sub.add_option("--time-budget", a->time_budget, "wall-clock budget, e.g. 30m (not deterministic)");
  sub.add_option("--batch", a->batch, "batch size")->check(CLI::Range(int64_t{1}, int64_t{4096}));
  sub.add_option("--lr", a->lr, "learning rate (default 1e-4; code variant 5e-4)");
  sub.add_option("--patience", a->patience, "epochs without improvement before the learning rate drops");
  sub.add_option("--max-drops", a->max_drops, "learning-rate drops before stopping");
  sub.add_option("--variant", a->variant, "paper | code (the authors' code: lr 5e-4, eps 1e-6, halving after 150, EMA)")
      ->check(CLI::IsMember({"paper", "code"}));
  sub.add_flag("--ema", a->ema, "evaluate an exponential moving average of weights (decay 0.99)");
  sub.add_option("--label-max", a->label_max, "per-component maxima for the normalised MSE (default: max |label|)");
  sub.add_flag("--resume", a->resume, "continue from the checkpoints in --out");
  return [a, &g] {
    fs::create_directories(a->out);
    if (!a->resume && (fs::exists(fs::path(a->out) / "checkpoint-0.pt") || fs::exists(fs::path(a->out) / "metrics.json")))
      throw InputError(fmt::format("'{}' already holds a run: add --resume to continue it, or choose another --out", a->out));
    auto data = Dataset::open(a->dataset);
    std::map<std::string, ParamValue> mp;
    if (a->method == "cnn") {
      auto join = [](const std::vector<std::string>& v) {
        std::string s;
        for (const auto& x : v) s += (s.empty() ? "" : ",") + x;
        return s;
      };
      mp = {{"architecture", a->architecture}, {"representation", a->representation}, {"split", a->split},
            {"architecture_params", join(a->arch_params)}, {"representation_params", join(a->repr_params)}};
    }
    auto method = make_method(a->method, mp);
    FitContext ctx;
    ctx.data = data;
    ctx.train.variant(a->variant);
    ctx.train.seed = a->seed;
    ctx.train.batch = a->batch;
    ctx.train.device = g.device;
    if (a->epochs > 0) ctx.train.max_epochs = a->epochs;
    ctx.train.time_budget_s = parse_duration(a->time_budget);
    if (a->lr > 0) ctx.train.lr = a->lr;
    if (a->patience >= 0) ctx.train.patience = a->patience;
    if (a->max_drops >= 0) ctx.train.max_drops = a->max_drops;
    if (a->ema) ctx.train.ema = true;
    ctx.work_dir = a->out;
    ctx.resume = a->resume;
    std::vector<EpochRecord> curve;
    ctx.on_epoch = [&](const EpochRecord& r) {
      curve.push_back(r);
      fmt::print("network {} epoch {:>4}: train {:.5g}  val {:.5g}  lr {:.3g}  ({:.1f}s)\n", r.network, r.epoch,
                 r.train_loss, r.val_loss, r.lr, r.seconds);
      std::fflush(stdout);
      write_curves(a->out, curve);
    };
    nlohmann::json out{{"schema_version", 1},
                       {"kind", "octbench.metrics"},
                       {"provenance", provenance(at::get_num_threads(), a->seed, g.device)},
                       {"dataset", {{"path", fs::absolute(a->dataset).string()}, {"marker", data->meta().marker},
                                    {"volumes", data->size()}}},
                       {"method", method->config()},
                       {"training", ctx.train.to_json()}};
    const std::string metrics_path = (fs::path(a->out) / "metrics.json").string();
    try {
      method->fit(ctx);
    } catch (const TrainingDiverged& e) {
      out["status"] = "failed";
      out["error"] = e.what();
      write_text_atomic(metrics_path, out.dump(2) + "\n");
      std::cerr << "octbench: training failed: " << e.what() << " (recorded in " << metrics_path << ")\n";
      return 3;
    }
    method->save((fs::path(a->out) / "model").string());
    const auto& test = data->split("test");
    if (test.empty()) throw InputError(fmt::format("dataset '{}' has an empty test split", a->dataset));
    auto pred = method->predict(*data, test);
    out["status"] = "ok";
    out["split"] = "test";
    out["summary"] = method->training_summary();
    out["metrics"] = evaluate_poses(pred, rows(data->poses(), test), parse_label_max(a->label_max, *data));
    write_text_atomic(metrics_path, out.dump(2) + "\n");
    fmt::print("{} on {} ({} test volumes), {:.1f} training samples/s:\n", a->method == "cnn" ? a->architecture + "/" + a->representation + "/" + a->split : a->method,
               a->dataset, test.size(), out["summary"].value("samples_per_s", 0.0));
    print_metrics(out["metrics"]);
    fmt::print("wrote {}\n", metrics_path);
    return 0;
  };
}

OCTB_CLI_COMMAND(evaluate, "re-evaluate a trained run's model on a dataset split")
(CLI::App& sub, const GlobalOptions& g) {
  struct Args {
    std::string model, dataset, split = "test", label_max, out;
  };
  auto a = std::make_shared<Args>();
  sub.add_option("--model", a->model, "run folder written by `octbench train`")->required();
  sub.add_option("--dataset", a->dataset, "dataset .h5")->required();
  sub.add_option("--split", a->split, "train | val | test")->check(CLI::IsMember({"train", "val", "test"}));
  sub.add_option("--label-max", a->label_max, "per-component maxima for the normalised MSE");
  sub.add_option("--out", a->out, "write the metrics JSON here (default: print only)");
  return [a, &g] {
    const fs::path mdir = fs::path(a->model) / "model";
    std::ifstream f(mdir / "method.json");
    if (!f) throw InputError(fmt::format("'{}' holds no trained model (model/method.json is missing)", a->model));
    auto cfg = nlohmann::json::parse(f, nullptr, false);
    if (cfg.is_discarded()) throw InputError(fmt::format("'{}' is not valid JSON", (mdir / "method.json").string()));
    const std::string name = cfg.at("method");
    std::map<std::string, ParamValue> mp;
    if (name == "cnn")
      mp = {{"architecture", cfg.at("architecture").get<std::string>()},
            {"representation", cfg.at("representation").get<std::string>()},
            {"split", cfg.at("split").get<std::string>()},
            {"architecture_params", kv_text(cfg.at("architecture_params"))},
            {"representation_params", kv_text(cfg.at("representation_params"))}};
    auto method = make_method(name, mp);
    method->load(mdir.string());
    auto data = Dataset::open(a->dataset);
    const auto& idx = data->split(a->split);
    if (idx.empty()) throw InputError(fmt::format("dataset '{}': split '{}' is empty", a->dataset, a->split));
    auto m = evaluate_poses(method->predict(*data, idx), rows(data->poses(), idx), parse_label_max(a->label_max, *data));
    nlohmann::json out{{"schema_version", 1}, {"kind", "octbench.metrics"}, {"status", "ok"},
                       {"provenance", provenance(at::get_num_threads(), 0, g.device)}, {"method", method->config()},
                       {"split", a->split}, {"metrics", m}};
    fmt::print("{} on {} split '{}' ({} volumes):\n", a->model, a->dataset, a->split, idx.size());
    print_metrics(m);
    if (!a->out.empty()) write_text_atomic(a->out, out.dump(2) + "\n");
    return 0;
  };
}

}  // namespace octb
