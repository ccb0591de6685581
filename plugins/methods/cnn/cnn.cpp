// Method "cnn": a representation, an architecture and a label split
// (6d: one network; 3d: position and orientation networks; 1d: six networks),
// trained as published (docs/training.md) and used as one 6D pose predictor.
#include <fmt/format.h>
#include <fmt/ranges.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>

#include "octbench/architecture.h"
#include "octbench/atomic_file.h"
#include "octbench/dataset.h"
#include "octbench/error.h"
#include "octbench/evaluation.h"
#include "octbench/frozen_network.h"
#include "octbench/layers.h"
#include "octbench/method.h"
#include "octbench/pose.h"
#include "octbench/representation.h"
#include "octbench/stable_hash.h"
#include "octbench/trainer.h"

namespace octb {
namespace {

std::vector<std::vector<int64_t>> label_groups(const std::string& split) {
  if (split == "6d") return {{0, 1, 2, 3, 4, 5}};
  if (split == "3d") return {{0, 1, 2}, {3, 4, 5}};
  return {{0}, {1}, {2}, {3}, {4}, {5}};
}

// Predictive uncertainty (docs/metrics.md, "Uncertainty"): what the `uncertainty`
// parameter asks of each network.
struct UncertaintyMode {
  bool gaussian = false;  // a Gaussian head: K means, then K log-variances, trained on the NLL
  bool mc = false;        // MC dropout: a dropout head, T stochastic passes at prediction
  explicit UncertaintyMode(const std::string& u)
      : gaussian(u == "gaussian" || u == "gaussian_mc_dropout"),
        mc(u == "mc_dropout" || u == "gaussian_mc_dropout") {}
  bool any() const { return gaussian || mc; }
};

// The features the architecture's network gives the dropout head of MC dropout.
constexpr int64_t kHeadFeatures = 64;

// An architecture's network with the dropout head of MC dropout: its outputs
// (kHeadFeatures of them) -> ReLU -> dropout -> a linear layer to the means (and
// log-variances). The dropout is active in training and, while `stochastic`, in
// evaluation too (the T passes of MC dropout); BatchNorm stays in eval mode.
class DropoutHeadNetwork : public Network {
 public:
  DropoutHeadNetwork(std::shared_ptr<Network> body, int64_t outputs, double p)
      : body_(register_module("body", std::move(body))),
        fc_(register_module("head", torch::nn::Linear(kHeadFeatures, outputs))),
        p_(p) {}
  torch::Tensor forward(torch::Tensor x) override {
    auto f = torch::relu(body_->forward(x));
    return fc_->forward(torch::dropout(f, p_, is_training() || stochastic_));
  }
  bool honours_guided_backprop() const override { return body_->honours_guided_backprop(); }
  std::string notes() const override {
    const std::string n = body_->notes();
    return fmt::format("dropout head ({} features, p {}){}", kHeadFeatures, p_,
                       n.empty() ? "" : "; " + n);
  }
  void set_stochastic(bool on) { stochastic_ = on; }

 private:
  std::shared_ptr<Network> body_;
  torch::nn::Linear fc_;
  double p_;
  bool stochastic_ = false;
};

// The Gaussian NLL of Laves et al.'s nll_criterion_gaussian per output: the mean
// over volumes and outputs of exp(-s) (y - mu)^2 + s, s the predicted log-variance.
torch::Tensor gaussian_nll_loss(const torch::Tensor& out, const torch::Tensor& y) {
  const int64_t k = y.size(1);
  auto mu = out.slice(1, 0, k), s = out.slice(1, k, 2 * k);
  return (torch::exp(-s) * (y - mu).pow(2) + s).mean();
}

// Outputs [N, K'] of `net` on x in batches of 32, eager, in eval mode, without gradients.
torch::Tensor forward_batches(Network& net, const torch::Tensor& x) {
  torch::NoGradGuard ng;
  net.eval();
  std::vector<torch::Tensor> out;
  for (int64_t i = 0; i < x.size(0); i += 32)
    out.push_back(net.forward(x.slice(0, i, std::min(x.size(0), i + 32))));
  return out.empty() ? torch::empty({0, 0}) : torch::cat(out, 0);
}

class CnnMethod : public Method {
 public:
  explicit CnnMethod(const Params& p)
      : params_(p),
        arch_(p.get_component("architecture").name),
        repr_(p.get_component("representation").name),
        split_(p.get_string("split")),
        arch_params_(p.get_component("architecture").params),
        repr_params_(p.get_component("representation").params),
        mode_(p.get_string("uncertainty")),
        mc_samples_(p.get_int("mc_samples")),
        dropout_(p.get_real("dropout")) {
    for (const auto& i : check(p)) throw InputError(i.message);
    representation_ = representations().at(repr_).create(repr_params_);
  }

