// Training settings and the per-network training loop (docs/training.md).
#pragma once
#include <torch/torch.h>

#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "octbench/architecture.h"

namespace octb {

/// While alive (and constructed with true), CPU operations run under autocast
/// to bfloat16, as inside torch.autocast("cpu"): convolutions and matrix
/// products in bf16, reductions in fp32.
class LowPrecisionScope {
 public:
  explicit LowPrecisionScope(bool on);
  ~LowPrecisionScope();
  LowPrecisionScope(const LowPrecisionScope&) = delete;
  LowPrecisionScope& operator=(const LowPrecisionScope&) = delete;

 private:
  bool on_, was_enabled_ = false;
  c10::ScalarType was_dtype_ = c10::kBFloat16;
};

/// Whether this CPU runs oneDNN's bf16 convolutions (AVX-512 BW/VL/DQ), which
/// precision "bf16" needs; read from /proc/cpuinfo once.
bool cpu_has_bf16_convolutions();

/// Published defaults; `variant("code")` switches to the authors' code settings.
struct TrainOptions {
  int64_t max_epochs = 1000;  // budget in epochs (the schedule usually ends first)
  double time_budget_s = 0;   // wall-clock budget, 0 = none (not deterministic)
  int64_t batch = 15;
  double lr = 1e-4, beta1 = 0.9, beta2 = 0.999, adam_eps = 1e-8;
  double lr_factor = 0.2;  // lr divided by 5 when validation error stalls
  int64_t patience = 10;   // epochs without improvement before a drop
  int64_t max_drops = 3;   // stop after this many drops without improvement
  bool ema = false;        // exponential moving average of weights
  double ema_decay = 0.99;
  /// "plateau" (the paper's: lr_factor after `patience` stale epochs, stop
  /// after max_drops), or "cosine": linear warm-up over `warmup_epochs`, then
  /// cosine decay to lr × final_lr_factor at max_epochs, updated every batch;
  /// it trains exactly max_epochs (patience and max_drops unused).
  std::string schedule = "plateau";
  double warmup_epochs = 1;
  double final_lr_factor = 0.01;
  uint64_t seed = 1;
  std::string device = "cpu";
  /// "fp32", or "bf16": training forward passes under CPU autocast to bfloat16
  /// (weights, gradients, optimiser and validation stay fp32). CPU only.
  std::string precision = "fp32";
  /// Intensity augmentation of the training inputs (labels unchanged; off
  /// when both are 0): each training volume's input is multiplied by a factor
  /// drawn uniformly from [1 - augment_gain, 1 + augment_gain], then Gaussian
  /// noise of standard deviation augment_noise x (the standard deviation of
  /// all training inputs) is added. Drawn per batch from (seed, network,
  /// epoch, batch), so a resumed run draws the same. Validation and test
  /// inputs are never augmented. See augment_intensity.
  double augment_gain = 0, augment_noise = 0;
  /// "paper" (defaults above) or "code": lr 5e-4, eps 1e-6, halving after 150 stale epochs, EMA
  /// 0.99.
  void variant(const std::string& v);
  nlohmann::json to_json() const;
  /// The learning rate at `epochs` (fractional: epochs completed plus the
  /// share of the current one) under the cosine schedule.
  double cosine_lr(double epochs) const;
};

/// A training loss: a batch's network outputs [M, K'] against its targets
/// [M, K] (K' >= K), a scalar to minimise.
using LossFn = std::function<torch::Tensor(const torch::Tensor& out, const torch::Tensor& y)>;

/// The data of one network's training: inputs [N, C, ...] (already mean-subtracted)
/// and scaled targets [N, K] in [0, 1].
struct TrainData {
  torch::Tensor x_train, y_train, x_val, y_val;
  /// The training loss; empty: the MSE. The validation loss (model selection,
  /// the plateau schedule, the curves) is always the MSE of the network's
  /// first K outputs, its means, so a network with more outputs (a Gaussian
  /// head: means, then log-variances) is selected by its pose error.
  LossFn loss;
};

struct EpochRecord {
  int64_t network = 0, epoch = 0;
  double train_loss = 0, val_loss = 0, lr = 0, seconds = 0;
  double rss_mib = 0;  // resident memory of the process at the end of the epoch
};

/// Raised for a non-finite loss; the run records it instead of crashing.
class TrainingDiverged : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// The trainer's intensity augmentation of one batch x [M, C, ...]: sample m
/// is multiplied by 1 + gain * u_m (u_m uniform in [-1, 1]) and gets Gaussian
/// noise of standard deviation `noise_sd` (absolute, in input units) added;
/// the same `seed` gives the same result. Returns x itself when both are 0.
torch::Tensor augment_intensity(const torch::Tensor& x, double gain, double noise_sd,
                                uint64_t seed);

/// Trains `net` on `data`. Writes an atomic checkpoint to `checkpoint_path`
/// after every epoch (model, optimizer, schedule, EMA, best weights, RNG,
/// epoch, config hash) and, when `resume` and the checkpoint exists with the
/// same `config_hash`, continues from it; a checkpoint from another
/// configuration is refused. Ends with the best (or EMA-of-best) weights loaded.
/// on_epoch is called after every epoch (also for epochs restored from a checkpoint).
struct TrainResult {
  std::vector<EpochRecord> curve;
  int64_t best_epoch = 0;
  double best_val = 0, seconds = 0, samples_per_s = 0;
  // process CPU time of the training, all threads (CLOCK_PROCESS_CPUTIME_ID): what a cell
  // costs whatever shared the cores; -1 when not measured (resumed from a checkpoint
  // written before it was kept)
  double cpu_seconds = 0;
  double peak_rss_mib = 0;  // the process's peak resident memory when training ended
  bool resumed = false;
};
TrainResult train_network(Network& net, const TrainData& data, const TrainOptions& o,
                          int64_t network_index, const std::string& checkpoint_path,
                          const std::string& config_hash, bool resume,
                          const std::function<void(const EpochRecord&)>& on_epoch = {});

/// One optimisation step on a batch, the one the trainer, `octbench bench` and
/// the benchmarks take: zero the gradients, forward (under LowPrecisionScope
/// when `bf16`), the loss in fp32 (`loss`, or the MSE when empty),
/// `check(loss)` (it may throw, before any weight changes), backward,
/// optimiser step. Returns the loss.
/// `on_phase`, when given, is called with "zero_grad", "forward", "loss",
/// "backward" and "optimizer" as each part begins (for `octbench peak
/// --profile-steps`).
double training_step(Network& net, torch::optim::Optimizer& opt, const torch::Tensor& x,
                     const torch::Tensor& y, bool bf16,
                     const std::function<void(double)>& check = {},
                     const std::function<void(const char*)>& on_phase = {},
                     const LossFn& loss = {});

/// How time_training_steps times: `warmup` untimed steps, then `ready()`,
/// then a wait until `go()` returns true (polled every 5 ms; a barrier, so
/// that processes timed together overlap), then steps until at least
/// `min_seconds` of wall time and `min_steps` steps have passed. `ready` and
/// `go` may be empty (no wait).
struct StepTiming {
  int64_t warmup = 3;
  double min_seconds = 3;
  int64_t min_steps = 3;
  std::function<void()> ready;
  std::function<bool()> go;
};
struct StepThroughput {
  int64_t steps = 0, batch = 0;
  double seconds = 0, samples_per_s = 0;
};

/// The trainer's own steps (a batch drawn from a pool, training_step with
/// Adam at o.precision, the EMA update when o.ema) on random inputs of
/// `input` sizes (one sample, without the batch dimension) and random targets
/// of `outputs` values, timed as `t` says: what `run --jobs auto` measures
/// (parallelism.h). The network is left in eval mode; its weights change.
StepThroughput time_training_steps(Network& net, const std::vector<int64_t>& input, int64_t outputs,
                                   const TrainOptions& o, const StepTiming& t);

/// A network's parameters and buffers by name (copies), as the trainer keeps
/// its best and EMA weights.
using WeightState = std::vector<std::pair<std::string, torch::Tensor>>;
WeightState copy_weights(torch::nn::Module& m);

/// The trainer's exponential moving average of weights, after each step:
/// every parameter v <- decay * v + (1 - decay) * p (on the CPU), every buffer
/// copied (BatchNorm statistics).
void ema_update(WeightState& ema, torch::nn::Module& net, double decay);

/// Predicts [N, K] for inputs [N, C, ...] in batches, in eval mode, on the
/// inference path set by `set_inference_path` (on the CPU).
torch::Tensor predict_batches(Network& net, const torch::Tensor& x, int64_t batch,
                              const std::string& device);

/// How predict_batches runs a network on the CPU, process-wide: "eager" (the
/// modules; the default), "frozen" (FrozenNetwork, fp32) or "frozen-bf16"
/// (FrozenNetwork with bf16 weights and activations, the fast single-volume
/// path of docs/performance.md). `octbench evaluate --inference` sets it, so
/// the error of a path is measured on a trained model's test volumes.
/// InputError for another name.
void set_inference_path(const std::string& path);
const std::string& inference_path();

}  // namespace octb
