// A network traced at one input shape, then frozen and optimised for CPU
// inference with TorchScript (torch::jit::freeze + optimize_for_inference):
// BatchNorm folded into the convolutions, oneDNN convolutions with weights
// prepacked once, ReLU fused into them, activations kept in oneDNN's blocked
// layout between layers. The fastest single-volume path octbench has
// (`octbench bench` measures it against the others).
#pragma once
#include <torch/script.h>
#include <torch/torch.h>

#include <functional>
#include <string>
#include <vector>

#include "octbench/architecture.h"

namespace octb {

/// The TorchScript graph of `net.forward` on one zero input of `input_sizes`
/// (batch dimension included) and `dtype`, traced in eval mode on the plain
/// LibTorch path (fast inference off: aten convolutions and batch_norm), with
/// the parameters detached for the trace (the tracer refuses tensors that
/// require gradients). `net`'s mode, its parameters' requires_grad and the
/// fast-inference switch are restored afterwards, also when the tracer throws
/// (its exception is passed on). FrozenNetwork and `octbench peak` use it.
std::shared_ptr<torch::jit::Graph> trace_network(Network& net,
                                                 const std::vector<int64_t>& input_sizes,
                                                 c10::ScalarType dtype = c10::kFloat);

/// The TorchScript graph of `fn` on `example`, traced with the tracer's
/// defaults; tensors `fn` reads other than its input become constants.
/// Contract: `fn` branches on shapes only, never on values (else the trace
/// keeps one branch). trace_network and `octbench export` use it.
std::shared_ptr<torch::jit::Graph> trace_function(
    const torch::Tensor& example, const std::function<torch::Tensor(const torch::Tensor&)>& fn);

/// A module of class `name` in `cu` whose forward(self, x) is `graph` (as
/// traced: its first input becomes `self`), in eval mode. The graph's tensor
/// constants are replaced by detached copies, so the module can be saved and
/// loaded (also in Python) and does not follow later changes to the network.
torch::jit::Module module_from_graph(std::shared_ptr<torch::jit::Graph> graph,
                                     const std::string& name,
                                     std::shared_ptr<torch::jit::CompilationUnit> cu);

class FrozenNetwork {
 public:
  /// Traces `net` (in eval mode, on its plain LibTorch path) with one input of
  /// `input_sizes` (batch dimension included) and freezes the trace. The
  /// weights are copied in: later changes to `net` are not seen. Contract:
  /// `net`'s forward must not branch on values, only on shapes (true of every
  /// built-in architecture); guided-backprop state is ignored. Throws Error
  /// when TorchScript cannot freeze the trace.
  ///
  /// With `bf16`, the trace is taken of the network's weights rounded to
  /// bfloat16 (BatchNorm folded in bf16) on a bf16 input, so every
  /// convolution runs oneDNN's bf16 kernels; `net` itself keeps its fp32
  /// weights. The error this costs is stated by `octbench evaluate
  /// --inference bf16` in µm and degrees (docs/performance.md).
  FrozenNetwork(Network& net, std::vector<int64_t> input_sizes, bool bf16 = false);

  /// Runs the frozen trace. `x` must be a CPU float tensor of exactly the
  /// traced sizes (InputError otherwise); the result is float32 either way.
  torch::Tensor forward(const torch::Tensor& x);

  bool bf16() const { return bf16_; }

  const std::vector<int64_t>& input_sizes() const { return sizes_; }
  /// Seconds spent tracing, freezing and optimising.
  double prepare_seconds() const { return prepare_s_; }
  /// Convolutions in the optimised graph that run on prepacked oneDNN weights.
  int64_t prepacked_convolutions() const { return prepacked_; }

 private:
  std::vector<int64_t> sizes_;
  torch::jit::Module module_;
  double prepare_s_ = 0;
  int64_t prepacked_ = 0;
  bool bf16_ = false;
};

}  // namespace octb