  static std::string help() {
    return "a CNN: representation -> architecture, one network per label group";
  }
  static bool is_default() { return true; }  // a suite cell or `train` that names no method
  static std::vector<ParamSpec> params() {
    return {ParamSpec::component("architecture", "architecture", "inception",
                                 "the network: a registered architecture and its parameters"),
            ParamSpec::component("representation", "representation", "vol",
                                 "its input: a registered representation and its parameters"),
            ParamSpec::choice("split", "3d", {"6d", "3d", "1d"},
                              "label split: one, two or six networks"),
            ParamSpec::choice(
                "uncertainty", "none", {"none", "gaussian", "mc_dropout", "gaussian_mc_dropout"},
                "predictive uncertainty: a Gaussian head trained on the NLL (aleatoric), MC "
                "dropout (epistemic), or both (their sum)")
                .unkeyed_at_default(),
            ParamSpec::integer("mc_samples", 20, 2, 1000,
                               "MC dropout: stochastic passes per volume at prediction")
                .unkeyed_at_default(),
            ParamSpec::real("dropout", 0.2, 0.01, 0.9, "MC dropout: the head's dropout rate")
                .unkeyed_at_default()};
  }
  // The architecture must accept the representation's layout.
  static std::vector<ParamIssue> check(const Params& p) {
    const auto& an = p.get_component("architecture").name;
    const auto& rn = p.get_component("representation").name;
    const auto& ae = architectures().at(an);
    const auto& re = representations().at(rn);
    if (ae.accepts(re.layout)) return {};
    return {{"representation",
             fmt::format("architecture '{}' does not accept representation '{}' ({} input)", an, rn,
                         to_string(re.layout))}};
  }
  static std::map<std::string, std::string> columns(const Params& p) {
    std::map<std::string, std::string> c{{"architecture", p.get_component("architecture").name},
                                         {"representation", p.get_component("representation").name},
                                         {"split", p.get_string("split")}};
    if (p.get_string("uncertainty") != "none") c["uncertainty"] = p.get_string("uncertainty");
    return c;
  }
  // dataset-ARCH[params given, but the width a scale sets]-REPR-SPLIT
  static std::string cell_label(const Params& p, const std::map<std::string, ParamValue>& given) {
    std::string extra;
    if (auto it = given.find("architecture"); it != given.end())
      if (const ComponentValue* c = as_component(it->second))
        for (const auto& [k, v] : c->params) {
          if (k == "width") continue;
          std::string text = format_value(v);
          for (const auto& spec : architectures().at(c->name).params)
            if (spec.name == k && spec.is_file)  // a file by its name: nets/my_net.pt -> my_net
              text = std::filesystem::path(text).stem().string();
          extra += (extra.empty() ? "" : ",") + k + "=" + text;
        }
    const std::string& u = p.get_string("uncertainty");
    return fmt::format("{}{}-{}-{}{}", p.get_component("architecture").name,
                       extra.empty() ? "" : "[" + extra + "]",
                       p.get_component("representation").name, p.get_string("split"),
                       u == "none" ? "" : "-" + u);
  }

  nlohmann::json config() const override { return method_config("cnn", params_); }
  nlohmann::json training_summary() const override { return summary_; }
  std::vector<std::string> network_names() const override {
    if (split_ == "6d") return {"pose"};
    if (split_ == "3d") return {"position", "orientation"};
    return {std::begin(kPoseComponents), std::end(kPoseComponents)};
  }

