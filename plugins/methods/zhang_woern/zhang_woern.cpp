// Method "zhang_woern": the classical baseline after Zhang & Wörn (2014):
// surface (and interface) points per A-scan, rigid registration to the
// marker's model or to a reference acquisition of known pose, and the
// hexapod-to-OCT transform calibrated on the training split (docs/baseline.md).
#include <fmt/format.h>
#include <omp.h>
#include <torch/torch.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <limits>
#include <optional>

#include "feature_registration.h"
#include "marker_model.h"
#include "octbench/atomic_file.h"
#include "octbench/dataset.h"
#include "octbench/error.h"
#include "octbench/evaluation.h"
#include "octbench/method.h"

namespace fs = std::filesystem;

namespace octb {
namespace {

using Pose6 = Eigen::Matrix<double, 6, 1>;

struct Registered {
  bool ok = false;
  std::string reason;
  Eigen::Isometry3d ref_to_volume =
      Eigen::Isometry3d::Identity();  // A: reference -> this volume (OCT frame)
  double rms_mm = 0;
  int64_t points = 0, iterations = 0;
  Eigen::Isometry3d model_to_oct = Eigen::Isometry3d::Identity();  // model reference only
  bool model_fit_skipped = false;  // model reference: too few top-face points, ICP's pose kept
  int64_t surface_points = 0;      // model reference: top-face points in the fit
};

// Fewer top-face points than this: the model fit is skipped and ICP's pose kept.
constexpr size_t kModelFitMinPoints = 10;

class ZhangWoern : public Method {
 public:
  explicit ZhangWoern(const Params& p) { set(p); }

  static std::string help() {
    return "classical baseline: per-A-scan surface points, registration to the marker's model "
           "(markers A, B) or by ICP to a reference volume, hexapod-to-OCT calibration";
  }
  static std::vector<ParamSpec> params() {
    return {ParamSpec::real("threshold_k", 8, 1, 100,
                            "feature threshold: noise median + k robust sigmas"),
            ParamSpec::real("min_contrast", 25, 1, 250,
                            "feature threshold: at least median + this many grey levels"),
            ParamSpec::integer("max_peaks", 1, 1, 8,
                               "points per A-scan: 1 = surface, more = also interfaces"),
            ParamSpec::integer("densify", 4, 1, 16,
                               "reference surface points per A-scan pitch and axis"),
            ParamSpec::real("reject_k", 3, 1, 100,
                            "ICP outliers: farther than reject_k × the median distance ..."),
            ParamSpec::real("reject_floor_voxels", 1.0, 0.1, 100,
                            "... and than this many lateral voxels"),
            ParamSpec::integer("max_iterations", 150, 5, 1000, "ICP iterations"),
            ParamSpec::choice("icp", "point_to_point", {"point_to_point", "point_to_plane"},
                              "ICP error: point distances (Umeyama) or distances along the "
                              "reference's normals"),
            ParamSpec::choice("reference", "auto", {"auto", "scan", "model"},
                              "register to a reference scan, or to the marker's model (markers "
                              "A and B); auto: the model where the dataset's marker has one"),
            ParamSpec::integer("min_points", 30, 3, 1000000,
                               "fewer feature points: registration failure"),
            ParamSpec::real("max_rms_voxels", 2.0, 0.1, 100,
                            "RMS above this many lateral voxels: failure"),
            ParamSpec::integer("calibration_volumes", 600, 3, 1000000,
                               "training volumes used for the hexapod-to-OCT fit"),
            ParamSpec::real("max_contradiction", 0.25, 0, 1,
                            "model fit against the view: failure when more than this share of "
                            "the A-scans under its top show nothing, or of the top-face points "
                            "lie off it, or when it covers fewer A-scans than this share of the "
                            "top-face points; 1: no check")};
  }

  nlohmann::json config() const override {
    return {{"schema_version", 2}, {"method", "zhang_woern"}, {"params", params_json()}};
  }
  // In the paper's tables: its own column, on surface features, all six labels at once.
  static std::map<std::string, std::string> columns(const Params&) {
    return {{"architecture", "zhang_woern"}, {"representation", "features"}, {"split", "6d"}};
  }
  static bool seeded() { return false; }  // deterministic: one cell per configuration
  nlohmann::json training_summary() const override { return summary_; }

