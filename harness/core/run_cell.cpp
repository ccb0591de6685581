// One train-and-evaluate job (docs/training.md).
#include "octbench/run_cell.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <set>

#include "octbench/atomic_file.h"
#include "octbench/cell_cache.h"
#include "octbench/dataset.h"
#include "octbench/error.h"
#include "octbench/evaluation.h"
#include "octbench/method.h"
#include "octbench/plot.h"
#include "octbench/pose.h"
#include "octbench/progress.h"
#include "octbench/provenance.h"
#include "octbench/quantile.h"
#include "octbench/read_file.h"
#include "octbench/stable_hash.h"
#include "octbench/uncertainty.h"

namespace fs = std::filesystem;

namespace octb {
namespace {

void write_curves(const std::string& dir, const std::vector<EpochRecord>& curve,
                  const std::vector<std::string>& names) {
  std::string csv = "network,epoch,train_loss,val_loss,lr,seconds,rss_mib\n";
  std::map<int64_t, std::pair<Series, Series>> by_net;
  for (const auto& r : curve) {
    csv += fmt::format("{},{},{:.8g},{:.8g},{:.6g},{:.3f},{:.1f}\n", r.network, r.epoch,
                       r.train_loss, r.val_loss, r.lr, r.seconds, r.rss_mib);
    auto& [tr, va] = by_net[r.network];
    const std::string net = r.network < static_cast<int64_t>(names.size())
                                ? names[static_cast<size_t>(r.network)]
                                : fmt::format("network {}", r.network);
    tr.label = net + " train";
    va.label = net + " val";
    tr.x.push_back(static_cast<double>(r.epoch));
    tr.y.push_back(r.train_loss);
    va.x.push_back(static_cast<double>(r.epoch));
    va.y.push_back(r.val_loss);
  }
  write_text_atomic((fs::path(dir) / "curves.csv").string(), csv);
  std::vector<Series> series;
  for (auto& [k, p] : by_net) {
    series.push_back(p.first);
    series.push_back(p.second);
  }
  // a Gaussian head trains on its NLL, which can be negative: then a linear axis
  bool positive = true;
  for (const auto& r : curve) positive = positive && r.train_loss > 0 && r.val_loss > 0;
  write_svg_plot((fs::path(dir) / "curves.svg").string(),
                 positive ? "training curves (MSE on targets scaled to [0, 1])"
                          : "training curves (train: Gaussian NLL; val: MSE of the means)",
                 "epoch", positive ? "MSE" : "loss", series, positive);
}

}  // namespace

void print_metrics(const nlohmann::json& m) {
  for (const char* g : {"position", "orientation"}) {
    const auto& x = m.at(g);
    fmt::print("  {:<12} MAE {:.4g} ± {:.3g} {}   rMAE {:.3f} ± {:.3f}   aCC {:.4f}\n", g,
               x["mae"]["mean"].get<double>(), x["mae"]["std"].get<double>(),
               x["unit"].get<std::string>(), x["rmae"]["mean"].get<double>(),
               x["rmae"]["std"].get<double>(), x["acc"]["mean"].get<double>());
    // per axis, so that an axis not learnt (aCC near 0) stands out from the mean
    const auto per_mae = x.value("mae_per_component", nlohmann::json::array());
    const auto per_acc = x.value("acc_per_component", nlohmann::json::array());
    if (per_mae.size() == 3 && per_acc.size() == 3) {
      const size_t first = std::string(g) == "position" ? 0 : 3;
      std::string line = "    per axis";
      for (size_t k = 0; k < 3; ++k)
        line += fmt::format("  {} {:.4g} (aCC {:.3f})", kPoseSymbols[first + k],
                            per_mae[k].get<double>(), per_acc[k].get<double>());
      fmt::print("{}\n", line);
    }
  }
  fmt::print("  normalised MSE {:.5g}\n", m.at("nmse").get<double>());
  if (m.contains("uncertainty")) {
    const auto& u = m.at("uncertainty");
    std::string line = fmt::format("  uncertainty ({})  NLL {:.4f}  UCE {:.3g} (×100: {:.4f})",
                                   u.value("kind", "?"), u.at("nll").get<double>(),
                                   u.at("uce").get<double>(), 100 * u.at("uce").get<double>());
    if (u.contains("sigma_scale"))
      line += fmt::format(
          "; σ-scaled (S {:.3f}, fitted on {} validation volumes)  NLL {:.4f}  UCE "
          "{:.3g} (×100: {:.4f})",
          u.at("sigma_scale").get<double>(), u.value("calibration_volumes", 0),
          u.at("nll_scaled").get<double>(), u.at("uce_scaled").get<double>(),
          100 * u.at("uce_scaled").get<double>());
    if (u.contains("nll_aux"))
      line +=
          fmt::format("; aux  NLL {:.4f}  UCE {:.3g} (×100: {:.4f})", u.at("nll_aux").get<double>(),
                      u.at("uce_aux").get<double>(), 100 * u.at("uce_aux").get<double>());
    fmt::print("{}\n", line);
  }
}

nlohmann::json uncertainty_figures(const UncertainSet& test, const std::optional<UncertainSet>& val,
                                   const Eigen::VectorXd& label_max, const std::string& kind,
                                   const std::string& plot_dir) {
  nlohmann::json u = evaluate_uncertainty(test, val, label_max, kind);
  if (plot_dir.empty()) return u;
  // the calibration diagram: mean error against mean σ per bin, and the diagonal
  std::vector<Series> cal;
  double top = 0;
  for (const char* which : {"calibration", "calibration_scaled", "calibration_aux"}) {
    if (!u.contains(which)) continue;
    Series s;
    const std::string w = which;
    s.label = w == "calibration" ? "uncalibrated" : w == "calibration_scaled" ? "σ-scaled" : "aux";
    s.x = u[which]["mean_sigma"].get<std::vector<double>>();
    s.y = u[which]["mean_error"].get<std::vector<double>>();
    for (double v : s.x) top = std::max(top, v);
    for (double v : s.y) top = std::max(top, v);
    cal.push_back(std::move(s));
  }
  cal.push_back({"error = σ", {0, top}, {0, top}});
  write_svg_plot((fs::path(plot_dir) / "calibration.svg").string(),
                 "calibration: RMSE of the normalised pose against predicted σ (15 bins)",
                 "predicted σ (bin mean)", "RMSE (bin mean)", cal, false);
  Series by{"by predicted σ", u["rejection"]["fraction"].get<std::vector<double>>(),
            u["rejection"]["nmse"].get<std::vector<double>>()};
  Series random{"at random (mean)", by.x, u["rejection"]["nmse_random"].get<std::vector<double>>()};
  write_svg_plot((fs::path(plot_dir) / "rejection.svg").string(),
                 "rejection: nMSE of the test volumes kept, the largest σ rejected first",
                 "fraction of test volumes rejected", "nMSE of the kept", {by, random}, false);
  return u;
}

namespace {
double percentile90(std::vector<double> v) {
  return quantile(std::move(v), 0.9, QuantileRule::InvertedCdf);
}
// RFC 4180: quoted when it holds a comma, quote or line break
std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\r\n") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
  return q + "\"";
}
}  // namespace

