// ResNetA3D, ResNetB3D (bottleneck) and ResNeXt3D (grouped bottleneck), as in
// the authors' public code (docs/architectures.md). Every module's first block
// halves each strided axis and doubles the widths; shortcuts are parameter-free.
#include "octbench/architecture.h"
#include "octbench/layers.h"

namespace octb {
namespace {

enum class BlockKind { Basic, Bottleneck, Grouped };

class ResBlockImpl : public torch::nn::Module {
 public:
  ResBlockImpl(Layout layout, BlockKind kind, int64_t in, int64_t out, int64_t bottleneck,
               int64_t cardinality, int64_t stride)
      : layout_(layout), out_(out), stride_(stride) {
    if (kind == BlockKind::Basic) {
      body_->push_back(ConvBn(ConvBnOptions(layout, in, out, 3).with_stride(stride)));
      body_->push_back(ConvBn(ConvBnOptions(layout, out, out, 3).with_relu(false)));
    } else {
      const int64_t b = kind == BlockKind::Grouped ? bottleneck * cardinality : bottleneck;
      const int64_t g = kind == BlockKind::Grouped ? cardinality : 1;
      body_->push_back(ConvBn(ConvBnOptions(layout, in, b, 1)));
      body_->push_back(ConvBn(ConvBnOptions(layout, b, b, 3).with_stride(stride).with_groups(g)));
      body_->push_back(ConvBn(ConvBnOptions(layout, b, out, 1).with_relu(false)));
    }
    register_module("body", body_);
  }
  torch::Tensor forward(torch::Tensor x) {
    return octb::relu(shortcut(x, layout_, stride_, out_) + body_->forward(x));
  }

 private:
  Layout layout_;
  int64_t out_, stride_;
  torch::nn::Sequential body_;
};
TORCH_MODULE(ResBlock);

struct ResNetSpec {
  BlockKind kind;
  std::vector<int> blocks;  // per module
  int64_t base_out;         // doubled at each module's first block
  int64_t base_bottleneck;  // doubled likewise (0 for Basic)
  int64_t cardinality;      // Grouped only
};

class ResNetImpl : public Network {
 public:
  ResNetImpl(const ArchitectureConfig& c, const ResNetSpec& spec) {
    const double w = c.params.get_real("width");
    const Layout layout = c.input.layout;
    stem_ = register_module("initial", Stem(layout, c.input.channels, w));
    int64_t in = stem_->out_channels();
    int64_t out = spec.base_out, b = spec.base_bottleneck;
    for (size_t m = 0; m < spec.blocks.size(); ++m) {
      out *= 2;
      b *= 2;
      for (int i = 0; i < spec.blocks[m]; ++i) {
        const int64_t o = scaled(out, w);
        const int64_t bb = spec.kind == BlockKind::Basic ? 0 : scaled(b, w);
        modules_->push_back(
            ResBlock(layout, spec.kind, in, o, bb, spec.cardinality, i == 0 ? 2 : 1));
        in = o;
      }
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

std::vector<Layout> all_layouts() { return {Layout::Volume, Layout::Image, Layout::Slices}; }

struct ResNetA {
  static std::string help() { return "ResNetA3D: basic residual blocks [2, 2], widths 128/256"; }
  static std::vector<ParamSpec> params() { return {}; }
  static std::vector<Layout> layouts() { return all_layouts(); }
  static std::shared_ptr<Network> create(const ArchitectureConfig& c) {
    check_divisible_by_8(c.input, "resnet_a");
    return std::make_shared<ResNetImpl>(c, ResNetSpec{BlockKind::Basic, {2, 2}, 64, 0, 1});
  }
};

struct ResNetB {
  static std::string help() {
    return "ResNetB3D: bottleneck blocks [4, 5], out 128/256, bottleneck 64/128";
  }
  static std::vector<ParamSpec> params() { return {}; }
  static std::vector<Layout> layouts() { return all_layouts(); }
  static std::shared_ptr<Network> create(const ArchitectureConfig& c) {
    check_divisible_by_8(c.input, "resnet_b");
    return std::make_shared<ResNetImpl>(c, ResNetSpec{BlockKind::Bottleneck, {4, 5}, 64, 32, 1});
  }
};

struct ResNeXt {
  static std::string help() {
    return "ResNeXt3D: grouped bottleneck blocks [4, 5], out 128/256, C paths of width b";
  }
  static std::vector<ParamSpec> params() {
    return {ParamSpec::integer("cardinality", 16, 1, 64, "parallel paths C (grouped convolution)"),
            ParamSpec::integer("bottleneck", 6, 1, 256,
                               "path width b, doubled at each module (6 -> 12/24 = published)")};
  }
  static std::vector<Layout> layouts() { return all_layouts(); }
  static std::shared_ptr<Network> create(const ArchitectureConfig& c) {
    check_divisible_by_8(c.input, "resnext");
    return std::make_shared<ResNetImpl>(c, ResNetSpec{BlockKind::Grouped,
                                                      {4, 5},
                                                      64,
                                                      c.params.get_int("bottleneck"),
                                                      c.params.get_int("cardinality")});
  }
};

}  // namespace

OCTB_REGISTER_ARCHITECTURE(ResNetA, "resnet_a");
OCTB_REGISTER_ARCHITECTURE(ResNetB, "resnet_b");
OCTB_REGISTER_ARCHITECTURE(ResNeXt, "resnext");

}  // namespace octb
