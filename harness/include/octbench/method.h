// Method plugins: a trainable pose predictor (a CNN built from an
// architecture and a representation, or a classical baseline).
#pragma once
#include <torch/torch.h>

#include <Eigen/Dense>
#include <array>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <type_traits>
#include <vector>

#include "octbench/registry.h"
#include "octbench/trainer.h"

namespace octb {

class Dataset;

/// The method of a suite's [[cells]] table that names none, and of `octbench train`.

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

/// A volume predict() could not handle (a registration that failed), with why.
struct PredictionFailure {
  int64_t index = 0;  // the dataset index of the volume
  std::string reason;
};

/// What predict() returns: a pose per volume asked for, and the volumes among
/// them the method could not handle. A failed volume still has a row (the
/// method's fallback, e.g. the training mean pose) and is counted in every
/// metric, never dropped.
struct Predictions {
  Eigen::MatrixXd poses;  // [N, 6], the order of the indices given
  /// A method with predictive uncertainty (cnn's `uncertainty`): the
  /// predicted variance of every pose component, [N, 6] in mm² and deg²,
  /// and how it was found ("gaussian", "mc_dropout", "gaussian+mc_dropout",
  /// "ensemble"). Empty otherwise.
  Eigen::MatrixXd variances;
  std::string uncertainty;
  std::vector<PredictionFailure> failures;
  /// Method-specific facts about this call (counts by reason, timing, the
  /// fallback), written to metrics.json's "prediction"; may stay empty.
  nlohmann::json details = nlohmann::json::object();
};

/// Contract: fit() is called once, on the dataset's training split (the
/// validation split may be used for model selection, never the test split).
/// predict() then returns [N, 6] poses in the hexapod frame (t_x, t_y, t_z in
/// mm, θ_x, θ_y, θ_z in degrees) with the volumes it could not handle.
/// save()/load() round-trip a fitted method.
class Method {
 public:
  virtual ~Method() = default;
  virtual void fit(const FitContext& ctx) = 0;
  virtual Predictions predict(const Dataset& data, const std::vector<int64_t>& indices) = 0;
  virtual void save(const std::string& dir) const = 0;
  virtual void load(const std::string& dir) = 0;
  /// Configuration that identifies this method (for hashes and reports):
  /// method_config(NAME, resolved parameters), plus anything else that identifies it.
  virtual nlohmann::json config() const = 0;
  /// Training summary after fit() (epochs, timings, throughput); empty if not trained.
  virtual nlohmann::json training_summary() const { return nlohmann::json::object(); }
  /// Names of the networks fit() trains, in EpochRecord::network order
  /// ("position", "orientation", ...), for curves and logs; empty if none.
  virtual std::vector<std::string> network_names() const { return {}; }
  /// Samples per second of the training fit() would do on volumes stored as
  /// `stored` {Z, Y, X} with settings `o`, timed as `t` says (trainer.h's
  /// time_training_steps, on random inputs of the shape fit() would see):
  /// what `run --jobs auto` compares thread and process counts by
  /// (parallelism.h). Reads and writes no file. nullopt: nothing worth
  /// timing (the default, e.g. a classical method).
  virtual std::optional<StepThroughput> training_throughput(const std::array<int64_t, 3>& stored,
                                                            const TrainOptions& o,
                                                            const StepTiming& t) {
    (void)stored, (void)o, (void)t;
    return std::nullopt;
  }
  /// Saliency of volume `index`: the gradient of the summed outputs of
  /// network `network` (-1: all networks) with respect to the method's input
  /// (the representation, mean-subtracted), with guided backpropagation when
  /// `guided`. Returns {input, saliency}, both shaped like the input. Methods
  /// without a differentiable input throw InputError.
  virtual std::pair<torch::Tensor, torch::Tensor> saliency(const Dataset& data, int64_t index,
                                                           int64_t network, bool guided);
  /// False when saliency(..., guided = true) can only give plain gradients
  /// (a network octbench cannot reach into).
  virtual bool guided_saliency() const { return true; }
  /// The fitted method as one TorchScript module for volumes stored as
  /// `stored` {Z, Y, X}: forward(uint8 [Z, Y, X] or [N, Z, Y, X]) -> float64
  /// [N, 6] poses (mm, degrees), everything predict() does inside it. Throws
  /// InputError for a method that has no such form (the default).
  virtual torch::jit::Module to_torchscript(const std::array<int64_t, 3>& stored) const;
};

/// Creates a registered method from user-given parameters (validated).
std::unique_ptr<Method> make_method(const std::string& name,
                                    const std::map<std::string, ParamValue>& given = {});

/// Loads the fitted method of a run folder (RUN/model/method.json and what it
/// names), as written by `octbench train` or a suite cell. Bad input: InputError.
std::unique_ptr<Method> load_trained_method(const std::string& run_dir);

/// A method's entry. Beyond create(), all optional (the defaults in brackets).
struct MethodEntry : EntryBase {
  std::function<std::unique_ptr<Method>(const Params&)> create;
  /// Problems across resolved parameters that no single declaration can state
  /// (cnn: an architecture that does not accept the representation's layout),
  /// keyed by parameter path. Suites report them with the key's line. [none]
  std::function<std::vector<ParamIssue>(const Params&)> check;
  /// The configuration in the words of the paper's tables: "architecture",
  /// "representation" and "split" (more allowed), used by the per-configuration
  /// table, [[tables]], [[claims]] and `where`. [architecture = the method's name]
  std::function<std::map<std::string, std::string>(const Params&)> columns;
  /// The part of a suite cell's name that names the configuration, from the
  /// resolved parameters and those the suite gave. [NAME or NAME[k=v,...] of the given ones]
  std::function<std::string(const Params& resolved, const std::map<std::string, ParamValue>& given)>
      cell_label;
  /// false: the result does not depend on the seed or the training settings
  /// (a suite runs one cell per configuration and refuses `training`). [true]
  bool seeded = true;
  /// The method of a suite cell or `octbench train` that names none (the cnn
  /// method declares it). [false]
  bool is_default = false;
};

Registry<MethodEntry>& methods();

/// The registered method with is_default (the first by name if several);
/// InputError when none is (a build without the built-in methods): name one.
const std::string& default_method_name();

/// The columns of a configuration (MethodEntry::columns, or its default).
std::map<std::string, std::string> method_columns(const MethodEntry& e, const Params& resolved);

/// A suite cell's configuration label (MethodEntry::cell_label, or its default).
std::string method_cell_label(const MethodEntry& e, const Params& resolved,
                              const std::map<std::string, ParamValue>& given);

/// What a method's configuration is, as method.json, metrics.json and cell keys
/// hold it (schema_version 2): {"schema_version": 2, "method": NAME, "params": TREE}.
nlohmann::json method_config(const std::string& name, const Params& resolved);

/// A schema-1 configuration (method.json or cell key of octbench before
/// composable parameters: parameters flat, a component as NAME plus
/// NAME_params "k=v,..." or object, other methods' "method_params" text) as a
/// parameter tree for `method`.
std::map<std::string, ParamValue> schema1_params(const std::string& method,
                                                 const nlohmann::json& flat);

/// Fills, where not given, what the context supplies: a representation
/// component's `size` (the dataset's lateral size) and an architecture
/// component's `width` (a suite scale's width), for every Component parameter
/// of `specs` of those kinds whose chosen component declares them.
std::map<std::string, ParamValue> with_context_defaults(const std::vector<ParamSpec>& specs,
                                                        std::map<std::string, ParamValue> given,
                                                        std::optional<int64_t> lateral_size,
                                                        std::optional<double> width);

namespace detail {
template <class T, class = void>
struct has_check : std::false_type {};
template <class T>
struct has_check<T, std::void_t<decltype(T::check(std::declval<const Params&>()))>>
    : std::true_type {};
template <class T, class = void>
struct has_columns : std::false_type {};
template <class T>
struct has_columns<T, std::void_t<decltype(T::columns(std::declval<const Params&>()))>>
    : std::true_type {};
template <class T, class = void>
struct has_cell_label : std::false_type {};
template <class T>
struct has_cell_label<T, std::void_t<decltype(T::cell_label(
                             std::declval<const Params&>(),
                             std::declval<const std::map<std::string, ParamValue>&>()))>>
    : std::true_type {};
template <class T, class = void>
struct has_seeded : std::false_type {};
template <class T>
struct has_seeded<T, std::void_t<decltype(T::seeded())>> : std::true_type {};
template <class T, class = void>
struct has_is_default : std::false_type {};
template <class T>
struct has_is_default<T, std::void_t<decltype(T::is_default())>> : std::true_type {};
}  // namespace detail

/// Entry for a type with static help(), params() and a constructor from
/// Params, and optionally static check(), columns(), cell_label(), seeded(),
/// is_default().
template <class T>
MethodEntry make_method_entry(const char* name, std::string origin) {
  MethodEntry e;
  e.name = name;
  e.help = T::help();
  e.params = T::params();
  e.create = [](const Params& p) { return std::unique_ptr<Method>(new T(p)); };
  if constexpr (detail::has_check<T>::value) e.check = &T::check;
  if constexpr (detail::has_columns<T>::value) e.columns = &T::columns;
  if constexpr (detail::has_cell_label<T>::value) e.cell_label = &T::cell_label;
  if constexpr (detail::has_seeded<T>::value) e.seeded = T::seeded();
  if constexpr (detail::has_is_default<T>::value) e.is_default = T::is_default();
  e.origin = std::move(origin);
  return e;
}

}  // namespace octb

#define OCTB_REGISTER_METHOD(Type, key)                    \
  static const bool OCTB_UNIQUE(octb_method_registered_) = \
      ::octb::methods().add_static(::octb::make_method_entry<Type>(key, OCTB_BUILTIN_ORIGIN))