nlohmann::json write_predictions_csv(const std::string& path, const std::vector<int64_t>& idx,
                                     const Eigen::MatrixXd& pred, const Eigen::MatrixXd& truth,
                                     const std::set<int64_t>& failed,
                                     const Eigen::MatrixXd& variances) {
  const bool sd = variances.rows() == pred.rows() && variances.cols() == 6 && pred.rows() > 0;
  std::string csv =
      "index,t_x_mm,t_y_mm,t_z_mm,theta_x_deg,theta_y_deg,theta_z_deg,pred_t_x_mm,pred_t_y_mm,pred_"
      "t_z_mm,"
      "pred_theta_x_deg,pred_theta_y_deg,pred_theta_z_deg,position_error_um,largest_angle_error_"
      "deg,failed";
  csv +=
      sd ? ",sd_t_x_mm,sd_t_y_mm,sd_t_z_mm,sd_theta_x_deg,sd_theta_y_deg,sd_theta_z_deg\n" : "\n";
  std::vector<double> pos, ang;
  for (Eigen::Index i = 0; i < pred.rows(); ++i) {
    pos.push_back((pred.row(i).head<3>() - truth.row(i).head<3>()).norm() * 1000);
    ang.push_back((pred.row(i).tail<3>() - truth.row(i).tail<3>()).cwiseAbs().maxCoeff());
    csv += fmt::format("{}", idx[static_cast<size_t>(i)]);
    for (int k = 0; k < 6; ++k) csv += fmt::format(",{:.6f}", truth(i, k));
    for (int k = 0; k < 6; ++k) csv += fmt::format(",{:.6f}", pred(i, k));
    csv += fmt::format(",{:.3f},{:.5f},{}", pos.back(), ang.back(),
                       failed.count(idx[static_cast<size_t>(i)]) ? 1 : 0);
    if (sd)
      for (int k = 0; k < 6; ++k) csv += fmt::format(",{:.6g}", std::sqrt(variances(i, k)));
    csv += "\n";
  }
  write_text_atomic(path, csv);
  return {{"volumes", pos.size()},
          {"median_position_error_um", median(pos)},
          {"p90_position_error_um", percentile90(pos)},
          {"median_largest_angle_error_deg", median(ang)},
          {"p90_largest_angle_error_deg", percentile90(ang)},
          {"file", fs::path(path).filename().string()}};
}

