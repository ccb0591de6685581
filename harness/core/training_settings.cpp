// The training settings, declared once (octbench/training_settings.h).
#include "octbench/training_settings.h"

#include <fmt/format.h>

#include <cmath>
#include <variant>

namespace octb {
namespace {

double as_number(const ParamValue& v) {
  if (const auto* i = std::get_if<int64_t>(&v)) return static_cast<double>(*i);
  if (const auto* d = std::get_if<double>(&v)) return *d;
  return std::nan("");
}

// A setting of one TrainOptions field.
template <class T>
TrainingSetting field(ParamSpec spec, std::string flag, std::string json, T TrainOptions::*member) {
  TrainingSetting s;
  s.spec = std::move(spec);
  s.flag = std::move(flag);
  s.json = std::move(json);
  s.set = [member](TrainOptions& o, const ParamValue& v) {
    if constexpr (std::is_same_v<T, bool>)
      o.*member = std::get<bool>(v);
    else if constexpr (std::is_same_v<T, std::string>)
      o.*member = std::get<std::string>(v);
    else
      o.*member = static_cast<T>(as_number(v));
  };
  s.get = [member](const TrainOptions& o) { return nlohmann::json(o.*member); };
  return s;
}

// Recorded in the JSON, not settable from a suite or `train`.
template <class T>
TrainingSetting recorded(ParamSpec spec, T TrainOptions::*member) {
  TrainingSetting s = field(std::move(spec), "", "", member);
  s.json = s.spec.name;
  s.settable = false;
  return s;
}

std::vector<TrainingSetting> make_settings() {
  using P = ParamSpec;
  const auto cosine = [](const TrainOptions& o) { return o.schedule != "plateau"; };
  const auto augmented = [](const TrainOptions& o) {
    return o.augment_gain > 0 || o.augment_noise > 0;
  };
  std::vector<TrainingSetting> v;
  v.push_back(field(P::integer("epochs", 1000, 1, 1000000,
                               "epoch budget (the plateau schedule usually ends first; cosine "
                               "trains exactly this many)"),
                    "--epochs", "max_epochs", &TrainOptions::max_epochs));
  v.push_back(field(P::real("time_budget_s", 0, 0, 1e9,
                            "wall-clock budget in seconds, 0 none (not deterministic; `train` "
                            "takes --time-budget 30m)"),
                    "", "time_budget_s", &TrainOptions::time_budget_s));
  v.push_back(field(P::integer("batch", 15, 1, 4096, "batch size"), "--batch", "batch",
                    &TrainOptions::batch));
  v.push_back(field(P::real("lr", 1e-4, 1e-12, 1e3, "learning rate (code variant 5e-4)"), "--lr",
                    "lr", &TrainOptions::lr));
  v.push_back(recorded(P::real("beta1", 0.9, 0, 1, "Adam's beta1"), &TrainOptions::beta1));
  v.push_back(recorded(P::real("beta2", 0.999, 0, 1, "Adam's beta2"), &TrainOptions::beta2));
  v.push_back(recorded(P::real("adam_eps", 1e-8, 0, 1, "Adam's epsilon (code variant 1e-6)"),
                       &TrainOptions::adam_eps));
  v.push_back(recorded(P::real("lr_factor", 0.2, 0, 1,
                               "plateau: the learning rate times this after `patience` stale "
                               "epochs (code variant 0.5)"),
                       &TrainOptions::lr_factor));
  v.push_back(field(P::integer("patience", 10, 0, 1000000,
                               "plateau: epochs without improvement before the learning rate "
                               "drops"),
                    "--patience", "patience", &TrainOptions::patience));
  v.push_back(
      field(P::integer("max_drops", 3, 0, 100, "plateau: learning-rate drops before stopping"),
            "--max-drops", "max_drops", &TrainOptions::max_drops));
  v.push_back(field(
      P::boolean("ema", false, "evaluate an exponential moving average of weights (decay 0.99)"),
      "--ema", "ema", &TrainOptions::ema));
  v.push_back(recorded(P::real("ema_decay", 0.99, 0, 1, "the moving average's decay"),
                       &TrainOptions::ema_decay));
  v.push_back(recorded(P::integer("seed", 1, 0, INT64_MAX,
                                  "seed (initialisation and shuffling; a suite's `seeds`, "
                                  "`train --seed`)"),
                       &TrainOptions::seed));
  v.push_back(recorded(P::string("device", "cpu", "cpu or cuda (the global --device)"),
                       &TrainOptions::device));
  v.push_back(field(P::choice("precision", "fp32", {"fp32", "bf16"},
                              "fp32, or bf16: training forward passes under CPU autocast "
                              "(validation and test stay fp32)"),
                    "--precision", "precision", &TrainOptions::precision));
  v.back().in_json = [](const TrainOptions& o) { return o.precision != "fp32"; };
  v.push_back(field(P::choice("schedule", "plateau", {"plateau", "cosine"},
                              "plateau (the paper's drops on stalled validation) | cosine "
                              "(warm-up, then cosine decay to the last epoch)"),
                    "--schedule", "schedule", &TrainOptions::schedule));
  v.back().in_json = cosine;
  v.push_back(field(P::real("warmup_epochs", 1, 0, 1e6, "cosine: linear warm-up epochs"),
                    "--warmup-epochs", "warmup_epochs", &TrainOptions::warmup_epochs));
  v.back().in_json = cosine;
  v.push_back(field(
      P::real("final_lr_factor", 0.01, 0, 1, "cosine: the last learning rate as a share of lr"),
      "--final-lr-factor", "final_lr_factor", &TrainOptions::final_lr_factor));
  v.back().in_json = cosine;
  v.push_back(field(P::real("augment_gain", 0, 0, 0.99,
                            "intensity augmentation: each training volume's input times a "
                            "factor in [1 - G, 1 + G] (0: off; labels unchanged)"),
                    "--augment-gain", "augment_gain", &TrainOptions::augment_gain));
  v.back().in_json = augmented;
  v.push_back(field(P::real("augment_noise", 0, 0, 10,
                            "intensity augmentation: Gaussian noise of S x the training inputs' "
                            "standard deviation added to each training input (0: off)"),
                    "--augment-noise", "augment_noise", &TrainOptions::augment_noise));
  v.back().in_json = augmented;
  return v;
}

}  // namespace

const std::vector<TrainingSetting>& training_settings() {
  static const std::vector<TrainingSetting> settings = make_settings();
  return settings;
}

const TrainingSetting* find_training_setting(const std::string& name) {
  for (const auto& s : training_settings())
    if (s.spec.name == name) return &s;
  return nullptr;
}

std::string check_training_value(const TrainingSetting& s, const ParamValue& value,
                                 const std::string& where) {
  const ParamSpec& p = s.spec;
  switch (p.type) {
    case ParamType::Bool:
      return std::holds_alternative<bool>(value) ? ""
                                                 : fmt::format("{} must be true or false", where);
    case ParamType::Choice:
    case ParamType::String: {
      const auto* str = std::get_if<std::string>(&value);
      if (p.type == ParamType::String) return str ? "" : fmt::format("{} must be a string", where);
      if (str)
        for (const auto& c : p.choices)
          if (*str == c) return "";
      const std::string given = str ? fmt::format(", not \"{}\"", str->substr(0, 64)) : "";
      if (p.choices.size() == 2)
        return fmt::format("{} must be \"{}\" or \"{}\"{}", where, p.choices[0], p.choices[1],
                           given);
      return fmt::format("{} must be one of \"{}\"{}", where, fmt::join(p.choices, "\", \""),
                         given);
    }
    case ParamType::Int:
    case ParamType::Real: {
      const double x = as_number(value);
      if (std::isnan(x) && !std::holds_alternative<double>(value))
        return fmt::format("{} must be a number", where);
      if (p.type == ParamType::Int && std::isfinite(x) && x != std::floor(x))
        return fmt::format("{} = {} must be a whole number", where, x);
      if (!(x >= p.min.value_or(-INFINITY) && x <= p.max.value_or(INFINITY)))  // NaN fails
        return fmt::format("{} = {} is out of range [{}, {}]", where, x, *p.min, *p.max);
      return "";
    }
    default:
      return fmt::format("{}: not a training setting's type", where);
  }
}

nlohmann::json TrainOptions::to_json() const {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& s : training_settings())
    if (!s.json.empty() && (!s.in_json || s.in_json(*this))) j[s.json] = s.get(*this);
  return j;
}

}  // namespace octb
