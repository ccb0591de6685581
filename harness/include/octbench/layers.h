// Building blocks shared by the architectures, dimension-generic over the
// three input layouts (volume 3x3x3, image 3x3, slices 1x3x3). Public so
// plugin architectures can reuse them.
#pragma once
#include <torch/torch.h>

#include "octbench/shape.h"

namespace octb {

/// Published BatchNorm settings: eps 1e-4, momentum 0.1 (TF decay 0.9), affine.
constexpr double kBnEps = 1e-4;
constexpr double kBnMomentum = 0.1;
/// Published weight init: truncated normal (±2σ), σ = 0.01.
constexpr double kInitStd = 0.01;

/// The ReLU every built-in architecture uses. Normally torch::relu; inside a
/// GuidedBackprop scope its backward pass lets only positive gradients
/// through to positive inputs (guided backpropagation, Springenberg et al.).
/// Plugin architectures should call it too, so saliency maps cover them.
torch::Tensor relu(const torch::Tensor& x);

/// While alive, relu() on this thread uses the guided backward rule.
class GuidedBackprop {
 public:
  GuidedBackprop();
  ~GuidedBackprop();
  GuidedBackprop(const GuidedBackprop&) = delete;
  GuidedBackprop& operator=(const GuidedBackprop&) = delete;
  static bool active();

 private:
  bool previous_;
};

/// The inference fast path of ConvBn (eval mode, no gradients, CPU fp32):
/// BatchNorm folded into the convolution and oneDNN called directly. On by
/// default; OCTB_NO_FAST_INFERENCE=1 or set_fast_inference(false) turns it
/// off (for comparisons). Results agree with the plain path to float rounding.
void set_fast_inference(bool on);
bool fast_inference();

/// Fills `w` in place with a normal(0, std) truncated to ±2 std.
void truncated_normal_(torch::Tensor w, double std = kInitStd);

/// Scales a published channel count by a width multiplier (at least 1).
int64_t scaled(int64_t channels, double width);

/// Convolution (no bias, SAME padding) + BatchNorm (+ ReLU).
/// Kernel k and stride s map to: volume k³/s³, image k²/s², slices 1·k²/(1,s,s).
struct ConvBnOptions {
  ConvBnOptions(Layout layout, int64_t in, int64_t out, int64_t kernel)
      : layout(layout), in(in), out(out), kernel(kernel) {}
  Layout layout;
  int64_t in, out, kernel;
  int64_t stride = 1;
  int64_t groups = 1;
  bool relu = true;
  ConvBnOptions& with_stride(int64_t s) {
    stride = s;
    return *this;
  }
  ConvBnOptions& with_groups(int64_t g) {
    groups = g;
    return *this;
  }
  ConvBnOptions& with_relu(bool r) {
    relu = r;
    return *this;
  }
};

class ConvBnImpl : public torch::nn::Module {
 public:
  explicit ConvBnImpl(const ConvBnOptions& o);
  torch::Tensor forward(torch::Tensor x);
  const ConvBnOptions& options() const { return o_; }
  /// Multiply-adds x 2 of the convolution for one sample in the last forward pass.
  int64_t last_flops() const { return last_flops_; }

 private:
  ConvBnOptions o_;
  int64_t last_flops_ = 0;
  torch::nn::Conv2d conv2_{nullptr};
  torch::nn::Conv3d conv3_{nullptr};
  torch::nn::BatchNorm2d bn2_{nullptr};
  torch::nn::BatchNorm3d bn3_{nullptr};
};
TORCH_MODULE(ConvBn);

/// Average pooling by 2 over the layout's strided axes (slices: H, W only).
torch::Tensor avg_pool2(const torch::Tensor& x, Layout layout);

/// Zero-pads channels (dim 1) to `out`: ceil(half) before, the rest after.
torch::Tensor pad_channels(const torch::Tensor& x, int64_t out);

/// The parameter-free shortcut of a block that changes size:
/// avg-pool 2 when strided, then zero channel padding.
torch::Tensor shortcut(const torch::Tensor& x, Layout layout, int64_t stride, int64_t out);

/// Global average pooling over all spatial axes: [N, C, ...] -> [N, C].
torch::Tensor global_avg_pool(const torch::Tensor& x);

/// The initial part shared by every published architecture:
/// conv3→48, conv3→64 stride 2, three conv3→64 (widths scaled).
class StemImpl : public torch::nn::Module {
 public:
  StemImpl(Layout layout, int64_t in_channels, double width);
  torch::Tensor forward(torch::Tensor x);
  int64_t out_channels() const { return out_; }

 private:
  torch::nn::Sequential seq_;
  int64_t out_;
};
TORCH_MODULE(Stem);

/// Regression head: global average pooling, then a linear layer (with bias).
class HeadImpl : public torch::nn::Module {
 public:
  HeadImpl(int64_t in, int64_t outputs);
  torch::Tensor forward(torch::Tensor x);

 private:
  torch::nn::Linear fc_{nullptr};
};
TORCH_MODULE(Head);

/// FLOPs (2 x multiply-adds) of one forward pass for one sample of `input`,
/// counted over ConvBn layers and the linear head (BatchNorm, ReLU, pooling
/// and additions are not counted). Runs one forward pass.
int64_t count_flops(torch::nn::Module& net, const InputShape& input);

/// Checks an input shape for an architecture that halves spatial size three
/// times: every strided axis divisible by 8 (throws InputError otherwise).
void check_divisible_by_8(const InputShape& s, const char* arch);

}  // namespace octb