std::string files_csv(const Dataset& d) {
  std::vector<std::string> split(static_cast<size_t>(d.size()), "none");
  for (const char* name : {"train", "val", "test"})
    for (auto i : d.split(name)) split[static_cast<size_t>(i)] = name;
  const auto& files = d.source_files();
  std::string csv = files.empty() ? "index,split\n" : "index,split,source_file\n";
  for (int64_t i = 0; i < d.size(); ++i) {
    csv += fmt::format("{},{}", i, split[static_cast<size_t>(i)]);
    if (!files.empty()) csv += "," + csv_field(files[static_cast<size_t>(i)]);
    csv += "\n";
  }
  return csv;
}

nlohmann::json dataset_record(const Dataset& d, const std::string& path) {
  nlohmann::json splits = nlohmann::json::object();
  for (const char* name : {"train", "val", "test"}) splits[name] = d.split(name).size();
  nlohmann::json j{{"path", fs::absolute(path).string()},
                   {"marker", d.meta().marker},
                   {"volumes", d.size()},
                   {"content_hash", dataset_content_hash(d)},
                   {"source", d.meta().source},
                   {"split", splits},
                   {"shape", d.meta().shape}};
  if (!d.source_files().empty()) {
    j["first_file"] = d.source_files().front();
    j["last_file"] = d.source_files().back();
  }
  return j;
}

nlohmann::json write_files_csv(const Dataset& d, const std::string& dir) {
  const std::string csv = files_csv(d);
  write_text_atomic((fs::path(dir) / "files.csv").string(), csv);
  return {{"file", "files.csv"},
          {"hash", fmt::format("{:016x}", stable_hash(csv))},
          {"names_recorded", !d.source_files().empty()}};
}

void print_per_volume(const nlohmann::json& v) {
  fmt::print(
      "  per volume   median position error {:.1f} µm (90 %: {:.1f}), median largest angle error "
      "{:.3f}° (90 %: {:.3f}); {}\n",
      v["median_position_error_um"].get<double>(), v["p90_position_error_um"].get<double>(),
      v["median_largest_angle_error_deg"].get<double>(),
      v["p90_largest_angle_error_deg"].get<double>(), v.value("file", std::string()));
}

