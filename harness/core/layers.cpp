#include "octbench/layers.h"

#include <ATen/autocast_mode.h>
#include <fmt/format.h>

#include <cmath>

#include "octbench/architecture.h"
#include "octbench/error.h"

namespace octb {

namespace {
thread_local bool guided_backprop = false;

struct GuidedRelu : torch::autograd::Function<GuidedRelu> {
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& x) {
    ctx->save_for_backward({x});
    return x.clamp_min(0);
  }
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list g) {
    const auto x = ctx->get_saved_variables()[0];
    // guided: the input was positive (ReLU's own rule) and the gradient is positive
    return {g[0] * ((x > 0) & (g[0] > 0)).to(g[0].scalar_type())};
  }
};
}  // namespace

torch::Tensor relu(const torch::Tensor& x) {
  return guided_backprop ? GuidedRelu::apply(x) : torch::relu(x);
}

GuidedBackprop::GuidedBackprop() : previous_(guided_backprop) { guided_backprop = true; }
GuidedBackprop::~GuidedBackprop() { guided_backprop = previous_; }
bool GuidedBackprop::active() { return guided_backprop; }

void truncated_normal_(torch::Tensor w, double std) {
  torch::NoGradGuard ng;
  w.normal_(0.0, std);
  for (int i = 0; i < 100; ++i) {
    auto bad = w.abs() > 2.0 * std;
    if (!bad.any().item<bool>()) break;
    w.masked_scatter_(bad, torch::randn({bad.sum().item<int64_t>()}, w.options()) * std);
  }
  w.clamp_(-2.0 * std, 2.0 * std);
}

int64_t scaled(int64_t channels, double width) {
  return std::max<int64_t>(
      1, static_cast<int64_t>(std::lround(static_cast<double>(channels) * width)));
}

ConvBnImpl::ConvBnImpl(const ConvBnOptions& o) : o_(o) {
  const int64_t k = o.kernel, s = o.stride, p = o.kernel / 2;
  if (o.layout == Layout::Image) {
    conv2_ = register_module("conv", torch::nn::Conv2d(torch::nn::Conv2dOptions(o.in, o.out, k)
                                                           .stride(s)
                                                           .padding(p)
                                                           .groups(o.groups)
                                                           .bias(false)));
    bn2_ = register_module(
        "bn", torch::nn::BatchNorm2d(
                  torch::nn::BatchNorm2dOptions(o.out).eps(kBnEps).momentum(kBnMomentum)));
    truncated_normal_(conv2_->weight);
  } else {
    torch::ExpandingArray<3> ks = o.layout == Layout::Volume ? torch::ExpandingArray<3>({k, k, k})
                                                             : torch::ExpandingArray<3>({1, k, k});
    torch::ExpandingArray<3> ss = o.layout == Layout::Volume ? torch::ExpandingArray<3>({s, s, s})
                                                             : torch::ExpandingArray<3>({1, s, s});
    torch::ExpandingArray<3> ps = o.layout == Layout::Volume ? torch::ExpandingArray<3>({p, p, p})
                                                             : torch::ExpandingArray<3>({0, p, p});
    conv3_ = register_module("conv", torch::nn::Conv3d(torch::nn::Conv3dOptions(o.in, o.out, ks)
                                                           .stride(ss)
                                                           .padding(ps)
                                                           .groups(o.groups)
                                                           .bias(false)));
    bn3_ = register_module(
        "bn", torch::nn::BatchNorm3d(
                  torch::nn::BatchNorm3dOptions(o.out).eps(kBnEps).momentum(kBnMomentum)));
    truncated_normal_(conv3_->weight);
  }
}

namespace {
// OCTB_NO_FAST_INFERENCE: the older name, still read
bool fast_inference_enabled = std::getenv("OCTBENCH_NO_FAST_INFERENCE") == nullptr &&
                              std::getenv("OCTB_NO_FAST_INFERENCE") == nullptr;
}  // namespace

void set_fast_inference(bool on) { fast_inference_enabled = on; }
bool fast_inference() { return fast_inference_enabled; }

torch::Tensor ConvBnImpl::forward(torch::Tensor x) {
  const bool is_image = o_.layout == Layout::Image;
  if (fast_inference_enabled && !is_training() && !torch::GradMode::is_enabled() &&
      x.device().is_cpu() && x.scalar_type() == torch::kFloat32) {
    // Inference: BatchNorm folded into the convolution (w·γ/σ, β − μ·γ/σ), and
    // the oneDNN convolution called directly, which LibTorch's dispatcher
    // leaves for a slow native kernel at batch 1.
    const auto& conv_w = is_image ? conv2_->weight : conv3_->weight;
    const auto& mean = is_image ? bn2_->running_mean : bn3_->running_mean;
    const auto& var = is_image ? bn2_->running_var : bn3_->running_var;
    const auto& gamma = is_image ? bn2_->weight : bn3_->weight;
    const auto& beta = is_image ? bn2_->bias : bn3_->bias;
    const auto scale = gamma / torch::sqrt(var + kBnEps);
    std::vector<int64_t> shape(static_cast<size_t>(conv_w.dim()), 1);
    shape[0] = -1;
    const auto w = (conv_w * scale.view(shape)).contiguous();
    const auto b = beta - mean * scale;
    const int64_t k = o_.kernel, s = o_.stride, p = k / 2;
    std::vector<int64_t> stride, pad, dil;
    if (is_image)
      stride = {s, s}, pad = {p, p}, dil = {1, 1};
    else if (o_.layout == Layout::Volume)
      stride = {s, s, s}, pad = {p, p, p}, dil = {1, 1, 1};
    else
      stride = {1, s, s}, pad = {0, p, p}, dil = {1, 1, 1};
    const int64_t kvol = o_.layout == Layout::Volume ? k * k * k : k * k;
    torch::Tensor y =
        at::hasMKLDNN() ? at::mkldnn_convolution(x.contiguous(), w, b, pad, stride, dil, o_.groups)
        : is_image      ? torch::conv2d(x, w, b, stride, pad, dil, o_.groups)
                        : torch::conv3d(x, w, b, stride, pad, dil, o_.groups);
    last_flops_ = 2 * (y.numel() / std::max<int64_t>(1, y.size(0))) * (o_.in / o_.groups) * kvol;
    return o_.relu ? octb::relu(y) : y;
  }
  x = o_.layout == Layout::Image ? conv2_->forward(x) : conv3_->forward(x);
  const int64_t kvol =
      o_.layout == Layout::Volume ? o_.kernel * o_.kernel * o_.kernel : o_.kernel * o_.kernel;
  last_flops_ = 2 * (x.numel() / std::max<int64_t>(1, x.size(0))) * (o_.in / o_.groups) * kvol;
  x = o_.layout == Layout::Image ? bn2_->forward(x) : bn3_->forward(x);
  return o_.relu ? octb::relu(x) : x;
}