  void fit(const FitContext& ctx) override {
    const Dataset& d = *ctx.data;
    const auto& train = d.split("train");
    if (train.size() < 4)
      throw InputError(
          fmt::format("zhang_woern: dataset '{}' has fewer than 4 training volumes", d.path()));
    const auto t0 = std::chrono::steady_clock::now();
    shape_ = d.meta().shape;
    spacing_ = d.meta().spacing_mm;
    // reference: of the 16 training volumes closest to the centre of the pose
    // range, the one with the most feature points (a full view of the marker)
    const Eigen::MatrixXd& poses = d.poses();
    Eigen::VectorXd lo = poses.colwise().minCoeff().transpose(),
                    hi = poses.colwise().maxCoeff().transpose();
    Eigen::VectorXd centre = 0.5 * (lo + hi), range = 0.5 * (hi - lo);
    for (Eigen::Index k = 0; k < 6; ++k)
      if (range(k) == 0) range(k) = 1;
    std::vector<std::pair<double, int64_t>> near;
    for (auto i : train)
      near.emplace_back((poses.row(i).transpose() - centre).cwiseQuotient(range).squaredNorm(), i);
    std::sort(near.begin(), near.end());
    near.resize(std::min<size_t>(near.size(), 16));
    choose_model(d);
    PointCloud ref;
    std::vector<double> depth;
    std::vector<int8_t> ref_status;
    NoiseFloor ref_noise;
    torch::Tensor ref_volume;
    for (const auto& [dist, i] : near) {
      auto vol = d.volume(i);
      std::vector<double> dm;
      std::vector<int8_t> status;
      NoiseFloor nf;
      PointCloud pts =
          extract_features(vol.data_ptr<uint8_t>(), shape_, spacing_, features_, &nf, &dm, &status);
      if (pts.size() > ref.size()) {
        ref = std::move(pts);
        depth = std::move(dm);
        ref_status = std::move(status);
        ref_noise = nf;
        ref_volume = vol;
        ref_index_ = i;
      }
    }
    ref_pose_ = poses.row(ref_index_).transpose();
    if (static_cast<int64_t>(ref.size()) < min_points_)
      throw InputError(fmt::format(
          "zhang_woern: the reference volume {} of '{}' has only {} feature points (need {}): "
          "lower threshold_k or min_contrast",
          ref_index_, d.path(), ref.size(), min_points_));
    auto dense = densify_surface(depth, shape_[1], shape_[2], spacing_, densify_, 3 * spacing_[1]);
    ref.insert(ref.end(), dense.begin(), dense.end());
    set_reference(std::move(ref));
    if (model_)
      fit_reference_model(marker_view(ref_volume.data_ptr<uint8_t>(), shape_, spacing_, depth,
                                      ref_status, ref_noise.median, acquired_per_stored(d)),
                          d.path());

    // calibration: register training volumes, solve A X = X B
    std::vector<int64_t> cal;
    const size_t step =
        std::max<size_t>(1, train.size() / static_cast<size_t>(calibration_volumes_));
    for (size_t k = 0; k < train.size() && static_cast<int64_t>(cal.size()) < calibration_volumes_;
         k += step)
      if (train[k] != ref_index_) cal.push_back(train[k]);
    auto regs = register_all(d, cal);
    int64_t failed = 0, outliers = 0;
    std::vector<size_t> used;
    for (size_t k = 0; k < cal.size(); ++k) {
      if (regs[k].ok)
        used.push_back(k);
      else
        ++failed;
    }
    if (used.size() < 3)
      throw InputError(
          fmt::format("zhang_woern: only {} of {} calibration volumes of '{}' registered; "
                      "check the feature thresholds",
                      used.size(), cal.size(), d.path()));
    if (model_)
      outliers = calibrate_model(regs, used, cal, poses);
    else
      outliers = calibrate_scan(regs, used, cal, poses);
    fitted_ = true;
    // training-split error of the calibrated model (what the calibration explains)
    Eigen::MatrixXd pred(static_cast<Eigen::Index>(used.size()), 6),
        truth(static_cast<Eigen::Index>(used.size()), 6);
    for (size_t k = 0; k < used.size(); ++k) {
      pred.row(static_cast<Eigen::Index>(k)) = to_pose(regs[used[k]]).transpose();
      truth.row(static_cast<Eigen::Index>(k)) = poses.row(cal[used[k]]);
    }
    mean_pose_ = select_rows(poses, train).colwise().mean().transpose();
    const double secs =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const double pos_mae =
        ((pred.leftCols(3) - truth.leftCols(3)).cwiseAbs().rowwise().mean()).mean() * 1000;
    const double ori_mae =
        ((pred.rightCols(3) - truth.rightCols(3)).cwiseAbs().rowwise().mean()).mean();
    summary_ = {{"reference_index", ref_index_},
                {"reference_points", reference_->points().size()},
                {"calibration_volumes", cal.size()},
                {"calibration_failures", failed},
                {"calibration_outliers", outliers},
                {"calibration_position_mae_um", pos_mae},
                {"calibration_orientation_mae_deg", ori_mae},
                {"fit_seconds", secs},
                {"ms_per_volume", 1000 * secs / static_cast<double>(cal.size() + 1)},
                {"hexapod_to_oct", iso_json(x_)},
                {"reference", model_ ? "model of marker " + marker_ : std::string("scan")}};
    if (model_) summary_["reference_model_fit"] = ref_fit_;
    // No on_epoch: a registration has no training curve (a one-point chart
    // said nothing); the calibration error is in the summary above.
  }