namespace {
// The uncertainty figures of a cell's test predictions (`pred`: the poses
// scored, `p` their variances and kind), σ scaling fitted on the validation
// split's predictions from `predict` (never the test split's).
nlohmann::json test_uncertainty(
    const Dataset& d, const Eigen::MatrixXd& pred, const Predictions& p,
    const Eigen::MatrixXd& truth, const Eigen::VectorXd& label_max, const std::string& dir,
    const std::function<Predictions(const std::vector<int64_t>&)>& predict) {
  std::optional<UncertainSet> cal;
  if (const auto& val = d.split("val"); !val.empty()) {
    const Predictions vp = predict(val);
    cal = UncertainSet{vp.poses, vp.variances, select_rows(d.poses(), val)};
  }
  return uncertainty_figures({pred, p.variances, truth}, cal, label_max, p.uncertainty, dir);
}
}  // namespace

CellOutcome CellOutcome::from_json(const nlohmann::json& m, const std::string& where) {
  CellOutcome o;
  o.file = m;
  if (!m.is_object()) throw InputError(fmt::format("'{}' is not a metrics.json object", where));
  o.status = m.value("status", "failed");
  o.evaluated = m.contains("metrics");
  if (m.contains("dataset") && m["dataset"].is_object()) o.dataset = m["dataset"];
  if (o.ok()) {
    if (m.contains("metrics"))
      o.metrics = cell_metrics_from_json(m.at("metrics"), where + ": metrics");
    o.summary = m.value("summary", nlohmann::json());
  } else {
    o.error = m.value("error", "failed");
  }
  return o;
}

