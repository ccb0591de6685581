// Self time of every LibTorch operator while a profile is active, by phase
// and operator class (docs/performance.md).
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace octb {

/// While alive, a RecordFunction observer times every operator LibTorch
/// dispatches (aten ops and autograd nodes) on any thread and adds its *self*
/// time (its wall time less that of the operators it called) to the phase
/// named last by `set_phase`. Only one OpProfile may be alive at a time (a
/// second throws). The observer costs a few microseconds per operator.
class OpProfile {
 public:
  OpProfile();
  ~OpProfile();
  OpProfile(const OpProfile&) = delete;
  OpProfile& operator=(const OpProfile&) = delete;

  /// Operators that start after this call count towards `phase`.
  void set_phase(const std::string& phase);

  struct Entry {
    std::string phase, op;
    double self_s = 0;
    int64_t calls = 0;
  };
  /// Everything recorded so far, largest self time first.
  std::vector<Entry> entries() const;

  struct State;  // the observer's totals (op_profile.cpp)

 private:
  std::unique_ptr<State> state_;
};

/// The class an operator's self time is reported under: "convolution",
/// "batch norm", "concatenation", "padding", "pooling", "copies and
/// reorders", "activations", "element-wise", "reductions", "linear",
/// "loss", "autograd nodes" (the engine's own work between kernels) or
/// "other". `op` is a RecordFunction name ("aten::cat",
/// "ConvolutionBackward0").
std::string operator_class(const std::string& op);

}  // namespace octb