  Predictions predict(const Dataset& d, const std::vector<int64_t>& idx) override {
    if (!fitted_) throw Error("zhang_woern: predict() before fit() or load()");
    if (d.meta().shape != shape_)
      throw InputError(fmt::format(
          "zhang_woern: dataset '{}' has volumes {}×{}×{}, the model was fitted on {}×{}×{}",
          d.path(), d.meta().shape[0], d.meta().shape[1], d.meta().shape[2], shape_[0], shape_[1],
          shape_[2]));
    if (model_ && d.meta().marker != marker_)
      throw InputError(fmt::format(
          "zhang_woern: dataset '{}' shows marker '{}', the model was fitted to marker {}",
          d.path(), d.meta().marker, marker_));
    auto regs = register_all(d, idx);
    Predictions out;
    out.poses.resize(static_cast<Eigen::Index>(idx.size()), 6);
    std::map<std::string, int64_t> reasons;
    for (size_t k = 0; k < idx.size(); ++k) {
      if (regs[k].ok) {
        out.poses.row(static_cast<Eigen::Index>(k)) = to_pose(regs[k]).transpose();
      } else {
        // a failed registration predicts the training mean pose and is counted, never dropped
        out.poses.row(static_cast<Eigen::Index>(k)) = mean_pose_.transpose();
        out.failures.push_back({idx[k], regs[k].reason});
        ++reasons[regs[k].reason.substr(0, regs[k].reason.find(':'))];
      }
    }
    int64_t skipped = 0;
    for (const auto& r : regs) skipped += r.ok && r.model_fit_skipped;
    out.details = {{"volumes", idx.size()},
                   {"model_fits_skipped", skipped},
                   {"reasons", reasons},
                   {"ms_per_volume", last_ms_per_volume_},
                   {"fallback", "training mean pose"}};
    return out;
  }

  void save(const std::string& dir) const override {
    fs::create_directories(dir);
    nlohmann::json j = config();
    PointCloud pts = reference_->points();
    std::vector<double> flat;
    flat.reserve(pts.size() * 3);
    for (const auto& p : pts) flat.insert(flat.end(), {p.x(), p.y(), p.z()});
    j["shape"] = shape_;
    j["spacing_mm"] = spacing_;
    j["reference_index"] = ref_index_;
    j["reference_pose"] = std::vector<double>(ref_pose_.data(), ref_pose_.data() + 6);
    j["mean_pose"] = std::vector<double>(mean_pose_.data(), mean_pose_.data() + 6);
    j["hexapod_to_oct"] = iso_json(x_);
    j["reference_points"] = flat;
    j["marker_model"] = model_ ? marker_ : std::string();
    if (model_) {
      j["reference_model_to_oct"] = iso_json(ref_model_);
      j["marker_to_platform"] = iso_json(y_);
    }
    write_text_atomic((fs::path(dir) / "method.json").string(), j.dump() + "\n");
  }