CellOutcome run_cell(const CellRequest& r) {
  fs::create_directories(r.out_dir);
  if (!r.resume && (fs::exists(fs::path(r.out_dir) / "checkpoint-0.pt") ||
                    fs::exists(fs::path(r.out_dir) / "metrics.json")))
    throw InputError(fmt::format(
        "'{}' already holds a run: add --resume to continue it, or choose another --out",
        r.out_dir));
  const std::shared_ptr<const Dataset> data = r.data ? r.data : Dataset::open(r.dataset);
  if (r.require_test && data->split("test").empty())
    throw InputError(fmt::format(
        "dataset '{}' has an empty test split: nothing to evaluate a cell on (give the dataset "
        "test volumes)",
        r.dataset));
  const std::shared_ptr<Method> method =
      r.built ? r.built
              : std::shared_ptr<Method>(make_method(
                    r.method.empty() ? default_method_name() : r.method, r.method_params));
  const auto names = method->network_names();
  FitContext ctx;
  ctx.data = data;
  ctx.train = r.train;
  ctx.work_dir = r.out_dir;
  ctx.resume = r.resume;
  std::vector<EpochRecord> curve;
  ctx.on_epoch = [&](const EpochRecord& e) {
    curve.push_back(e);
    if (r.on_epoch) r.on_epoch(e);
    if (r.print_epochs) {
      fmt::print("network {} epoch {:>4}: train {:.5g}  val {:.5g}  lr {:.3g}  ({:.1f}s{})\n",
                 e.network, e.epoch, e.train_loss, e.val_loss, e.lr, e.seconds,
                 e.rss_mib > 0 ? fmt::format(", RSS {:.0f} MiB", e.rss_mib) : std::string());
      std::fflush(stdout);
    } else if (log_line_due()) {
      // A suite's cell in a log: a line between epochs too, when one is due,
      // so that short epochs (no line inside them) still show progress.
      double best = e.val_loss;
      int64_t best_epoch = e.epoch;
      for (const auto& c : curve)
        if (c.network == e.network && c.val_loss < best) best = c.val_loss, best_epoch = c.epoch;
      fmt::print(
          "    network {} ({}) epoch {} of at most {}: train {:.5g}, val {:.5g} (best {:.5g}, "
          "epoch {}), lr {:.3g}, {:.1f} s this epoch\n",
          e.network,
          e.network < static_cast<int64_t>(names.size()) ? names[static_cast<size_t>(e.network)]
                                                         : "?",
          e.epoch, r.train.max_epochs, e.train_loss, e.val_loss, best, best_epoch, e.lr, e.seconds);
      std::fflush(stdout);
    }
    write_curves(r.out_dir, curve, names);
  };
  ctx.log = [&](const std::string& line) {
    fmt::print("{}{}\n", r.print_epochs ? "" : "    ", line);
    std::fflush(stdout);
  };
  nlohmann::json out{
      {"schema_version", 2},
      {"kind", "octbench.metrics"},
      {"provenance", provenance(at::get_num_threads(), r.train.seed, r.train.device)},
      {"dataset", dataset_record(*data, r.dataset)},
      {"method", method->config()},
      {"training", r.train.to_json()}};
  out["dataset"]["files"] = write_files_csv(*data, r.out_dir);
  const std::string metrics_path = (fs::path(r.out_dir) / "metrics.json").string();
  try {
    // a suite's cell: the trainer's lines indented under the cell's name, as ctx.log's are
    const LogPrefix indent(r.print_epochs ? "" : "    ");
    method->fit(ctx);
  } catch (const TrainingDiverged& e) {
    out["status"] = "failed";
    out["error"] = e.what();
    write_text_atomic(metrics_path, out.dump(2) + "\n");
    return CellOutcome::from_json(out, metrics_path);
  }
  method->save((fs::path(r.out_dir) / "model").string());
  const auto& test = data->split("test");
  if (test.empty()) {  // only when !require_test: the model is the result
    out["status"] = "ok";
    out["evaluated"] = false;
    out["summary"] = method->training_summary();
    write_text_atomic(metrics_path, out.dump(2) + "\n");
    return CellOutcome::from_json(out, metrics_path);
  }
  const Predictions predictions = method->predict(*data, test);
  Eigen::MatrixXd pred = predictions.poses;
  out["status"] = "ok";
  out["split"] = "test";
  out["summary"] = method->training_summary();
  const Eigen::MatrixXd truth = select_rows(data->poses(), test);
  // Fault injection, for testing what watches results (the nightly regression detector,
  // docs/nightly.md): every prediction's error times k, so every MAE times k exactly.
  if (const char* f = std::getenv("OCTBENCH_FAULT_ERROR_SCALE"); f && *f) {
    char* end = nullptr;
    const double k = std::strtod(f, &end);
    if (*end != '\0' || !(k > 0) || !std::isfinite(k))
      throw InputError(fmt::format(
          "OCTBENCH_FAULT_ERROR_SCALE='{}' must be a positive number (unset it to run normally)",
          f));
    pred = truth + (pred - truth) * k;
    out["fault_injection"] = {{"error_scale", k}};
    fmt::print(
        "    fault injection: OCTBENCH_FAULT_ERROR_SCALE={}: every prediction error times {}\n", f,
        k);
  }
  const Eigen::VectorXd label_max =
      r.label_max.size() == 6 ? r.label_max : label_maxima(data->poses());
  out["metrics"] = evaluate_poses(pred, truth, label_max);
  if (predictions.variances.size())
    out["metrics"]["uncertainty"] = test_uncertainty(
        *data, pred, predictions, truth, label_max, r.out_dir,
        [&](const std::vector<int64_t>& val) { return method->predict(*data, val); });
  // volumes the method could not predict (predicted as its fallback, counted in every metric)
  std::set<int64_t> failed;
  nlohmann::json failed_json = nlohmann::json::array();
  for (const auto& f : predictions.failures) {
    failed.insert(f.index);
    failed_json.push_back({{"index", f.index}, {"reason", f.reason}});
  }
  out["per_volume"] = write_predictions_csv((fs::path(r.out_dir) / "predictions.csv").string(),
                                            test, pred, truth, failed, predictions.variances);
  // a method that can fail says so even with 0 failures (its details are set)
  if (!predictions.failures.empty() || !predictions.details.empty()) {
    nlohmann::json report = predictions.details;
    report["failures"] = predictions.failures.size();
    report["failed"] = failed_json;
    out["metrics"]["failures"] = predictions.failures.size();
    out["prediction"] = report;
  }
  write_text_atomic(metrics_path, out.dump(2) + "\n");
  return CellOutcome::from_json(out, metrics_path);
}

