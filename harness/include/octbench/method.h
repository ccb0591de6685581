// Method plugins: a trainable pose predictor (a CNN built from an
// architecture and a representation, or a classical baseline).
#pragma once
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "octbench/registry.h"

namespace octb {

class Dataset;
struct FitContext;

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
};

struct MethodEntry : EntryBase {
  std::function<std::unique_ptr<Method>(const Params&)> create;
};

Registry<MethodEntry>& methods();

}  // namespace octb

#define OCTB_REGISTER_METHOD(Type, key)                                              \
  static const bool OCTB_UNIQUE(octb_method_registered_) = ::octb::methods().add_static([] { \
    ::octb::MethodEntry e;                                                           \
    e.name = key;                                                                    \
    e.help = Type::help();                                                           \
    e.params = Type::params();                                                       \
    e.create = [](const ::octb::Params& p) { return std::unique_ptr<::octb::Method>(new Type(p)); }; \
    e.origin = OCTB_BUILTIN_ORIGIN;                                                  \
    return e;                                                                        \
  }())
