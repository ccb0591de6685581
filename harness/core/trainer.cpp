#include "octbench/trainer.h"

#include <ATen/CPUGeneratorImpl.h>
#include <ATen/autocast_mode.h>
#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <random>
#include <set>
#include <sstream>
#include <thread>

#include "octbench/active_clock.h"
#include "octbench/atomic_file.h"
#include "octbench/error.h"
#include "octbench/frozen_network.h"
#include "octbench/memory.h"
#include "octbench/preemption.h"
#include "octbench/progress.h"
#include "octbench/stable_hash.h"

namespace octb {

void TrainOptions::variant(const std::string& v) {
  if (v == "paper") return;
  if (v != "code")
    throw InputError(fmt::format("unknown training variant '{}' (variants: paper, code)", v));
  lr = 5e-4;
  adam_eps = 1e-6;
  lr_factor = 0.5;
  patience = 150;
  ema = true;
  ema_decay = 0.99;
}

LowPrecisionScope::LowPrecisionScope(bool on) : on_(on) {
  if (!on_) return;
  was_enabled_ = at::autocast::is_cpu_enabled();
  was_dtype_ = at::autocast::get_autocast_cpu_dtype();
  at::autocast::set_cpu_enabled(true);
  at::autocast::set_autocast_cpu_dtype(at::kBFloat16);
  at::autocast::increment_nesting();
}

LowPrecisionScope::~LowPrecisionScope() {
  if (!on_) return;
  if (at::autocast::decrement_nesting() == 0) at::autocast::clear_cache();
  at::autocast::set_cpu_enabled(was_enabled_);
  at::autocast::set_autocast_cpu_dtype(was_dtype_);
}

torch::Tensor augment_intensity(const torch::Tensor& x, double gain, double noise_sd,
                                uint64_t seed) {
  if (gain <= 0 && noise_sd <= 0) return x;
  auto gen = at::make_generator<at::CPUGeneratorImpl>(seed);
  const auto cpu = torch::TensorOptions().dtype(torch::kFloat32);
  auto y = x;
  if (gain > 0) {
    std::vector<int64_t> shape(static_cast<size_t>(x.dim()), 1);
    shape[0] = x.size(0);
    const auto u = torch::rand(shape, gen, cpu) * 2 - 1;  // [-1, 1)
    y = y * (1 + gain * u).to(x.device(), x.scalar_type());
  }
  if (noise_sd > 0)
    y = y + (torch::randn(x.sizes(), gen, cpu) * noise_sd).to(x.device(), x.scalar_type());
  return y;
}

bool cpu_has_bf16_convolutions() {
  static const bool has = [] {
    std::ifstream f("/proc/cpuinfo");
    std::string line;
    while (std::getline(f, line)) {
      if (line.rfind("flags", 0) != 0) continue;
      std::istringstream ss(line);
      std::set<std::string> flags{std::istream_iterator<std::string>(ss),
                                  std::istream_iterator<std::string>()};
      return flags.count("avx512bw") && flags.count("avx512vl") && flags.count("avx512dq");
    }
    return false;
  }();
  return has;
}

// TrainOptions::to_json: training_settings.cpp, from the settings' declarations.

double TrainOptions::cosine_lr(double epochs) const {
  const double total = static_cast<double>(max_epochs);
  const double w = std::min(warmup_epochs, total);
  if (epochs < w) return lr * std::max(epochs, 1e-3 * w) / w;
  const double span = total - w;
  const double t = span > 0 ? std::clamp((epochs - w) / span, 0.0, 1.0) : 1.0;
  const double lo = lr * final_lr_factor;
  return lo + (lr - lo) * 0.5 * (1 + std::cos(M_PI * t));
}

namespace {

using State = WeightState;
State copy_state(torch::nn::Module& m) { return copy_weights(m); }

void load_state(torch::nn::Module& m, const State& s) {
  torch::NoGradGuard ng;
  auto params = m.named_parameters();
  auto buffers = m.named_buffers();
  for (const auto& [k, v] : s) {
    if (auto* p = params.find(k))
      p->copy_(v);
    else if (auto* b = buffers.find(k))
      b->copy_(v);
  }
}

void write_state(torch::serialize::OutputArchive& a, const std::string& prefix, const State& s) {
  for (const auto& [k, v] : s) a.write(prefix + "/" + k, v);
}

State read_state(torch::serialize::InputArchive& a, const std::string& prefix, const State& like) {
  State s;
  for (const auto& [k, v] : like) {
    torch::Tensor t;
    a.read(prefix + "/" + k, t);
    s.emplace_back(k, t);
  }
  return s;
}

torch::Tensor string_tensor(const std::string& s) {
  auto t = torch::empty({static_cast<int64_t>(s.size())}, torch::kUInt8);
  std::memcpy(t.data_ptr<uint8_t>(), s.data(), s.size());
  return t;
}
std::string tensor_string(const torch::Tensor& t) {
  auto c = t.contiguous();
  return std::string(reinterpret_cast<const char*>(c.data_ptr<uint8_t>()),
                     static_cast<size_t>(c.numel()));
}

struct Schedule {
  int64_t epoch = 0;  // epochs completed
  double lr = 0, best_val = INFINITY;
  int64_t best_epoch = 0, stale = 0, drops = 0;
  bool done = false;
  double seconds = 0;
  double cpu_seconds = 0;  // process CPU time of the epochs
  bool cpu_known = true;   // false: resumed from a checkpoint written before CPU time was kept
  int64_t samples = 0;
  std::vector<EpochRecord> curve;
  nlohmann::json to_json() const {
    nlohmann::json c = nlohmann::json::array();
    for (const auto& r : curve)
      c.push_back({r.network, r.epoch, r.train_loss, r.val_loss, r.lr, r.seconds, r.rss_mib});
    return {{"epoch", epoch},
            {"lr", lr},
            {"best_val", best_val},
            {"best_epoch", best_epoch},
            {"stale", stale},
            {"drops", drops},
            {"done", done},
            {"seconds", seconds},
            {"samples", samples},
            {"curve", c},
            {"cpu_seconds", cpu_known ? nlohmann::json(cpu_seconds) : nlohmann::json()}};
  }
  void from_json(const nlohmann::json& j) {
    epoch = j.at("epoch");
    lr = j.at("lr");
    best_val = j.at("best_val").is_null() ? INFINITY : j.at("best_val").get<double>();
    best_epoch = j.at("best_epoch");
    stale = j.at("stale");
    drops = j.at("drops");
    done = j.at("done");
    seconds = j.at("seconds");
    cpu_known = j.contains("cpu_seconds") && j["cpu_seconds"].is_number();
    cpu_seconds = cpu_known ? j["cpu_seconds"].get<double>() : 0.0;
    samples = j.at("samples");
    curve.clear();
    for (const auto& r : j.at("curve"))
      curve.push_back({r[0].get<int64_t>(), r[1].get<int64_t>(), r[2].get<double>(),
                       r[3].get<double>(), r[4].get<double>(), r[5].get<double>(),
                       r.size() > 6 ? r[6].get<double>() : 0.0});
  }
};

double mse_loss(Network& net, const torch::Tensor& x, const torch::Tensor& y, int64_t batch,
                const std::string& dev) {
  if (x.size(0) == 0) return NAN;
  auto pred = predict_batches(net, x, batch, dev);
  return torch::mse_loss(pred.slice(1, 0, y.size(1)), y).item<double>();  // the means
}

}  // namespace

WeightState copy_weights(torch::nn::Module& m) {
  WeightState s;
  torch::NoGradGuard ng;
  for (const auto& p : m.named_parameters()) s.emplace_back(p.key(), p.value().detach().clone());
  for (const auto& b : m.named_buffers()) s.emplace_back(b.key(), b.value().detach().clone());
  return s;
}

void ema_update(WeightState& ema, torch::nn::Module& net, double decay) {
  torch::NoGradGuard ng;
  auto params = net.named_parameters();
  auto buffers = net.named_buffers();
  for (auto& [k, v] : ema) {
    if (auto* p = params.find(k))
      v.mul_(decay).add_(p->detach().to(torch::kCPU), 1 - decay);
    else if (auto* b = buffers.find(k))
      v.copy_(*b);
  }
}

namespace {
std::string g_inference_path = "eager";
}

void set_inference_path(const std::string& path) {
  if (path != "eager" && path != "frozen" && path != "frozen-bf16")
    throw InputError(
        fmt::format("unknown inference path '{}' (paths: eager, frozen, frozen-bf16)", path));
  g_inference_path = path;
}
const std::string& inference_path() { return g_inference_path; }

torch::Tensor predict_batches(Network& net, const torch::Tensor& x, int64_t batch,
                              const std::string& device) {
  torch::NoGradGuard ng;
  const bool was_training = net.is_training();
  net.eval();
  std::vector<torch::Tensor> out;
  const bool frozen = g_inference_path != "eager" && torch::Device(device).is_cpu();
  std::map<int64_t, std::unique_ptr<FrozenNetwork>> traced;  // by batch rows
  for (int64_t i = 0; i < x.size(0); i += batch) {
    auto xb = x.slice(0, i, std::min(x.size(0), i + batch)).to(device);
    if (frozen) {
      auto& f = traced[xb.size(0)];
      if (!f)
        f = std::make_unique<FrozenNetwork>(net, xb.sizes().vec(),
                                            g_inference_path == "frozen-bf16");
      out.push_back(f->forward(xb.to(torch::kFloat32).contiguous()));
    } else {
      out.push_back(net.forward(xb).to(torch::kCPU));
    }
  }
  if (was_training) net.train();
  return out.empty() ? torch::empty({0}) : torch::cat(out, 0);
}

double training_step(Network& net, torch::optim::Optimizer& opt, const torch::Tensor& x,
                     const torch::Tensor& y, bool bf16, const std::function<void(double)>& check,
                     const std::function<void(const char*)>& on_phase, const LossFn& loss_fn) {
  auto phase = [&](const char* p) {
    if (on_phase) on_phase(p);
  };
  phase("zero_grad");
  opt.zero_grad();
  torch::Tensor out;
  phase("forward");
  {
    LowPrecisionScope lp(bf16);
    out = net.forward(x);
  }
  phase("loss");
  auto loss =
      loss_fn ? loss_fn(out.to(torch::kFloat32), y) : torch::mse_loss(out.to(torch::kFloat32), y);
  const double l = loss.item<double>();
  if (check) check(l);
  phase("backward");
  loss.backward();
  phase("optimizer");
  opt.step();
  return l;
}

TrainResult train_network(Network& net, const TrainData& data, const TrainOptions& o,
                          int64_t network_index, const std::string& ckpt,
                          const std::string& config_hash, bool resume,
                          const std::function<void(const EpochRecord&)>& on_epoch) {
  const torch::Device dev(o.device);
  net.to(dev);
  torch::optim::Adam opt(net.parameters(),
                         torch::optim::AdamOptions(o.lr).betas({o.beta1, o.beta2}).eps(o.adam_eps));
  std::mt19937_64 rng(o.seed * 1000003ull + static_cast<uint64_t>(network_index));
  Schedule sch;
  sch.lr = o.lr;
  State best = copy_state(net), ema = o.ema ? copy_state(net) : State{};
  TrainResult result;
  // A checkpoint written inside an epoch (preemption): where the epoch stopped.
  nlohmann::json in_epoch;
  std::string rng_at_epoch_start;

  if (resume && std::filesystem::exists(ckpt)) {
    torch::serialize::InputArchive a;
    try {
      a.load_from(ckpt);
    } catch (const std::exception& e) {
      throw InputError(fmt::format("checkpoint '{}' cannot be read ({}); delete it to start again",
                                   ckpt, std::string(e.what()).substr(0, 200)));
    }
    torch::Tensor meta_t;
    a.read("meta", meta_t);
    auto meta = nlohmann::json::parse(tensor_string(meta_t));
    if (meta.at("config_hash") != config_hash)
      throw InputError(
          fmt::format("checkpoint '{}' was written by a different configuration (hash {}, this run "
                      "{}): use another --out, or "
                      "delete the checkpoint to start again",
                      ckpt, meta.at("config_hash").get<std::string>(), config_hash));
    torch::serialize::InputArchive ma, oa;
    a.read("model", ma);
    net.load(ma);
    a.read("optimizer", oa);
    opt.load(oa);
    best = read_state(a, "best", best);
    if (o.ema) ema = read_state(a, "ema", ema);
    sch.from_json(meta.at("schedule"));
    std::istringstream(meta.at("rng").get<std::string>()) >> rng;
    for (auto& g : opt.param_groups())
      static_cast<torch::optim::AdamOptions&>(g.options()).lr(sch.lr);
    if (meta.contains("in_epoch")) in_epoch = meta["in_epoch"];
    result.resumed = true;
    if (on_epoch)
      for (const auto& r : sch.curve) on_epoch(r);
  }

  // partial: null at the end of an epoch; inside one, where it stopped (the
  // RNG is then the one the epoch's shuffle started from, so that resuming
  // reshuffles the same order and goes on from the next batch).
  auto save = [&](const nlohmann::json& partial = nullptr) {
    torch::serialize::OutputArchive a, ma, oa;
    net.save(ma);
    opt.save(oa);
    a.write("model", ma);
    a.write("optimizer", oa);
    write_state(a, "best", best);
    if (o.ema) write_state(a, "ema", ema);
    std::ostringstream rs;
    rs << rng;
    nlohmann::json meta{{"config_hash", config_hash},
                        {"network", network_index},
                        {"schedule", sch.to_json()},
                        {"rng", partial.is_null() ? rs.str() : rng_at_epoch_start}};
    if (!partial.is_null()) meta["in_epoch"] = partial;
    a.write("meta", string_tensor(meta.dump()));
    std::ostringstream bytes;  // serialised in memory: LibTorch's file writer throws from its
                               // destructor on a full disk
    a.save_to(bytes);
    write_file_atomic(ckpt, bytes.str());
  };

  const int64_t n = data.x_train.size(0);
  if (n == 0) throw InputError("training split is empty");
  std::vector<int64_t> order(static_cast<size_t>(n));
  std::iota(order.begin(), order.end(), 0);
  const double start = active_seconds();  // pauses of the process left out
  const double seconds_before = sch.seconds;
  const bool have_val = data.x_val.defined() && data.x_val.size(0) > 0;
  if (o.precision != "fp32" && o.precision != "bf16")
    throw InputError(fmt::format("unknown precision '{}' (fp32, bf16)", o.precision));
  if (o.schedule != "plateau" && o.schedule != "cosine")
    throw InputError(fmt::format("unknown training schedule '{}' (plateau, cosine)", o.schedule));
  const bool cosine = o.schedule == "cosine";
  const auto set_lr = [&](double lr) {
    sch.lr = lr;
    for (auto& g : opt.param_groups()) static_cast<torch::optim::AdamOptions&>(g.options()).lr(lr);
  };
  const bool bf16 = o.precision == "bf16";
  if (!(o.augment_gain >= 0 && o.augment_gain < 1) || !(o.augment_noise >= 0))
    throw InputError(fmt::format("augmentation gain {} must be in [0, 1) and noise {} at least 0",
                                 o.augment_gain, o.augment_noise));
  const bool augment = o.augment_gain > 0 || o.augment_noise > 0;
  // the noise is relative to the spread of the training inputs (one number for the run)
  const double noise_sd =
      augment && o.augment_noise > 0 ? o.augment_noise * data.x_train.std().item<double>() : 0;
  if (bf16 && !dev.is_cpu())
    throw InputError(
        fmt::format("precision bf16 is CPU autocast; on device '{}' use fp32", o.device));
  if (bf16 && !cpu_has_bf16_convolutions())
    throw InputError(
        "precision bf16 needs a CPU with AVX-512 (avx512bw, avx512vl, avx512dq) for oneDNN's "
        "bf16 convolutions; this CPU lacks them: use fp32");

  // Progress inside long epochs: a status line every second on a terminal; in
  // a log (stdout not a terminal) a line when log_line_due() (progress.h).
  const bool tty = ::isatty(STDOUT_FILENO);
  bool status_shown = false;
  while (!sch.done && sch.epoch < o.max_epochs) {
    const double t0_active = active_seconds(), t0_cpu = process_cpu_seconds();
    const auto t0 = std::chrono::steady_clock::now();
    auto last_progress = t0;
    net.train();
    std::iota(order.begin(), order.end(),
              0);  // the epoch's order depends on the RNG state alone (resumable)
    {
      std::ostringstream rs;
      rs << rng;
      rng_at_epoch_start = rs.str();
    }
    std::shuffle(order.begin(), order.end(), rng);
    double loss_sum = 0, seconds_earlier = 0,
           cpu_earlier = 0;  // seconds_earlier, cpu_earlier: of this epoch, before a preemption
    int64_t seen = 0, first = 0;
    if (!in_epoch.is_null()) {  // resuming inside this epoch
      first = in_epoch.at("next").get<int64_t>();
      loss_sum = in_epoch.at("loss_sum").get<double>();
      seen = in_epoch.at("seen").get<int64_t>();
      seconds_earlier = in_epoch.value("seconds", 0.0);
      if (!in_epoch.contains("cpu_seconds")) sch.cpu_known = false;
      cpu_earlier = in_epoch.value("cpu_seconds", 0.0);
      in_epoch = nullptr;
    }
    for (int64_t i = first; i < n; i += o.batch) {
      const int64_t m = std::min(o.batch, n - i);
      if (m < 2 && n >= 2) break;  // BatchNorm needs two samples; the rest is reshuffled next epoch
      if (cosine)
        set_lr(o.cosine_lr(static_cast<double>(sch.epoch) +
                           static_cast<double>(i) / static_cast<double>(n)));
      auto idx = torch::from_blob(order.data() + i, {m}, torch::kInt64);
      auto xb = data.x_train.index_select(0, idx), yb = data.y_train.index_select(0, idx).to(dev);
      if (augment) {  // seeded by position, not by a running generator: resuming draws the same
        const uint64_t batch_seed =
            stable_hash(fmt::format("augment {} {} {} {}", o.seed, network_index, sch.epoch, i));
        xb = augment_intensity(xb, o.augment_gain, noise_sd, batch_seed);
      }
      xb = xb.to(dev);
      const double l = training_step(
          net, opt, xb, yb, bf16,
          [&](double loss) {
            if (!std::isfinite(loss))
              throw TrainingDiverged(
                  fmt::format("non-finite training loss ({}) in epoch {} of network {}", loss,
                              sch.epoch + 1, network_index));
          },
          {}, data.loss);
      if (o.ema) ema_update(ema, net, o.ema_decay);
      loss_sum += l * static_cast<double>(m);
      seen += m;
      const auto now = std::chrono::steady_clock::now();
      if (preemption_requested()) {
        if (status_shown) fmt::print("\r\033[K");
        save({{"next", i + m},
              {"loss_sum", loss_sum},
              {"seen", seen},
              {"seconds", seconds_earlier + (active_seconds() - t0_active)},
              {"cpu_seconds", cpu_earlier + (process_cpu_seconds() - t0_cpu)}});
        throw Preempted(fmt::format(
            "stopped by signal {} in epoch {} of network {} after batch {}; checkpoint '{}' "
            "resumes here",
            preemption_signal(), sch.epoch + 1, network_index, i / o.batch + 1, ckpt));
      }
      if (tty ? std::chrono::duration<double>(now - last_progress).count() >= 1.0
              : log_line_due()) {
        last_progress = now;
        const double el = std::chrono::duration<double>(now - t0).count(),
                     rate = static_cast<double>(seen) / el;
        const double eta = rate > 0 ? static_cast<double>(n - i - m) / rate : 0;
        const std::string line =
            fmt::format("{}network {} epoch {}: batch {}/{}, {:.1f} samples/s, epoch ETA {:.0f} s",
                        log_prefix(), network_index, sch.epoch + 1, i / o.batch + 1,
                        (n + o.batch - 1) / o.batch, rate, eta);
        if (tty)
          fmt::print("\r\033[K{}", line);
        else
          fmt::print("{}\n", line);
        status_shown = tty;
        std::fflush(stdout);
      }
    }
    if (status_shown) {
      fmt::print("\r\033[K");
      std::fflush(stdout);
      status_shown = false;
    }
    sch.samples += seen;
    // Validation (with EMA weights when enabled).
    State live;
    if (o.ema) {
      live = copy_state(net);
      load_state(net, ema);
    }
    const double val = have_val ? mse_loss(net, data.x_val, data.y_val, 64, o.device)
                                : loss_sum / std::max<int64_t>(1, seen);
    if (!std::isfinite(val))
      throw TrainingDiverged(fmt::format("non-finite validation loss in epoch {} of network {}",
                                         sch.epoch + 1, network_index));
    if (val < sch.best_val) {
      sch.best_val = val;
      sch.best_epoch = sch.epoch + 1;
      sch.stale = 0;
      best = copy_state(net);
    } else if (cosine) {
      ++sch.stale;  // the cosine schedule ends at max_epochs, whatever the validation does
    } else if (++sch.stale >= o.patience) {
      if (sch.drops >= o.max_drops) {
        sch.done = true;
      } else {
        set_lr(sch.lr * o.lr_factor);
        ++sch.drops;
        sch.stale = 0;
      }
    }
    if (o.ema) load_state(net, live);
    ++sch.epoch;
    const double secs = seconds_earlier + (active_seconds() - t0_active);
    sch.seconds += secs;
    sch.cpu_seconds += cpu_earlier + (process_cpu_seconds() - t0_cpu);
    EpochRecord rec{network_index, sch.epoch, loss_sum / std::max<int64_t>(1, seen),
                    val,           sch.lr,    secs,
                    resident_mib()};
    sch.curve.push_back(rec);
    if (o.time_budget_s > 0 && active_seconds() - start + seconds_before >= o.time_budget_s)
      sch.done = true;
    save();
    if (on_epoch) on_epoch(rec);
  }
  load_state(net, best);
  result.curve = sch.curve;
  result.best_epoch = sch.best_epoch;
  result.best_val = sch.best_val;
  result.seconds = sch.seconds;
  result.cpu_seconds = sch.cpu_known ? sch.cpu_seconds : -1;
  result.samples_per_s = sch.seconds > 0 ? static_cast<double>(sch.samples) / sch.seconds : 0;
  result.peak_rss_mib = peak_resident_mib();
  return result;
}

StepThroughput time_training_steps(Network& net, const std::vector<int64_t>& input, int64_t outputs,
                                   const TrainOptions& o, const StepTiming& t) {
  if (o.precision == "bf16" && !cpu_has_bf16_convolutions())
    throw InputError("precision bf16 needs a CPU with AVX-512 for oneDNN's bf16 convolutions");
  torch::AutoGradMode grad(true);
  torch::manual_seed(o.seed);
  net.train();
  const int64_t batch = std::max<int64_t>(2, o.batch);
  std::vector<int64_t> sizes{2 * batch};
  sizes.insert(sizes.end(), input.begin(), input.end());
  const auto pool_x = torch::randn(sizes), pool_y = torch::rand({2 * batch, outputs});
  torch::optim::Adam opt(net.parameters(),
                         torch::optim::AdamOptions(o.lr).betas({o.beta1, o.beta2}).eps(o.adam_eps));
  WeightState ema;
  if (o.ema) ema = copy_weights(net);
  const bool bf16 = o.precision == "bf16";
  auto step = [&] {
    const auto idx = torch::randperm(2 * batch, torch::kInt64).slice(0, 0, batch);
    (void)training_step(net, opt, pool_x.index_select(0, idx), pool_y.index_select(0, idx), bf16);
    if (o.ema) ema_update(ema, net, o.ema_decay);
  };
  for (int64_t i = 0; i < t.warmup; ++i) step();
  if (t.ready) t.ready();
  if (t.go)
    while (!t.go()) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  StepThroughput r;
  r.batch = batch;
  const auto t0 = std::chrono::steady_clock::now();
  do {
    step();
    ++r.steps;
    r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  } while (r.seconds < t.min_seconds || r.steps < t.min_steps);
  net.eval();
  r.samples_per_s = static_cast<double>(r.steps * batch) / r.seconds;
  return r;
}

}  // namespace octb