torch::Tensor avg_pool2(const torch::Tensor& x, Layout layout) {
  if (layout == Layout::Image) return torch::avg_pool2d(x, 2, 2, 0, /*ceil_mode=*/true);
  // LibTorch 1.13 has no bf16 avg_pool3d on the CPU. Autocast runs it in fp32 (and
  // is left to do so); a network frozen in bf16 has no autocast: pool in fp32, go on
  // in bf16
  if (x.scalar_type() == torch::kBFloat16 && x.is_cpu() && !at::autocast::is_cpu_enabled())
    return avg_pool2(x.to(torch::kFloat32), layout).to(torch::kBFloat16);
  if (layout == Layout::Slices) return torch::avg_pool3d(x, {1, 2, 2}, {1, 2, 2}, 0, true);
  return torch::avg_pool3d(x, 2, 2, 0, true);
}

torch::Tensor pad_channels(const torch::Tensor& x, int64_t out) {
  const int64_t in = x.size(1);
  if (in == out) return x;
  const int64_t extra = out - in;
  const int64_t before = (extra + 1) / 2, after = extra - before;
  std::vector<int64_t> pad(2 * (x.dim() - 2), 0);
  pad.push_back(before);
  pad.push_back(after);
  return torch::constant_pad_nd(x, pad, 0);
}

torch::Tensor shortcut(const torch::Tensor& x, Layout layout, int64_t stride, int64_t out) {
  auto y = stride > 1 ? avg_pool2(x, layout) : x;
  return pad_channels(y, out);
}

torch::Tensor global_avg_pool(const torch::Tensor& x) {
  std::vector<int64_t> dims;
  for (int64_t d = 2; d < x.dim(); ++d) dims.push_back(d);
  return x.mean(dims);
}

StemImpl::StemImpl(Layout layout, int64_t in_channels, double width) {
  const int64_t c48 = scaled(48, width), c64 = scaled(64, width);
  seq_->push_back(ConvBn(ConvBnOptions(layout, in_channels, c48, 3)));
  seq_->push_back(ConvBn(ConvBnOptions(layout, c48, c64, 3).with_stride(2)));
  for (int i = 0; i < 3; ++i) seq_->push_back(ConvBn(ConvBnOptions(layout, c64, c64, 3)));
  register_module("stem", seq_);
  out_ = c64;
}

torch::Tensor StemImpl::forward(torch::Tensor x) { return seq_->forward(x); }

HeadImpl::HeadImpl(int64_t in, int64_t outputs) {
  fc_ = register_module("fc", torch::nn::Linear(in, outputs));
  truncated_normal_(fc_->weight);
  torch::NoGradGuard ng;
  fc_->bias.zero_();
}

torch::Tensor HeadImpl::forward(torch::Tensor x) { return fc_->forward(global_avg_pool(x)); }

int64_t count_flops(torch::nn::Module& net, const InputShape& input) {
  torch::NoGradGuard ng;
  const bool was_training = net.is_training();
  net.eval();
  auto sizes = input.sizes();
  sizes.insert(sizes.begin(), 1);
  int64_t flops = 0;
  if (auto* pn = dynamic_cast<Network*>(&net)) pn->forward(torch::zeros(sizes));
  for (const auto& m : net.modules(/*include_self=*/false)) {
    if (auto c = std::dynamic_pointer_cast<ConvBnImpl>(m)) flops += c->last_flops();
    if (auto l = std::dynamic_pointer_cast<torch::nn::LinearImpl>(m))
      flops += 2 * l->options.in_features() * l->options.out_features();
  }
  if (was_training) net.train();
  return flops;
}

void check_divisible_by_8(const InputShape& s, const char* arch) {
  const size_t first = s.layout == Layout::Slices ? 1 : 0;  // slices keep their depth
  for (size_t i = first; i < s.spatial.size(); ++i)
    if (s.spatial[i] <= 0 || s.spatial[i] % 8 != 0)
      throw InputError(fmt::format(
          "architecture '{}': input {} must have spatial sizes divisible by 8", arch, s.str()));
}

}  // namespace octb