  void fit(const FitContext& ctx) override {
    const Dataset& d = *ctx.data;
    if (d.split("train").empty())
      throw InputError(fmt::format(
          "dataset '{}' has an empty training split: the cnn method needs training volumes "
          "(make the dataset with a train share > 0, e.g. `octbench simulate --split 120,40,40`)",
          d.path()));
    shape_ = representation_->output_shape(d.meta().shape);
    auto x_train = inputs(d, d.split("train"));
    auto x_val = inputs(d, d.split("val"));
    mean_ = x_train.mean(0);  // training-set mean, saved with the model
    x_train -= mean_;
    if (x_val.size(0)) x_val -= mean_;
    Eigen::MatrixXd y_tr = select_rows(d.poses(), d.split("train"));
    lo_ = y_tr.colwise().minCoeff().transpose();
    hi_ = y_tr.colwise().maxCoeff().transpose();
    auto y_train = scale(y_tr), y_val = scale(select_rows(d.poses(), d.split("val")));
    std::filesystem::create_directories(ctx.work_dir);
    nets_.clear();
    summary_ = {{"networks", nlohmann::json::array()}};
    const auto groups = label_groups(split_);
    const std::string hash = config_hash(ctx);
    double seconds = 0, peak_rss = 0, cpu_seconds = 0;
    bool cpu_known = true;  // every network's CPU time measured
    int64_t samples = 0;
    for (size_t k = 0; k < groups.size(); ++k) {
      torch::manual_seed(ctx.train.seed * 7919 + k);
      auto net = make_net(static_cast<int64_t>(groups[k].size()));
      if (ctx.log) {
        auto in = shape_.sizes();
        std::string dims;
        for (auto v : in) dims += (dims.empty() ? "" : " x ") + std::to_string(v);
        ctx.log(
            fmt::format("network {} ({}): {} on {} input {} ({}), {} parameters, {} training / {} "
                        "validation volumes",
                        k, network_names()[k], arch_, repr_, dims, to_string(shape_.layout),
                        count_parameters(*net), x_train.size(0), x_val.size(0)) +
            (net->notes().empty() ? "" : "; " + net->notes()));
      }
      auto cols = torch::tensor(groups[k]);
      TrainData td{x_train, y_train.index_select(1, cols), x_val, y_val.index_select(1, cols),
                   mode_.gaussian ? LossFn(gaussian_nll_loss) : LossFn()};
      auto r = train_network(
          *net, td, ctx.train, static_cast<int64_t>(k),
          (std::filesystem::path(ctx.work_dir) / fmt::format("checkpoint-{}.pt", k)).string(), hash,
          ctx.resume, ctx.on_epoch);
      net->to(torch::kCPU);
      nets_.push_back(net);
      seconds += r.seconds;
      cpu_known = cpu_known && r.cpu_seconds >= 0;
      cpu_seconds += std::max(0.0, r.cpu_seconds);
      samples += static_cast<int64_t>(r.samples_per_s * r.seconds + 0.5);
      peak_rss = std::max(peak_rss, r.peak_rss_mib);
      summary_["networks"].push_back(
          {{"outputs", groups[k]},
           {"epochs", r.curve.size()},
           {"best_epoch", r.best_epoch},
           {"best_val_mse", r.best_val},
           {"seconds", r.seconds},
           {"cpu_seconds", r.cpu_seconds >= 0 ? nlohmann::json(r.cpu_seconds) : nlohmann::json()},
           {"samples_per_s", r.samples_per_s},
           {"resumed", r.resumed},
           {"peak_rss_mib", r.peak_rss_mib},
           {"rss_first_epoch_mib", r.curve.empty() ? 0.0 : r.curve.front().rss_mib},
           {"rss_last_epoch_mib", r.curve.empty() ? 0.0 : r.curve.back().rss_mib}});
    }
    summary_["seconds"] = seconds;
    summary_["cpu_seconds"] = cpu_known ? nlohmann::json(cpu_seconds) : nlohmann::json();
    summary_["samples_per_s"] = seconds > 0 ? samples / seconds : 0;
    summary_["peak_rss_mib"] = peak_rss;
    summary_["parameters"] = count_parameters(*nets_.front());
    summary_["config_hash"] = hash;
  }

