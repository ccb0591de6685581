// DenseNet3D: an architecture added the way a user adds one, as an
// out-of-tree plugin (docs/plugins.md), and compared with the paper's on the
// real needle data (README, "Real data").
//
// The published stem (scaled by `width`), then three dense blocks with a
// transition between them, then the standard regression head. A dense layer
// (Huang et al. 2017, "Densely connected convolutional networks") is a 1x1x1
// bottleneck to bottleneck*growth channels and a 3x3x3 convolution to
// `growth` channels, concatenated to its input; a transition is a 1x1x1
// convolution to compression*C channels and average pooling by 2. Every
// convolution is octbench's ConvBn (convolution, BatchNorm, octb::relu), so
// saliency maps and the frozen inference path cover it, and forward() has no
// data-dependent control flow (traceable).
#include <octbench/architecture.h>
#include <octbench/layers.h>
#include <octbench/plugin_registrar.h>

#include <algorithm>

namespace {

using octb::ConvBn;
using octb::ConvBnOptions;
using octb::Layout;

class DenseLayerImpl : public torch::nn::Module {
 public:
  DenseLayerImpl(Layout l, int64_t in, int64_t growth, int64_t bottleneck) {
    a_ = register_module("bottleneck", ConvBn(ConvBnOptions(l, in, bottleneck * growth, 1)));
    b_ = register_module("conv", ConvBn(ConvBnOptions(l, bottleneck * growth, growth, 3)));
  }
  torch::Tensor forward(const torch::Tensor& x) {
    return torch::cat({x, b_->forward(a_->forward(x))}, 1);
  }

 private:
  ConvBn a_{nullptr}, b_{nullptr};
};
TORCH_MODULE(DenseLayer);

class DenseNet3dImpl : public octb::Network {
 public:
  explicit DenseNet3dImpl(const octb::ArchitectureConfig& c) : layout_(c.input.layout) {
    const double width = c.params.get_real("width");
    const int64_t growth = octb::scaled(c.params.get_int("growth"), width);
    const int64_t layers = c.params.get_int("block_layers");
    const int64_t bottleneck = c.params.get_int("bottleneck");
    const double compression = c.params.get_real("compression");
    stem_ = register_module("stem", octb::Stem(layout_, c.input.channels, width));
    int64_t ch = stem_->out_channels();
    for (int block = 0; block < 3; ++block) {
      torch::nn::Sequential dense;
      for (int64_t i = 0; i < layers; ++i) {
        dense->push_back(DenseLayer(layout_, ch, growth, bottleneck));
        ch += growth;
      }
      blocks_.push_back(register_module("block" + std::to_string(block + 1), dense));
      if (block < 2) {
        const int64_t out =
            std::max<int64_t>(1, static_cast<int64_t>(compression * static_cast<double>(ch)));
        transitions_.push_back(register_module("transition" + std::to_string(block + 1),
                                               ConvBn(ConvBnOptions(layout_, ch, out, 1))));
        ch = out;
      }
    }
    head_ = register_module("head", octb::Head(ch, c.outputs));
  }
  torch::Tensor forward(torch::Tensor x) override {
    x = stem_->forward(x);
    for (size_t b = 0; b < blocks_.size(); ++b) {
      x = blocks_[b]->forward(x);
      if (b < transitions_.size()) x = octb::avg_pool2(transitions_[b]->forward(x), layout_);
    }
    return head_->forward(x);
  }

 private:
  Layout layout_;
  octb::Stem stem_{nullptr};
  std::vector<torch::nn::Sequential> blocks_;
  std::vector<ConvBn> transitions_;
  octb::Head head_{nullptr};
};

struct DenseNet3d {
  static std::string help() {
    return "plugin: DenseNet3D (published stem, 3 dense blocks of bottleneck + conv3 layers, "
           "transitions with compression)";
  }
  static std::vector<octb::ParamSpec> params() {
    return {
        octb::ParamSpec::integer("growth", 24, 1, 512,
                                 "channels each dense layer adds (scaled by width)"),
        octb::ParamSpec::integer("block_layers", 4, 1, 64, "dense layers per block"),
        octb::ParamSpec::integer("bottleneck", 4, 1, 16,
                                 "the 1x1x1 bottleneck's channels, as a multiple of growth"),
        octb::ParamSpec::real("compression", 0.5, 0.05, 1.0,
                              "a transition keeps this share of the channels"),
    };
  }
  static std::vector<Layout> layouts() { return {Layout::Volume, Layout::Image, Layout::Slices}; }
  static std::shared_ptr<octb::Network> create(const octb::ArchitectureConfig& c) {
    // the stem halves once and each of the two transitions once more
    octb::check_divisible_by_8(c.input, "densenet3d");
    return std::make_shared<DenseNet3dImpl>(c);
  }
};

void register_densenet3d(octb::PluginRegistrar& r) { r.architecture<DenseNet3d>("densenet3d"); }

}  // namespace

extern "C" OCTB_PLUGIN_EXPORT OctbPluginInfo octbench_plugin_info() {
  return {OCTB_PLUGIN_API_VERSION, "densenet3d", "1.0.0", &register_densenet3d};
}