  void load(const std::string& dir) override {
    std::ifstream f(fs::path(dir) / "method.json");
    if (!f) throw InputError(fmt::format("model '{}': method.json is missing", dir));
    auto j = nlohmann::json::parse(f, nullptr, false);
    if (j.is_discarded() || j.value("method", "") != "zhang_woern")
      throw InputError(fmt::format("model '{}': method.json is not a zhang_woern model", dir));
    try {
      std::map<std::string, ParamValue> given;
      for (const auto& [k, v] : j.at("params").items()) {
        if (v.is_string())
          given[k] = ParamValue(v.get<std::string>());
        else if (v.is_boolean())
          given[k] = ParamValue(v.get<bool>());
        else if (v.is_number_integer())
          given[k] = ParamValue(v.get<int64_t>());
        else
          given[k] = ParamValue(v.get<double>());
      }
      set(resolve_params_or_throw(params(), given, "zhang_woern model '" + dir + "'"));
      shape_ = j.at("shape");
      spacing_ = j.at("spacing_mm");
      ref_index_ = j.at("reference_index");
      auto rp = j.at("reference_pose").get<std::vector<double>>(),
           mp = j.at("mean_pose").get<std::vector<double>>();
      for (int k = 0; k < 6; ++k) {
        ref_pose_(k) = rp.at(static_cast<size_t>(k));
        mean_pose_(k) = mp.at(static_cast<size_t>(k));
      }
      auto m = j.at("hexapod_to_oct").get<std::vector<double>>();
      x_.matrix() = Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(m.data());
      auto flat = j.at("reference_points").get<std::vector<double>>();
      PointCloud pts;
      for (size_t k = 0; k + 2 < flat.size(); k += 3)
        pts.emplace_back(flat[k], flat[k + 1], flat[k + 2]);
      set_reference(std::move(pts));
      marker_ = j.value("marker_model", std::string());
      model_.reset();
      if (!marker_.empty()) {
        model_ = MarkerModel::builtin(marker_);
        if (!model_)
          throw InputError(
              fmt::format("model '{}': no built-in model of marker '{}'", dir, marker_));
        auto r = j.at("reference_model_to_oct").get<std::vector<double>>();
        ref_model_.matrix() =
            Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(r.data());
        auto y = j.at("marker_to_platform").get<std::vector<double>>();
        y_.matrix() = Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(y.data());
      }
    } catch (const nlohmann::json::exception& e) {
      throw InputError(fmt::format("model '{}': method.json is incomplete ({})", dir, e.what()));
    }
    fitted_ = true;
  }

 private:
  FeatureOptions features_;
  IcpOptions icp_;
  int64_t densify_ = 4, min_points_ = 30, calibration_volumes_ = 600;
  double max_rms_voxels_ = 2, reject_floor_voxels_ = 1, max_contradiction_ = 0.25;
  std::array<int64_t, 3> shape_{0, 0, 0};
  std::array<double, 3> spacing_{0, 0, 0};
  int64_t ref_index_ = -1;
  Pose6 ref_pose_ = Pose6::Zero(), mean_pose_ = Pose6::Zero();
  Eigen::Isometry3d x_ = Eigen::Isometry3d::Identity();  // hexapod -> OCT
  Eigen::Isometry3d y_ =
      Eigen::Isometry3d::Identity();  // model -> hexapod platform (model reference)
  std::unique_ptr<FixedCloud> reference_;
  std::string reference_mode_ = "auto", marker_;
  std::optional<MarkerModel> model_;  // set: register through the marker's model
  Eigen::Isometry3d ref_model_ = Eigen::Isometry3d::Identity();  // model -> reference volume
  nlohmann::json ref_fit_ = nlohmann::json::object();
  bool fitted_ = false;
  double last_ms_per_volume_ = 0;
  nlohmann::json summary_ = nlohmann::json::object();