  Predictions predict(const Dataset& d, const std::vector<int64_t>& idx) override {
    if (nets_.empty()) throw Error("cnn: predict() before fit() or load()");
    auto x = inputs(d, idx);
    if (x.size(0)) x -= mean_;
    Eigen::MatrixXd out(static_cast<Eigen::Index>(idx.size()), 6);
    Eigen::MatrixXd var = Eigen::MatrixXd::Zero(out.rows(), mode_.any() ? 6 : 0);
    const auto groups = label_groups(split_);
    for (size_t k = 0; k < groups.size(); ++k) {
      const auto kk = static_cast<int64_t>(groups[k].size());
      torch::Tensor mean, variance;  // [N, K] in the scaled units
      if (!mode_.any()) {
        mean = predict_batches(*nets_[k], x, 32, "cpu");
      } else if (!mode_.mc) {
        auto o = forward_batches(*nets_[k], x);
        mean = o.slice(1, 0, kk);
        variance = torch::exp(o.slice(1, kk, 2 * kk));
      } else {
        // T passes with the head's dropout on, from a fixed seed: the same
        // model gives the same predictions (docs/metrics.md, "Uncertainty")
        auto& head = dynamic_cast<DropoutHeadNetwork&>(*nets_[k]);
        torch::manual_seed(static_cast<uint64_t>(mc_samples_) * 1000003 + k);
        head.set_stochastic(true);
        std::vector<torch::Tensor> passes;
        for (int64_t t = 0; t < mc_samples_; ++t) passes.push_back(forward_batches(head, x));
        head.set_stochastic(false);
        auto all = torch::stack(passes, 0).to(torch::kFloat64);  // [T, N, K']
        mean = all.slice(2, 0, kk).mean(0);
        variance = all.slice(2, 0, kk).var(0, /*unbiased=*/false);  // epistemic: over the T passes
        if (mode_.gaussian) variance = variance + torch::exp(all.slice(2, kk, 2 * kk)).mean(0);
      }
      auto p = mean.to(torch::kFloat64).contiguous();
      auto a = p.accessor<double, 2>();
      for (Eigen::Index i = 0; i < out.rows(); ++i)
        for (int64_t c = 0; c < kk; ++c) {
          const auto col = groups[k][static_cast<size_t>(c)];
          out(i, col) = lo_(col) + a[i][c] * (hi_(col) - lo_(col));
        }
      if (variance.defined()) {
        auto v = variance.to(torch::kFloat64).contiguous();
        auto b = v.accessor<double, 2>();
        for (Eigen::Index i = 0; i < out.rows(); ++i)
          for (int64_t c = 0; c < kk; ++c) {
            const auto col = groups[k][static_cast<size_t>(c)];
            var(i, col) = b[i][c] * (hi_(col) - lo_(col)) * (hi_(col) - lo_(col));
          }
      }
    }
    Predictions result;
    result.poses = std::move(out);
    if (mode_.any()) {
      result.variances = std::move(var);
      result.uncertainty = params_.get_string("uncertainty");
    }
    return result;  // a network handles every volume
  }

  // network 0 of the split (the others of 3d and 1d are alike or smaller)
  std::optional<StepThroughput> training_throughput(const std::array<int64_t, 3>& stored,
                                                    const TrainOptions& o,
                                                    const StepTiming& t) override {
    const InputShape shape = representation_->output_shape(stored);
    const auto outputs = static_cast<int64_t>(label_groups(split_).front().size());
    ArchitectureConfig c(shape, outputs);
    c.params = arch_params_;
    auto net = architectures().at(arch_).create(c);
    return time_training_steps(*net, shape.sizes(), outputs, o, t);
  }

