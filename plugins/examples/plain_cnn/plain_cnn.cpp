// Example out-of-tree plugin: a plain CNN (no shortcuts, no branches) that
// registers as architecture "plain_cnn" and trains through the same path as
// the built-in architectures, and a metric, "max_ae", that the tables show as
// a column of their own. See docs/plugins.md.
#include <octbench/architecture.h>
#include <octbench/layers.h>
#include <octbench/metric.h>
#include <octbench/plugin_registrar.h>

namespace {

// conv3 stride 1 -> conv3 stride 2, three times, doubling the width; then the
// standard regression head (global average pooling + linear).
class PlainCnnImpl : public octb::Network {
 public:
  explicit PlainCnnImpl(const octb::ArchitectureConfig& c) {
    using octb::ConvBn;
    using octb::ConvBnOptions;
    const auto layout = c.input.layout;
    int64_t in = c.input.channels;
    int64_t width = octb::scaled(c.params.get_int("base_width"), c.params.get_real("width"));
    for (int stage = 0; stage < 3; ++stage) {
      body_->push_back(ConvBn(ConvBnOptions(layout, in, width, 3)));
      body_->push_back(ConvBn(ConvBnOptions(layout, width, width, 3).with_stride(2)));
      in = width;
      width *= 2;
    }
    register_module("body", body_);
    head_ = register_module("head", octb::Head(in, c.outputs));
  }
  torch::Tensor forward(torch::Tensor x) override { return head_->forward(body_->forward(x)); }

 private:
  torch::nn::Sequential body_;
  octb::Head head_{nullptr};
};

struct PlainCnn {
  static std::string help() {
    return "example plugin: plain CNN, 3 stages of conv3 + strided conv3";
  }
  static std::vector<octb::ParamSpec> params() {
    return {octb::ParamSpec::integer("base_width", 16, 1, 512, "channels of the first stage")};
  }
  static std::vector<octb::Layout> layouts() {
    return {octb::Layout::Volume, octb::Layout::Image, octb::Layout::Slices};
  }
  static std::shared_ptr<octb::Network> create(const octb::ArchitectureConfig& c) {
    octb::check_divisible_by_8(c.input, "plain_cnn");
    return std::make_shared<PlainCnnImpl>(c);
  }
};

// The largest absolute error over a sample's outputs, mean ± std over samples.
octb::MetricValue max_abs_error(const Eigen::MatrixXd& pred, const Eigen::MatrixXd& truth) {
  const Eigen::VectorXd per = (pred - truth).cwiseAbs().rowwise().maxCoeff();
  const double mean = per.mean();
  const double var = per.size() > 1
                         ? (per.array() - mean).square().sum() / static_cast<double>(per.size() - 1)
                         : 0.0;
  return {mean, std::sqrt(var)};
}

void register_plain_cnn(octb::PluginRegistrar& r) {
  r.architecture<PlainCnn>("plain_cnn");
  // label, decimals (position, orientation), ± shown, higher is better, order (after aCC)
  r.add(octb::make_metric_entry(
      "max_ae",
      "example plugin: largest absolute error over a sample's axes, mean ± std over samples",
      "label", max_abs_error, octb::MetricColumn{"max AE", 2, 3, true, false, 40}, ""));
}

}  // namespace

extern "C" OCTB_PLUGIN_EXPORT OctbPluginInfo octbench_plugin_info() {
  return {OCTB_PLUGIN_API_VERSION, "plain_cnn", "1.0.0", &register_plain_cnn};
}