  void set(const Params& p) {
    features_.threshold_k = p.get_real("threshold_k");
    features_.min_contrast = p.get_real("min_contrast");
    features_.max_peaks = p.get_int("max_peaks");
    densify_ = p.get_int("densify");
    icp_.reject_k = p.get_real("reject_k");
    reject_floor_voxels_ = p.get_real("reject_floor_voxels");
    icp_.max_iterations = p.get_int("max_iterations");
    icp_.point_to_plane = p.get_string("icp") == "point_to_plane";
    reference_mode_ = p.get_string("reference");
    min_points_ = p.get_int("min_points");
    max_rms_voxels_ = p.get_real("max_rms_voxels");
    calibration_volumes_ = p.get_int("calibration_volumes");
    max_contradiction_ = p.get_real("max_contradiction");
  }
  nlohmann::json params_json() const {
    return {{"threshold_k", features_.threshold_k},
            {"min_contrast", features_.min_contrast},
            {"max_peaks", features_.max_peaks},
            {"densify", densify_},
            {"reject_k", icp_.reject_k},
            {"reject_floor_voxels", reject_floor_voxels_},
            {"max_iterations", icp_.max_iterations},
            {"icp", icp_.point_to_plane ? "point_to_plane" : "point_to_point"},
            {"reference", reference_mode_},
            {"min_points", min_points_},
            {"max_rms_voxels", max_rms_voxels_},
            {"calibration_volumes", calibration_volumes_},
            {"max_contradiction", max_contradiction_}};
  }
  static std::vector<double> iso_json(const Eigen::Isometry3d& t) {
    Eigen::Matrix<double, 4, 4, Eigen::RowMajor> m = t.matrix();
    return std::vector<double>(m.data(), m.data() + 16);
  }
  void set_reference(PointCloud pts) { reference_ = std::make_unique<FixedCloud>(std::move(pts)); }

  // Reference scan: A_i X = X B_i with A_i reference -> volume i (OCT frame) and
  // B_i = H_i H_ref⁻¹, then once more without pairs above 3× the median residual.
  int64_t calibrate_scan(const std::vector<Registered>& regs, const std::vector<size_t>& used,
                         const std::vector<int64_t>& cal, const Eigen::MatrixXd& poses) {
    std::vector<Eigen::Isometry3d> a, b;
    const Eigen::Isometry3d href_inv = pose_to_isometry(ref_pose_).inverse();
    for (size_t k : used) {
      a.push_back(regs[k].ref_to_volume);
      b.push_back(pose_to_isometry(poses.row(cal[k]).transpose()) * href_inv);
    }
    x_ = solve_ax_xb(a, b);
    std::vector<double> res(a.size());
    for (size_t k = 0; k < a.size(); ++k)
      res[k] = residual(x_.inverse() * a[k] * x_ * b[k].inverse());
    const size_t n = a.size();
    keep_inliers(res, a, b);
    if (a.size() >= 3) x_ = solve_ax_xb(a, b);
    return static_cast<int64_t>(n - a.size());
  }
  // Marker model: T_i = X H_i Y with T_i the model's pose in volume i, then
  // once more without pairs above 3× the median residual.
  int64_t calibrate_model(const std::vector<Registered>& regs, const std::vector<size_t>& used,
                          const std::vector<int64_t>& cal, const Eigen::MatrixXd& poses) {
    // calibrate on well-seen volumes (min_points top-face points) where there are enough
    std::vector<size_t> good;
    for (size_t k : used)
      if (regs[k].surface_points >= min_points_) good.push_back(k);
    if (good.size() < 3) good = used;
    std::vector<Eigen::Isometry3d> t, h;
    for (size_t k : good) {
      t.push_back(regs[k].model_to_oct);
      h.push_back(pose_to_isometry(poses.row(cal[k]).transpose()));
    }
    std::tie(x_, y_) = solve_ax_yb(t, h);
    std::vector<double> res(t.size());
    for (size_t k = 0; k < t.size(); ++k) res[k] = residual(t[k].inverse() * x_ * h[k] * y_);
    keep_inliers(res, t, h);
    if (t.size() >= 3) std::tie(x_, y_) = solve_ax_yb(t, h);
    return static_cast<int64_t>(used.size() - t.size());
  }
  // Keeps the pairs whose residual is at most 3× the median residual.
  static void keep_inliers(const std::vector<double>& res, std::vector<Eigen::Isometry3d>& a,
                           std::vector<Eigen::Isometry3d>& b) {
    const double cut = 3 * median_of(res);
    size_t kept = 0;
    for (size_t k = 0; k < res.size(); ++k)
      if (res[k] <= cut) {
        a[kept] = a[k];
        b[kept] = b[k];
        ++kept;
      }
    a.resize(kept);
    b.resize(kept);
  }
  // hexapod pose of a registered volume: H = X⁻¹ T Y⁻¹ (model) or H = X⁻¹ A X H_ref (scan)
  Pose6 to_pose(const Registered& r) const {
    if (model_) return isometry_to_pose(x_.inverse() * r.model_to_oct * y_.inverse());
    return isometry_to_pose(x_.inverse() * r.ref_to_volume * x_ * pose_to_isometry(ref_pose_));
  }
  // calibration residual of one pair: position (mm) + orientation (rad) of the misfit
  static double residual(const Eigen::Isometry3d& e) {
    return e.translation().norm() + Eigen::AngleAxisd(e.linear()).angle();
  }

