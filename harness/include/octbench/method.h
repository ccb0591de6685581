// Method plugins: a trainable pose predictor (a CNN built from an
// architecture and a representation, or a classical baseline).
#pragma once
#include <torch/torch.h>

#include <Eigen/Dense>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "octbench/registry.h"
#include "octbench/trainer.h"

namespace octb {

class Dataset;

/// What fit() gets: the dataset, training settings, a work folder for
/// checkpoints, whether to resume from them, and a per-epoch callback.
struct FitContext {
  std::shared_ptr<const Dataset> data;
  TrainOptions train;
  std::string work_dir;
  bool resume = false;
  std::function<void(const EpochRecord&)> on_epoch;
  /// One line for the user (what is being trained: input shape, parameter
  /// count, training-set size); may be empty.
  std::function<void(const std::string&)> log;
};

/// Contract: fit() is called once, on the dataset's training split (the
/// validation split may be used for model selection, never the test split).
/// predict() then returns [N, 6] poses in the hexapod frame: t_x, t_y, t_z in
/// mm, θ_x, θ_y, θ_z in degrees. save()/load() round-trip a fitted method.
class Method {
 public:
  virtual ~Method() = default;
  virtual void fit(const FitContext& ctx) = 0;
  virtual Eigen::MatrixXd predict(const Dataset& data, const std::vector<int64_t>& indices) = 0;
  virtual void save(const std::string& dir) const = 0;
  virtual void load(const std::string& dir) = 0;
  /// Configuration that identifies this method (for hashes and reports).
  virtual nlohmann::json config() const = 0;
  /// Training summary after fit() (epochs, timings, throughput); empty if not trained.
  virtual nlohmann::json training_summary() const { return nlohmann::json::object(); }
  /// About the last predict() call: volumes the method could not handle
  /// ({"failures": n, "failed": [{"index", "reason"}...]}); empty if none can fail.
  virtual nlohmann::json prediction_report() const { return nlohmann::json::object(); }
  /// Names of the networks fit() trains, in EpochRecord::network order
  /// ("position", "orientation", ...), for curves and logs; empty if none.
  virtual std::vector<std::string> network_names() const { return {}; }
  /// Saliency of volume `index`: the gradient of the summed outputs of
  /// network `network` (-1: all networks) with respect to the method's input
  /// (the representation, mean-subtracted), with guided backpropagation when
  /// `guided`. Returns {input, saliency}, both shaped like the input. Methods
  /// without a differentiable input throw InputError.
  virtual std::pair<torch::Tensor, torch::Tensor> saliency(const Dataset& data, int64_t index,
                                                           int64_t network, bool guided);
};

/// Creates a registered method from user-given parameters (validated).
std::unique_ptr<Method> make_method(const std::string& name,
                                    const std::map<std::string, ParamValue>& given = {});

/// Loads the fitted method of a run folder (RUN/model/method.json and what it
/// names), as written by `octbench train` or a suite cell. Bad input: InputError.
std::unique_ptr<Method> load_trained_method(const std::string& run_dir);

struct MethodEntry : EntryBase {
  std::function<std::unique_ptr<Method>(const Params&)> create;
};

Registry<MethodEntry>& methods();

}  // namespace octb

#define OCTB_REGISTER_METHOD(Type, key)                                                      \
  static const bool OCTB_UNIQUE(octb_method_registered_) = ::octb::methods().add_static([] { \
    ::octb::MethodEntry e;                                                                   \
    e.name = key;                                                                            \
    e.help = Type::help();                                                                   \
    e.params = Type::params();                                                               \
    e.create = [](const ::octb::Params& p) {                                                 \
      return std::unique_ptr<::octb::Method>(new Type(p));                                   \
    };                                                                                       \
    e.origin = OCTB_BUILTIN_ORIGIN;                                                          \
    return e;                                                                                \
  }())
