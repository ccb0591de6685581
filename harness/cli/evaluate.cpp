// `octbench evaluate --model RUN [--model RUN2 ...] --dataset FILE`: trained
// models on a dataset split; several models are evaluated as one deep
// ensemble (their predicted poses averaged volume by volume, the spread
// across them the ensemble's predicted variance: combine_ensemble).
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <set>

#include "label_max.h"
#include "octbench/atomic_file.h"
#include "octbench/cli.h"
#include "octbench/dataset.h"
#include "octbench/error.h"
#include "octbench/evaluation.h"
#include "octbench/method.h"
#include "octbench/provenance.h"
#include "octbench/quantile.h"
#include "octbench/run_cell.h"
#include "octbench/trainer.h"

namespace octb {

namespace {

// The label maxima a model was evaluated with when it was trained (its
// metrics.json, written by `train` or a suite cell), so that its nMSE on
// another file uses the same normalisation. Empty when not recorded.
Eigen::VectorXd recorded_label_max(const std::string& model_dir) {
  namespace fs = std::filesystem;
  std::ifstream f(fs::path(model_dir) / "metrics.json");
  if (!f) return {};
  auto j = nlohmann::json::parse(f, nullptr, false);
  if (j.is_discarded() || !j.is_object() || !j.contains("metrics")) return {};
  const auto& m = j["metrics"];
  if (!m.is_object() || !m.contains("label_max")) return {};
  const auto& lm = m["label_max"];
  if (!lm.is_array() || lm.size() != 6) return {};
  Eigen::VectorXd v(6);
  for (int k = 0; k < 6; ++k) {
    if (!lm[k].is_number() || !(lm[k].get<double>() > 0)) return {};
    v(k) = lm[k].get<double>();
  }
  return v;
}

}  // namespace

OCTB_CLI_COMMAND(evaluate, "re-evaluate trained models (one, or an ensemble) on a dataset split")
(CLI::App& sub, const GlobalOptions& g) {
  struct Args {
    std::vector<std::string> models;
    std::string dataset, split = "test", label_max, out, predictions, inference = "eager";
  };
  auto a = std::make_shared<Args>();
  sub.add_option("--model", a->models,
                 "run or cell folder written by `octbench train` or `run` (repeat it: the models' "
                 "poses are averaged, an ensemble)")
      ->required();
  sub.add_option("--dataset", a->dataset, "dataset .h5")->required();
  sub.add_option("--split", a->split, "train | val | test")
      ->check(CLI::IsMember({"train", "val", "test"}));
  sub.add_option("--label-max", a->label_max,
                 "per-component maxima for the normalised MSE (default: those the first model "
                 "was evaluated with, from its metrics.json; else the dataset's)");
  sub.add_option("--out", a->out, "write the metrics JSON here (default: print only)");
  sub.add_option("--predictions", a->predictions,
                 "write every volume's label, prediction and errors here (CSV)");
  sub.add_option("--inference", a->inference,
                 "how the networks run: eager (the modules), frozen (TorchScript, fp32) or "
                 "frozen-bf16 (bf16 weights and activations); a frozen path is also compared "
                 "with eager volume by volume, in µm and degrees")
      ->check(CLI::IsMember({"eager", "frozen", "frozen-bf16"}));
  return [a, &g] {
    if (a->inference == "frozen-bf16" && !cpu_has_bf16_convolutions())
      throw InputError(
          "--inference frozen-bf16 needs oneDNN's bf16 convolutions (AVX-512 BW/VL/DQ), which "
          "this CPU lacks: use --inference frozen or eager");
    std::vector<std::unique_ptr<Method>> methods;
    for (const auto& m : a->models) methods.push_back(load_trained_method(m));
    auto data = Dataset::open(a->dataset);
    const auto& idx = data->split(a->split);
    if (idx.empty())
      throw InputError(fmt::format("dataset '{}': split '{}' is empty", a->dataset, a->split));
    Eigen::VectorXd label_max;
    std::string label_max_from;
    if (!a->label_max.empty()) {
      label_max = parse_label_max(a->label_max, *data);
      label_max_from = "--label-max";
    } else if ((label_max = recorded_label_max(a->models.front())).size() == 6) {
      label_max_from = a->models.front() + "/metrics.json";
    } else {
      label_max = label_maxima(data->poses());
      label_max_from = "the dataset's largest |label|";
    }
    std::set<int64_t> failed;
    nlohmann::json configs = nlohmann::json::array();
    // every model's poses on one inference path, as one deep ensemble (poses
    // averaged; the variance of the mixture: combine_ensemble)
    Eigen::MatrixXd variances;
    std::string uncertainty;
    auto predict_on = [&](const std::vector<int64_t>& volumes) {
      std::vector<Predictions> members;
      configs = nlohmann::json::array();
      for (size_t i = 0; i < methods.size(); ++i) {
        members.push_back(methods[i]->predict(*data, volumes));
        const auto& pred = members.back().poses;
        if (pred.rows() != static_cast<Eigen::Index>(volumes.size()) || pred.cols() != 6)
          throw InputError(fmt::format("'{}' returned {} x {} poses for {} volumes", a->models[i],
                                       pred.rows(), pred.cols(), volumes.size()));
        configs.push_back(methods[i]->config());
      }
      return combine_ensemble(members);
    };
    auto predict_all = [&](const std::string& path) {
      set_inference_path(path);
      Predictions p = predict_on(idx);
      failed.clear();
      for (const auto& f : p.failures) failed.insert(f.index);
      variances = p.variances;
      uncertainty = p.uncertainty;
      set_inference_path("eager");
      return p.poses;
    };
    nlohmann::json path_difference;
    Eigen::MatrixXd poses;
    if (a->inference != "eager") {
      const Eigen::MatrixXd eager = predict_all("eager");
      poses = predict_all(a->inference);
      std::vector<double> pos_um, ang_deg;
      for (Eigen::Index i = 0; i < poses.rows(); ++i) {
        pos_um.push_back((poses.row(i).head<3>() - eager.row(i).head<3>()).norm() * 1000);
        ang_deg.push_back((poses.row(i).tail<3>() - eager.row(i).tail<3>()).cwiseAbs().maxCoeff());
      }
      // the rules of the per-volume errors (write_predictions_csv): linear median,
      // nearest-rank 90th percentile
      auto stats = [](const std::vector<double>& v) {
        return nlohmann::json{{"median", median(v)},
                              {"p90", quantile(v, 0.9, QuantileRule::InvertedCdf)},
                              {"max", *std::max_element(v.begin(), v.end())}};
      };
      path_difference = {{"inference", a->inference},
                         {"against", "eager"},
                         {"position_um", stats(pos_um)},
                         {"largest_angle_deg", stats(ang_deg)}};
    } else {
      poses = predict_all("eager");
    }
    const Eigen::MatrixXd truth = select_rows(data->poses(), idx);
    auto m = evaluate_poses(poses, truth, label_max);
    if (!failed.empty()) m["failures"] = failed.size();
    if (variances.size()) {
      // σ scaling fitted on the validation split (when evaluating another split)
      std::optional<UncertainSet> cal;
      if (a->split != "val" && !data->split("val").empty()) {
        const Predictions vp = predict_on(data->split("val"));
        cal = UncertainSet{vp.poses, vp.variances, select_rows(data->poses(), data->split("val"))};
      }
      // figures only: nothing is written beyond what --out and --predictions name
      m["uncertainty"] = uncertainty_figures({poses, variances, truth}, cal, label_max, uncertainty,
                                             /*plot_dir=*/"");
    }
    nlohmann::json out{{"schema_version", 2},
                       {"kind", "octbench.metrics"},
                       {"status", "ok"},
                       {"provenance", provenance(at::get_num_threads(), 0, g.device)},
                       {"dataset", dataset_record(*data, a->dataset)},
                       {"split", a->split},
                       {"label_max_from", label_max_from},
                       {"inference", a->inference},
                       {"metrics", m}};
    if (!path_difference.is_null()) out["inference_difference"] = path_difference;
    if (methods.size() == 1) {
      out["method"] = configs.front();
    } else {
      out["ensemble"] = {{"models", a->models}, {"methods", configs}};
    }
    if (methods.size() == 1)
      fmt::print("{} on {} split '{}' ({} volumes):\n", a->models.front(), a->dataset, a->split,
                 idx.size());
    else
      fmt::print("ensemble of {} models (poses averaged) on {} split '{}' ({} volumes):\n",
                 methods.size(), a->dataset, a->split, idx.size());
    print_metrics(m);
    if (!path_difference.is_null()) {
      const auto& p = path_difference["position_um"];
      const auto& q = path_difference["largest_angle_deg"];
      fmt::print(
          "  inference {} against eager, per volume: position {:.3g} µm median, {:.3g} max; "
          "largest angle {:.3g}° median, {:.3g} max\n",
          a->inference, p["median"].get<double>(), p["max"].get<double>(),
          q["median"].get<double>(), q["max"].get<double>());
    }
    fmt::print("  label maxima ({}) {:.4g}\n", label_max_from, fmt::join(label_max, ", "));
    if (!a->predictions.empty()) {
      out["per_volume"] =
          write_predictions_csv(a->predictions, idx, poses, truth, failed, variances);
      print_per_volume(out["per_volume"]);
    }
    if (!a->out.empty()) write_text_atomic(a->out, out.dump(2) + "\n");
    return 0;
  };
}

}  // namespace octb