  // reference = "model": is there a model of the dataset's marker?
  void choose_model(const Dataset& d) {
    model_.reset();
    marker_.clear();
    if (reference_mode_ == "scan") return;
    model_ = MarkerModel::builtin(d.meta().marker);
    if (model_) {
      marker_ = d.meta().marker;
    } else if (reference_mode_ == "model") {
      throw InputError(fmt::format(
          "zhang_woern: reference = \"model\" needs a marker with a built-in model (A, B); "
          "dataset '{}' has marker '{}': use reference = \"scan\"",
          d.path(), d.meta().marker));
    }
  }

  // The pose of the model in the reference volume: marker z up toward the
  // probe (OCT z is depth), centroids aligned, three starts about the marker's axis.
  void fit_reference_model(const MarkerView& view, const std::string& path) {
    if (view.surface.size() < static_cast<size_t>(min_points_))
      throw InputError(
          fmt::format("zhang_woern: the reference volume {} of '{}' shows too little of marker {} "
                      "for its model "
                      "({} surface points): use reference = \"scan\"",
                      ref_index_, path, marker_, view.surface.size()));
    Eigen::Vector3d seen = Eigen::Vector3d::Zero(), top = Eigen::Vector3d::Zero();
    for (const auto& p : view.surface) seen += p;
    seen /= static_cast<double>(view.surface.size());
    const auto& corners = model_->top_corners();
    for (const auto& c : corners) top += c;
    top /= static_cast<double>(std::max<size_t>(corners.size(), 1));
    const Eigen::Matrix3d flip = Eigen::Vector3d(1, -1, -1).asDiagonal();
    ModelFitResult best;
    best.cost = std::numeric_limits<double>::infinity();
    for (double yaw : {-12.0, 0.0, 12.0}) {
      Eigen::Isometry3d s = Eigen::Isometry3d::Identity();
      s.linear() =
          flip * Eigen::AngleAxisd(yaw * M_PI / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
      s.translation() = seen - s.linear() * top;
      ModelFitResult f = fit_marker_model(*model_, view, s, ModelFitOptions());
      if (f.cost < best.cost) best = f;
    }
    ref_model_ = best.model_to_oct;
    ref_fit_ = {{"surface_points", view.surface.size()},
                {"outline_points", view.outline.size()},
                {"surface_rms_um", best.surface_rms_mm * 1000},
                {"outline_rms_um", best.outline_rms_mm * 1000},
                {"iterations", best.iterations}};
  }

  // Acquired A-scans per stored one (y, x): from the simulator's record, else 1.
  static std::array<int64_t, 2> acquired_per_stored(const Dataset& d) {
    std::array<int64_t, 2> f{1, 1};
    const auto& src = d.meta().source;
    if (src.contains("acquisition") && src["acquisition"].is_array() &&
        src["acquisition"].size() == 3)
      for (int k = 0; k < 2; ++k) {
        const int64_t a = src["acquisition"][static_cast<size_t>(k + 1)].get<int64_t>(),
                      n = d.meta().shape[static_cast<size_t>(k + 1)];
        if (n > 0 && a >= n && a % n == 0) f[static_cast<size_t>(k)] = a / n;
      }
    return f;
  }

  Registered register_one(const uint8_t* v, std::array<int64_t, 2> per_stored) const {
    Registered r;
    std::vector<double> depth;
    std::vector<int8_t> status;
    NoiseFloor nf;
    PointCloud pts = extract_features(v, shape_, spacing_, features_, &nf,
                                      model_ ? &depth : nullptr, model_ ? &status : nullptr);
    r.points = static_cast<int64_t>(pts.size());
    if (r.points < min_points_) {
      r.reason = fmt::format("too few feature points: {} (need {})", r.points, min_points_);
      return r;
    }
    IcpOptions io = icp_;
    io.reject_floor_mm = reject_floor_voxels_ * std::max(spacing_[1], spacing_[2]);
    IcpResult icp = register_icp(pts, *reference_, io);
    r.rms_mm = icp.rms_mm;
    r.iterations = icp.iterations;
    const double max_rms = max_rms_voxels_ * std::max(spacing_[1], spacing_[2]);
    if (!icp.converged) {
      r.reason = fmt::format("no convergence: {} iterations, RMS {:.1f} µm", icp.iterations,
                             icp.rms_mm * 1000);
      return r;
    }
    if (!icp.plausible) {
      r.reason =
          fmt::format("implausible rotation: {:.1f}° from the reference (ambiguous partial view?)",
                      Eigen::AngleAxisd(icp.transform.linear()).angle() * 180 / M_PI);
      return r;
    }
    if (icp.rms_mm > max_rms) {
      r.reason =
          fmt::format("poor fit: RMS {:.1f} µm above {:.1f} µm", icp.rms_mm * 1000, max_rms * 1000);
      return r;
    }
    r.ok = true;
    r.ref_to_volume = icp.transform.inverse();  // ICP maps the volume onto the reference
    if (model_) {                               // refine: the model, started where ICP puts it
      MarkerView view = marker_view(v, shape_, spacing_, depth, status, nf.median, per_stored);
      // with max_peaks > 1, the deeper peaks (after the first-surface points) meet the cavities
      if (features_.max_peaks > 1) {
        const auto first = static_cast<std::ptrdiff_t>(
            std::count_if(depth.begin(), depth.end(), [](double z) { return std::isfinite(z); }));
        view.interfaces.assign(pts.begin() + first, pts.end());
      }
      r.model_to_oct = r.ref_to_volume * ref_model_;  // where ICP puts the model
      r.surface_points = static_cast<int64_t>(view.surface.size());
      if (view.surface.size() < kModelFitMinPoints) {
        r.model_fit_skipped = true;  // too little of the top for the fit: ICP's pose stands
        return r;
      }
      const ModelFitResult f = fit_marker_model(*model_, view, r.model_to_oct, ModelFitOptions());
      r.rms_mm = f.surface_rms_mm;
      if (f.surface_rms_mm > max_rms) {
        r.ok = false;
        r.reason = fmt::format("poor model fit: surface RMS {:.1f} µm above {:.1f} µm",
                               f.surface_rms_mm * 1000, max_rms * 1000);
        return r;
      }
      r.model_to_oct = f.model_to_oct;
      // a wrong fit of a partial view can have small residuals: check it against the whole view
      const FitCheck c = check_fit(*model_, view, f.model_to_oct);
      const std::string why = c.contradiction(max_contradiction_);
      if (!why.empty()) {
        r.ok = false;
        r.reason = "model fit contradicts the view: " + why;
      }
    }
    return r;
  }

  // Registers every volume; reads are sequential, registration runs on the
  // harness's threads. Each volume is independent, so results do not depend on
  // the thread count.
  std::vector<Registered> register_all(const Dataset& d, const std::vector<int64_t>& idx) {
    std::vector<Registered> out(idx.size());
    const auto t0 = std::chrono::steady_clock::now();
    const int64_t chunk = 64;
    const auto per_stored = acquired_per_stored(d);
    for (size_t start = 0; start < idx.size(); start += chunk) {
      const size_t end = std::min(idx.size(), start + chunk);
      std::vector<torch::Tensor> vols;
      for (size_t k = start; k < end; ++k) vols.push_back(d.volume(idx[k]));
#pragma omp parallel for schedule(dynamic) num_threads(std::max(1, at::get_num_threads()))
      for (int64_t k = static_cast<int64_t>(start); k < static_cast<int64_t>(end); ++k)
        out[static_cast<size_t>(k)] =
            register_one(vols[static_cast<size_t>(k) - start].data_ptr<uint8_t>(), per_stored);
    }
    last_ms_per_volume_ =
        idx.empty()
            ? 0
            : 1000 * std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() /
                  static_cast<double>(idx.size());
    return out;
  }
};

}  // namespace

OCTB_REGISTER_METHOD(ZhangWoern, "zhang_woern");

}  // namespace octb
