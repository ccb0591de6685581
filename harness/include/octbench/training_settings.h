// The training settings, declared once: a suite's [training] keys and their
// validation, `octbench train`'s flags, TrainOptions::to_json (the cell key
// and the cell cache's input) and `octbench list training` all come from
// training_settings() (docs/training.md).
#pragma once
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "octbench/param.h"
#include "octbench/trainer.h"

namespace octb {

struct TrainingSetting {
  /// The name a suite writes in [training] (spec.name), its type, default,
  /// range or choices, and help.
  ParamSpec spec;
  /// Whether a suite and `train` may set it (false: recorded, not settable,
  /// such as Adam's betas).
  bool settable = true;
  /// `octbench train`'s flag ("--epochs"); "" for none.
  std::string flag;
  /// Its key in TrainOptions::to_json ("max_epochs"); "" for none.
  std::string json;
  /// When it joins the JSON (null: always). Settings added after runs were
  /// cached join only when not at their default, so that earlier cells keep
  /// their keys.
  std::function<bool(const TrainOptions&)> in_json;
  std::function<void(TrainOptions&, const ParamValue&)> set;
  std::function<nlohmann::json(const TrainOptions&)> get;
};

/// Every training setting, in the order docs/training.md lists them.
const std::vector<TrainingSetting>& training_settings();

/// The setting a suite names `name`, or nullptr.
const TrainingSetting* find_training_setting(const std::string& name);

/// Checks `value` against the setting's declaration; "" when it is valid,
/// else the problem, written for `where` ("'training.lr' = -1 is out of
/// range [1e-12, 1000]"). An Int setting takes an integral number.
std::string check_training_value(const TrainingSetting& s, const ParamValue& value,
                                 const std::string& where);

}  // namespace octb