  std::pair<torch::Tensor, torch::Tensor> saliency(const Dataset& d, int64_t index, int64_t network,
                                                   bool guided) override {
    if (nets_.empty()) throw Error("cnn: saliency() before fit() or load()");
    if (network >= static_cast<int64_t>(nets_.size()))
      throw InputError(fmt::format("--network {}: this model has {} network{} (0..{})", network,
                                   nets_.size(), nets_.size() == 1 ? "" : "s", nets_.size() - 1));
    auto x = (inputs(d, {index}) - mean_).detach().requires_grad_(true);
    std::unique_ptr<GuidedBackprop> scope;
    if (guided && guided_saliency()) scope = std::make_unique<GuidedBackprop>();
    for (size_t k = 0; k < nets_.size(); ++k) {
      if (network >= 0 && static_cast<int64_t>(k) != network) continue;
      nets_[k]->eval();
      nets_[k]->forward(x).slice(1, 0, outputs_of(k)).sum().backward();  // the means
    }
    return {x.detach()[0], x.grad()[0].clone()};
  }

  bool guided_saliency() const override {
    for (const auto& n : nets_)
      if (!n->honours_guided_backprop()) return false;
    return true;
  }

  // representation (traced on one stored volume) -> minus the training mean ->
  // every network of the split (traced at batch 1; they take any batch) ->
  // the label range back to mm and degrees, as predict() does
  torch::jit::Module to_torchscript(const std::array<int64_t, 3>& stored) const override {
    if (nets_.empty()) throw Error("cnn: to_torchscript() before fit() or load()");
    auto cu = std::make_shared<torch::jit::CompilationUnit>();
    torch::jit::Module m(c10::QualifiedName("octbench.PoseModel"), cu);
    {
      torch::NoGradGuard ng;
      auto g = trace_function(torch::zeros({stored[0], stored[1], stored[2]}, torch::kUInt8),
                              [&](const torch::Tensor& v) { return representation_->compute(v); });
      m.register_module("representation", module_from_graph(g, "octbench.Representation", cu));
    }
    auto sizes = shape_.sizes();
    sizes.insert(sizes.begin(), 1);
    std::string outputs;
    for (size_t k = 0; k < nets_.size(); ++k) {
      auto g = trace_network(*nets_[k], sizes);
      m.register_module(fmt::format("network_{}", k),
                        module_from_graph(g, fmt::format("octbench.Network{}", k), cu));
      // the means (a Gaussian head's log-variances follow them)
      outputs +=
          fmt::format("{}self.network_{}.forward(x)[:, :{}]", k ? ", " : "", k, outputs_of(k));
    }
    m.register_buffer("mean", mean_.clone());
    m.register_buffer(
        "low", torch::from_blob(const_cast<double*>(lo_.data()), {6}, torch::kFloat64).clone());
    m.register_buffer(
        "high", torch::from_blob(const_cast<double*>(hi_.data()), {6}, torch::kFloat64).clone());
    const std::string shape = fmt::format("{}, {}, {}", stored[0], stored[1], stored[2]);
    m.define(fmt::format(R"(
def forward(self, volumes: Tensor) -> Tensor:
    if volumes.dim() == 3:
        volumes = volumes.unsqueeze(0)
    assert volumes.dim() == 4 and volumes.size(1) == {z} and volumes.size(2) == {y} and volumes.size(3) == {x} and volumes.dtype == 0, "octbench pose model: volumes must be uint8 (dtype 0) [Z, Y, X] or [N, Z, Y, X] with Z, Y, X = {shape}, as stored in the dataset it was trained on"
    x = torch.stack([self.representation.forward(volumes[i].contiguous()) for i in range(volumes.size(0))], 0) - self.mean
    y = torch.cat([{outputs}], 1).double()
    return self.low + y * (self.high - self.low)
)",
                         fmt::arg("z", stored[0]), fmt::arg("y", stored[1]),
                         fmt::arg("x", stored[2]), fmt::arg("shape", shape),
                         fmt::arg("outputs", outputs)));
    m.eval();
    return m;
  }