CellOutcome run_ensemble_cell(const EnsembleRequest& r) {
  fs::create_directories(r.out_dir);
  const std::shared_ptr<const Dataset> data = r.data ? r.data : Dataset::open(r.dataset);
  const auto& test = data->split("test");
  if (test.empty())
    throw InputError(fmt::format(
        "dataset '{}' has an empty test split: nothing to evaluate an ensemble on", r.dataset));
  std::vector<std::unique_ptr<Method>> members;
  nlohmann::json names = nlohmann::json::array(), configs = nlohmann::json::array();
  double seconds = 0;
  for (const auto& m : r.members) {
    const fs::path model = fs::path(m) / "model";
    if (!fs::exists(model / "method.json"))
      throw InputError(fmt::format("ensemble member '{}' has no trained model ({} is missing)", m,
                                   (model / "method.json").string()));
    members.push_back(load_trained_method(m));
    names.push_back(fs::path(m).filename().string());
    configs.push_back(members.back()->config());
    // the members' training time, which the ensemble's result rests on
    const auto mj = read_json_or_null((fs::path(m) / "metrics.json").string());
    if (mj.is_object() && mj.contains("summary") && mj["summary"].is_object())
      seconds += mj["summary"].value("seconds", 0.0);
  }
  auto predict = [&](const std::vector<int64_t>& idx) {
    std::vector<Predictions> p;
    for (auto& m : members) p.push_back(m->predict(*data, idx));
    return combine_ensemble(p);
  };
  const Predictions pred = predict(test);
  const Eigen::MatrixXd truth = select_rows(data->poses(), test);
  const Eigen::VectorXd label_max =
      r.label_max.size() == 6 ? r.label_max : label_maxima(data->poses());
  nlohmann::json out{
      {"schema_version", 2},
      {"kind", "octbench.metrics"},
      {"provenance", provenance(at::get_num_threads(), 0, "cpu")},
      {"dataset", dataset_record(*data, r.dataset)},
      {"method", configs.front()},
      {"ensemble", {{"members", names}, {"methods", configs}}},
      {"status", "ok"},
      {"split", "test"},
      {"summary", {{"ensemble_members", members.size()}, {"members_seconds", seconds}}}};
  out["dataset"]["files"] = write_files_csv(*data, r.out_dir);
  out["metrics"] = evaluate_poses(pred.poses, truth, label_max);
  out["metrics"]["uncertainty"] =
      test_uncertainty(*data, pred.poses, pred, truth, label_max, r.out_dir, predict);
  std::set<int64_t> failed;
  for (const auto& f : pred.failures) failed.insert(f.index);
  if (!pred.failures.empty()) out["metrics"]["failures"] = pred.failures.size();
  out["per_volume"] = write_predictions_csv((fs::path(r.out_dir) / "predictions.csv").string(),
                                            test, pred.poses, truth, failed, pred.variances);
  const std::string metrics_path = (fs::path(r.out_dir) / "metrics.json").string();
  write_text_atomic(metrics_path, out.dump(2) + "\n");
  return CellOutcome::from_json(out, metrics_path);
}

}  // namespace octb
