// Inception3D / Inception2D / slice-wise Inception, with residual, concat or no
// long-range links (docs/architectures.md; widths from the authors' code).
#include "octbench/architecture.h"
#include "octbench/layers.h"

namespace octb {
namespace {

using Widths = std::array<int64_t, 5>;

Widths scale(const Widths& d, double w) {
  Widths o;
  for (size_t i = 0; i < 5; ++i) o[i] = scaled(d[i], w);
  return o;
}

// Three paths, concatenated (d0 + d2 + d4 channels).
class InceptionPathsImpl : public torch::nn::Module {
 public:
  InceptionPathsImpl(Layout l, int64_t in, const Widths& d, int64_t s) {
    p1_ = register_module("path1", ConvBn(ConvBnOptions(l, in, d[0], 1).with_stride(s)));
    p2a_ = register_module("path2a", ConvBn(ConvBnOptions(l, in, d[1], 1)));
    p2b_ = register_module("path2b", ConvBn(ConvBnOptions(l, d[1], d[2], 3).with_stride(s)));
    p3a_ = register_module("path3a", ConvBn(ConvBnOptions(l, in, d[3], 1)));
    p3b_ = register_module("path3b", ConvBn(ConvBnOptions(l, d[3], d[4], 3)));
    p3c_ = register_module("path3c", ConvBn(ConvBnOptions(l, d[4], d[4], 3).with_stride(s)));
    out_ = d[0] + d[2] + d[4];
  }
  torch::Tensor forward(const torch::Tensor& x) {
    return torch::cat({p1_->forward(x), p2b_->forward(p2a_->forward(x)),
                       p3c_->forward(p3b_->forward(p3a_->forward(x)))},
                      1);
  }
  int64_t out() const { return out_; }

 private:
  ConvBn p1_{nullptr}, p2a_{nullptr}, p2b_{nullptr}, p3a_{nullptr}, p3b_{nullptr}, p3c_{nullptr};
  int64_t out_ = 0;
};
TORCH_MODULE(InceptionPaths);

// Normal block: ReLU(0.8 * conv1(paths(x)) + x).
class NormalBlockImpl : public torch::nn::Module {
 public:
  NormalBlockImpl(Layout l, int64_t in, const Widths& d) {
    paths_ = register_module("paths", InceptionPaths(l, in, d, 1));
    proj_ =
        register_module("project", ConvBn(ConvBnOptions(l, paths_->out(), in, 1).with_relu(false)));
  }
  torch::Tensor forward(torch::Tensor x) {
    return octb::relu(0.8 * proj_->forward(paths_->forward(x)) + x);
  }

 private:
  InceptionPaths paths_{nullptr};
  ConvBn proj_{nullptr};
};
TORCH_MODULE(NormalBlock);

// Reduction block: 0.8 * paths(x, stride 2) + zero-padded avg-pool(x); no ReLU.
class ReductionBlockImpl : public torch::nn::Module {
 public:
  ReductionBlockImpl(Layout l, int64_t in, const Widths& d) : layout_(l) {
    paths_ = register_module("paths", InceptionPaths(l, in, d, 2));
  }
  torch::Tensor forward(torch::Tensor x) {
    auto y = paths_->forward(x);
    return 0.8 * y + shortcut(x, layout_, 2, y.size(1));
  }
  int64_t out() const { return paths_->out(); }

 private:
  Layout layout_;
  InceptionPaths paths_{nullptr};
};
TORCH_MODULE(ReductionBlock);

enum class Link { Residual, Concat, None };

class InceptionModuleImpl : public torch::nn::Module {
 public:
  InceptionModuleImpl(Layout l, int64_t in, const Widths& red, const Widths& normal, int blocks,
                      Link link)
      : layout_(l), link_(link) {
    auto r = ReductionBlock(l, in, red);
    out_ = r->out();
    body_->push_back(r);
    for (int i = 0; i < blocks; ++i) body_->push_back(NormalBlock(l, out_, normal));
    register_module("body", body_);
    if (link == Link::Residual)
      link_conv_ = register_module("link", ConvBn(ConvBnOptions(l, in, out_, 1).with_stride(2)));
    else if (link == Link::Concat)
      link_conv_ = register_module("link", ConvBn(ConvBnOptions(l, 2 * out_, out_, 1)));
  }
  torch::Tensor forward(torch::Tensor x) {
    auto y = body_->forward(x);
    switch (link_) {
      case Link::Residual:
        return 0.5 * y + link_conv_->forward(x);
      case Link::Concat:
        return link_conv_->forward(torch::cat({y, shortcut(x, layout_, 2, out_)}, 1));
      case Link::None:
        break;
    }
    return y;
  }
  int64_t out() const { return out_; }

 private:
  Layout layout_;
  Link link_;
  int64_t out_ = 0;
  torch::nn::Sequential body_;
  ConvBn link_conv_{nullptr};
};
TORCH_MODULE(InceptionModule);

class InceptionImpl : public Network {
 public:
  explicit InceptionImpl(const ArchitectureConfig& c) {
    const double w = c.params.get_real("width");
    const std::string& ls = c.params.get_string("link");
    const Link link = ls == "residual" ? Link::Residual
                      : ls == "concat" ? Link::Concat
                                       : Link::None;
    const Layout l = c.input.layout;
    stem_ = register_module("initial", Stem(l, c.input.channels, w));
    const std::array<Widths, 2> red{{{30, 64, 64, 64, 64}, {40, 86, 86, 86, 86}}};
    const std::array<Widths, 2> normal{{{20, 42, 42, 42, 42}, {30, 64, 64, 64, 64}}};
    const std::array<int, 2> blocks{3, 4};
    int64_t in = stem_->out_channels();
    for (size_t m = 0; m < 2; ++m) {
      auto mod = InceptionModule(l, in, scale(red[m], w), scale(normal[m], w), blocks[m], link);
      in = mod->out();
      modules_->push_back(mod);
    }
    register_module("modules", modules_);
    head_ = register_module("head", Head(in, c.outputs));
  }
  torch::Tensor forward(torch::Tensor x) override {
    return head_->forward(modules_->forward(stem_->forward(x)));
  }

 private:
  Stem stem_{nullptr};
  torch::nn::Sequential modules_;
  Head head_{nullptr};
};

struct Inception {
  static std::string help() {
    return "Inception3D (Inception2D on images, 1x3x3 on slices): modules [3, 4], channels "
           "64/158/212";
  }
  static std::vector<ParamSpec> params() {
    return {ParamSpec::choice("link", "residual", {"residual", "concat", "none"},
                              "long-range link from module input to module output")};
  }
  static std::vector<Layout> layouts() { return {Layout::Volume, Layout::Image, Layout::Slices}; }
  static std::shared_ptr<Network> create(const ArchitectureConfig& c) {
    check_divisible_by_8(c.input, "inception");
    return std::make_shared<InceptionImpl>(c);
  }
};

}  // namespace

OCTB_REGISTER_ARCHITECTURE(Inception, "inception");

}  // namespace octb