  void save(const std::string& dir) const override {
    std::filesystem::create_directories(dir);
    nlohmann::json j = config();  // schema_version 2
    j["input_shape"] = shape_.sizes();
    j["layout"] = to_string(shape_.layout);
    j["target_min"] = std::vector<double>(lo_.data(), lo_.data() + 6);
    j["target_max"] = std::vector<double>(hi_.data(), hi_.data() + 6);
    j["networks"] = nets_.size();
    // Serialised in memory and written atomically: LibTorch's own file writer
    // throws from its destructor (abort) when the disk is full.
    std::ostringstream mean_bytes;
    torch::save(mean_, mean_bytes);
    write_file_atomic((std::filesystem::path(dir) / "mean.pt").string(), mean_bytes.str());
    for (size_t k = 0; k < nets_.size(); ++k) {
      torch::serialize::OutputArchive a;
      nets_[k]->save(a);
      std::ostringstream bytes;
      a.save_to(bytes);
      write_file_atomic((std::filesystem::path(dir) / fmt::format("network-{}.pt", k)).string(),
                        bytes.str());
    }
    write_text_atomic((std::filesystem::path(dir) / "method.json").string(),
                      j.dump(2) + "\n");  // last: it marks the model whole
  }

  void load(const std::string& dir) override {
    const auto file = (std::filesystem::path(dir) / "method.json").string();
    std::ifstream f(file);
    if (!f) throw InputError(fmt::format("model '{}': method.json is missing", dir));
    auto j = nlohmann::json::parse(f, nullptr, false);
    if (j.is_discarded())
      throw InputError(fmt::format("model '{}': method.json is not valid JSON", dir));
    auto bad = [&](const std::string& what) {
      return InputError(fmt::format(
          "model '{}': {} (the folder was changed or damaged; retrain, or restore it)", dir, what));
    };
    try {
      auto sizes = j.at("input_shape").get<std::vector<int64_t>>();
      shape_ = representation_->output_shape({0, 0, 0});
      if (shape_.sizes() != sizes)
        throw bad("method.json 'input_shape' does not match its representation");
      for (int k = 0; k < 6; ++k) {
        lo_(k) = j.at("target_min").at(k).get<double>();
        hi_(k) = j.at("target_max").at(k).get<double>();
        if (!std::isfinite(lo_(k)) || !std::isfinite(hi_(k)) || hi_(k) < lo_(k))
          throw bad(fmt::format("method.json target range {} is not finite or not ordered", k));
      }
      if (j.contains("networks") &&
          j.at("networks").get<int64_t>() != static_cast<int64_t>(label_groups(split_).size()))
        throw bad(fmt::format("method.json says {} networks, but split '{}' has {}",
                              j.at("networks").get<int64_t>(), split_,
                              label_groups(split_).size()));
    } catch (const nlohmann::json::exception& e) {
      throw bad(fmt::format("method.json is malformed ({})", e.what()));
    }
    const auto load_archive = [&](torch::serialize::InputArchive& a, const std::string& name) {
      const auto path = (std::filesystem::path(dir) / name).string();
      if (!std::filesystem::is_regular_file(path)) throw bad(fmt::format("'{}' is missing", name));
      try {
        a.load_from(path);
      } catch (const std::exception& e) {
        throw bad(
            fmt::format("'{}' cannot be read ({})", name, std::string(e.what()).substr(0, 160)));
      }
    };
    {
      torch::serialize::InputArchive a;
      load_archive(a, "mean.pt");
      try {
        a.read("0", mean_);
      } catch (const std::exception& e) {
        throw bad("'mean.pt' holds no tensor");
      }
    }
    if (!mean_.defined() || mean_.sizes().vec() != shape_.sizes() ||
        mean_.scalar_type() != torch::kFloat32)
      throw bad(fmt::format("'mean.pt' has shape {} {}, the input shape is {}",
                            mean_.defined() ? mean_.sizes().vec() : std::vector<int64_t>{},
                            mean_.defined() ? std::string(c10::toString(mean_.scalar_type())) : "",
                            shape_.sizes()));
    nets_.clear();
    const auto groups = label_groups(split_);
    for (size_t k = 0; k < groups.size(); ++k) {
      auto net = make_net(static_cast<int64_t>(groups[k].size()));
      std::map<std::string, std::pair<std::vector<int64_t>, c10::ScalarType>> expected;
      for (const auto& p : net->named_parameters(true))
        expected[p.key()] = {p.value().sizes().vec(), p.value().scalar_type()};
      for (const auto& b : net->named_buffers(true))
        expected[b.key()] = {b.value().sizes().vec(), b.value().scalar_type()};
      const std::string name = fmt::format("network-{}.pt", k);
      torch::serialize::InputArchive a;
      load_archive(a, name);
      try {
        net->load(a);
      } catch (const std::exception& e) {
        throw bad(fmt::format("'{}' does not fit the configured network ({})", name,
                              std::string(e.what()).substr(0, 160)));
      }
      // LibTorch's load replaces each tensor with the stored one whatever its shape: check every
      // one.
      auto check = [&](const std::string& key, const torch::Tensor& t) {
        const auto& [sizes, type] = expected.at(key);
        if (t.sizes().vec() != sizes || t.scalar_type() != type)
          throw bad(fmt::format(
              "'{}': tensor '{}' has shape {}, the configuration ({}, split {}) needs {}", name,
              key, t.sizes().vec(), arch_, split_, sizes));
      };
      for (const auto& p : net->named_parameters(true)) check(p.key(), p.value());
      for (const auto& b : net->named_buffers(true)) check(b.key(), b.value());
      nets_.push_back(net);
    }
  }

