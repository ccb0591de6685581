// Architecture plugins: build a pose-regression network for an input shape.
#pragma once
#include <torch/torch.h>

#include <functional>
#include <memory>

#include "octbench/registry.h"
#include "octbench/shape.h"

namespace octb {

/// A pose-regression network: input [N, C, spatial...] -> output [N, outputs].
class Network : public torch::nn::Module {
 public:
  virtual torch::Tensor forward(torch::Tensor x) = 0;
  /// Whether its ReLUs are octb::relu, which GuidedBackprop (layers.h) makes
  /// guided; false for a network whose forward octbench cannot reach into
  /// (a TorchScript module): its saliency is plain gradients.
  virtual bool honours_guided_backprop() const { return true; }
  /// A line for the training log about how it was built ("" for none).
  virtual std::string notes() const { return {}; }
};

/// What an architecture is built for. Required fields in the constructor.
/// Example: ArchitectureConfig(shape, 3).width(0.5)
struct ArchitectureConfig {
  ArchitectureConfig(InputShape input, int64_t outputs)
      : input(std::move(input)), outputs(outputs) {}
  InputShape input;
  int64_t outputs;
  Params params;  // resolved against the entry's declared params (includes "width")
};

struct ArchitectureEntry : EntryBase {
  std::vector<Layout> layouts;  // input layouts the architecture accepts
  /// The network comes from a file the user names (torchscript): it cannot be
  /// built for an arbitrary shape, so the generic checks (check-plugin's
  /// conformance, the every-architecture tests) leave it out.
  bool from_file = false;
  std::function<std::shared_ptr<Network>(const ArchitectureConfig&)> create;
  bool accepts(Layout l) const;
};

Registry<ArchitectureEntry>& architectures();

/// Parameters every architecture declares: width multiplier (1.0 = published).
std::vector<ParamSpec> common_architecture_params();

/// Builds `name` for `input` with `outputs` and user-given parameters (validated).
std::shared_ptr<Network> make_network(const std::string& name, const InputShape& input,
                                      int64_t outputs,
                                      const std::map<std::string, ParamValue>& given = {});

/// Trainable parameters of a module.
int64_t count_parameters(const torch::nn::Module& m);

/// Entry for a type with static help(), params(), layouts(), create(config).
template <class T>
ArchitectureEntry make_architecture_entry(const char* name, std::string origin) {
  ArchitectureEntry e;
  e.name = name;
  e.help = T::help();
  e.params = common_architecture_params();
  for (auto& p : T::params()) e.params.push_back(p);
  e.layouts = T::layouts();
  e.create = [](const ArchitectureConfig& c) { return T::create(c); };
  e.origin = std::move(origin);
  return e;
}

}  // namespace octb

/// OCTB_REGISTER_ARCHITECTURE(Inception, "inception")
#define OCTB_REGISTER_ARCHITECTURE(Type, key)                                                \
  static const bool OCTB_UNIQUE(octb_arch_registered_) = ::octb::architectures().add_static( \
      ::octb::make_architecture_entry<Type>(key, OCTB_BUILTIN_ORIGIN))