 private:
  // the network of a label group of `outputs` components: the architecture's,
  // with twice the outputs for a Gaussian head, and the dropout head for MC dropout
  std::shared_ptr<Network> make_net(int64_t outputs) {
    const auto& e = architectures().at(arch_);
    const int64_t head = mode_.gaussian ? 2 * outputs : outputs;
    ArchitectureConfig c(shape_, mode_.mc ? kHeadFeatures : head);
    c.params = arch_params_;
    auto body = e.create(c);
    if (!mode_.mc) return body;
    return std::make_shared<DropoutHeadNetwork>(std::move(body), head, dropout_);
  }
  int64_t outputs_of(size_t network) const {
    return static_cast<int64_t>(label_groups(split_)[network].size());
  }

  torch::Tensor inputs(const Dataset& d, const std::vector<int64_t>& idx) const {
    auto sizes = representation_->output_shape(d.meta().shape).sizes();
    sizes.insert(sizes.begin(), static_cast<int64_t>(idx.size()));
    auto x = torch::empty(sizes, torch::kFloat32);
    for (size_t i = 0; i < idx.size(); ++i)
      x[static_cast<int64_t>(i)].copy_(representation_->compute(d.volume(idx[i])));
    return x;
  }

  torch::Tensor scale(const Eigen::MatrixXd& y) const {
    auto t = torch::empty({y.rows(), 6}, torch::kFloat32);
    auto a = t.accessor<float, 2>();
    for (Eigen::Index i = 0; i < y.rows(); ++i)
      for (int k = 0; k < 6; ++k) {
        const double range = hi_(k) - lo_(k);
        a[i][k] = static_cast<float>(range > 0 ? (y(i, k) - lo_(k)) / range : 0.0);
      }
    return t;
  }

  std::string config_hash(const FitContext& ctx) const {
    nlohmann::json t = ctx.train.to_json();
    t.erase("max_epochs");
    t.erase("time_budget_s");
    t.erase("device");
    nlohmann::json h{{"method", config()},
                     {"train", t},
                     {"dataset_volumes", ctx.data->size()},
                     {"train_split", ctx.data->split("train").size()},
                     {"val_split", ctx.data->split("val").size()},
                     {"stored_shape", ctx.data->meta().shape}};
    // the content of a file the configuration names (a TorchScript architecture)
    if (auto files = file_param_hashes(params(), params_); !files.empty()) h["files"] = files;
    const std::string text = h.dump();
    return fmt::format("{:016x}", stable_hash(text));
  }

  Params params_;
  std::string arch_, repr_, split_;
  Params arch_params_, repr_params_;
  UncertaintyMode mode_;
  int64_t mc_samples_;
  double dropout_;
  std::unique_ptr<Representation> representation_;
  InputShape shape_;
  torch::Tensor mean_;
  Eigen::VectorXd lo_ = Eigen::VectorXd::Zero(6), hi_ = Eigen::VectorXd::Ones(6);
  std::vector<std::shared_ptr<Network>> nets_;
  nlohmann::json summary_ = nlohmann::json::object();
};

}  // namespace

OCTB_REGISTER_METHOD(CnnMethod, "cnn");

}  // namespace octb
