// Architecture "torchscript": a network written in PyTorch, scripted or traced
// and saved with torch.jit.save, trained by octbench like a built-in
// (docs/architectures.md, "A network from PyTorch"). Its parameters and
// buffers are mirrored into this torch::nn::Module under their PyTorch names
// (the same tensors, not copies), so the trainer, checkpoints, EMA, the model
// folder and `.to(device)` see them; train()/eval() reach the module's own
// BatchNorm and dropout.
#include <fmt/format.h>
#include <torch/script.h>

#include <filesystem>
#include <set>
#include <sstream>

#include "octbench/architecture.h"
#include "octbench/error.h"
#include "octbench/layers.h"

namespace octb {
namespace {

// TorchScript's many-line traceback in one line: its last line (the error),
// and where in the user's own code it arose (the innermost frame of the
// original-code traceback outside torch's own files).
std::string one_line(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  for (std::string l; std::getline(in, l);)
    if (l.find_first_not_of(' ') != std::string::npos) lines.push_back(l);
  if (lines.empty()) return text;
  std::string where;
  bool original = false;
  for (const auto& l : lines) {
    if (l.find("original code") != std::string::npos) original = true;
    const auto f = l.find("File \"");
    if (!original || f == std::string::npos || l.find("/torch/") != std::string::npos) continue;
    where = l.substr(f);
  }
  std::string out = lines.back();
  out.erase(0, out.find_first_not_of(' '));
  return where.empty() ? out : out + " (" + where + ")";
}

std::string class_name(const torch::jit::Module& m) {
  const auto q = m.type()->name();
  return q ? q->qualifiedName() : std::string();
}

// "Conv3d" of "__torch__.torch.nn.modules.conv.___torch_mangle_3.Conv3d", or "" when the
// module is not one of torch.nn's own layers.
std::string torch_nn_layer(const torch::jit::Module& m) {
  const std::string q = class_name(m);
  if (q.find("torch.nn.modules.") == std::string::npos) return {};
  return q.substr(q.rfind('.') + 1);
}

bool starts_with(const std::string& s, const char* p) { return s.rfind(p, 0) == 0; }

std::optional<torch::Tensor> tensor_attr(const torch::jit::Module& m, const char* name) {
  if (!m.hasattr(name)) return std::nullopt;
  const auto v = m.attr(name);
  if (!v.isTensor()) return std::nullopt;
  return v.toTensor();
}

struct InitCount {
  int64_t layers = 0;             // torch.nn layers initialised from the seed
  std::vector<std::string> kept;  // parameters that keep the file's values
};

// Initialises every torch.nn convolution, linear and normalisation layer from
// the global generator (torch::manual_seed set by the method): `pytorch`: as
// those layers' own reset_parameters(); `octbench`: as the built-in
// architectures (layers.h: weights truncated normal, σ = 0.01, biases 0).
// Parameters of other modules keep the file's values (listed in `count`).
void initialise(const torch::jit::Module& m, const std::string& mode, const std::string& prefix,
                InitCount& count) {
  torch::NoGradGuard ng;
  const std::string layer = torch_nn_layer(m);
  const bool affine = starts_with(layer, "Conv") || layer == "Linear" || layer == "Bilinear";
  const bool norm = starts_with(layer, "BatchNorm") || starts_with(layer, "LayerNorm") ||
                    starts_with(layer, "GroupNorm") || starts_with(layer, "InstanceNorm");
  if (affine) {
    if (auto w = tensor_attr(m, "weight")) {
      int64_t fan_in = w->dim() > 1 ? w->size(1) : w->size(0);
      for (int64_t d = 2; d < w->dim(); ++d) fan_in *= w->size(d);
      const double bound = fan_in > 0 ? 1.0 / std::sqrt(static_cast<double>(fan_in)) : 0.0;
      auto b = tensor_attr(m, "bias");
      if (mode == "octbench") {
        truncated_normal_(*w);
        if (b) b->zero_();
      } else {
        w->uniform_(-bound, bound);  // kaiming_uniform_(a = sqrt(5))
        if (b) b->uniform_(-bound, bound);
      }
      ++count.layers;
    }
  } else if (norm) {
    if (auto w = tensor_attr(m, "weight")) w->fill_(1.0);
    if (auto b = tensor_attr(m, "bias")) b->zero_();
    if (auto r = tensor_attr(m, "running_mean")) r->zero_();
    if (auto r = tensor_attr(m, "running_var")) r->fill_(1.0);
    if (auto r = tensor_attr(m, "num_batches_tracked")) r->zero_();
    ++count.layers;
  } else {
    for (const auto& p : m.named_parameters(false)) count.kept.push_back(prefix + p.name);
  }
  for (const auto& c : m.named_children()) initialise(c.value, mode, prefix + c.name + ".", count);
}

// The module's parameters and buffers registered in `holder` (a tree of plain
// modules with the same names), so named_parameters() gives PyTorch's
// state_dict names. Tied parameters (one tensor at two names) are refused:
// the optimiser would step them twice.
void mirror(torch::nn::Module& holder, const torch::jit::Module& m, const std::string& prefix,
            std::map<const void*, std::string>& seen, const std::string& file) {
  for (const auto& p : m.named_parameters(false)) {
    const auto [it, fresh] = seen.emplace(p.value.unsafeGetTensorImpl(), prefix + p.name);
    if (!fresh)
      throw InputError(fmt::format(
          "architecture.file '{}': parameters '{}' and '{}' are one tensor (tied weights), which "
          "octbench's trainer cannot step once: untie them, or tie them in forward()",
          file, it->second, prefix + p.name));
    holder.register_parameter(p.name, p.value, /*requires_grad=*/true);
  }
  for (const auto& b : m.named_buffers(false)) holder.register_buffer(b.name, b.value);
  for (const auto& c : m.named_children()) {
    auto child = std::make_shared<torch::nn::Module>(c.name);
    mirror(*child, c.value, prefix + c.name + ".", seen, file);
    holder.register_module(c.name, child);
  }
}

class TorchScriptNetwork : public Network {
 public:
  TorchScriptNetwork(torch::jit::Module m, std::string notes, const std::string& file)
      : module_(std::move(m)), notes_(std::move(notes)) {
    std::map<const void*, std::string> seen;
    mirror(*this, module_, "", seen, file);
    train(true);
  }
  torch::Tensor forward(torch::Tensor x) override {
    auto out = module_.forward({x});
    if (!out.isTensor())
      throw Error(fmt::format("torchscript: forward returned {}, not a Tensor",
                              out.type()->annotation_str()));
    return out.toTensor();
  }
  void train(bool on = true) override {
    torch::nn::Module::train(on);
    module_.train(on);
  }
  bool honours_guided_backprop() const override { return false; }
  std::string notes() const override { return notes_; }

 private:
  torch::jit::Module module_;
  std::string notes_;
};

std::shared_ptr<Network> create(const ArchitectureConfig& c) {
  const std::string file = c.params.get_string("file");
  const std::string mode = c.params.get_string("init");
  if (file.empty())
    throw InputError(
        "architecture 'torchscript' needs 'file': a module saved with torch.jit.save, e.g. "
        "architecture = { name = \"torchscript\", file = \"nets/my_net.pt\" } "
        "(plugins/examples/torchscript/README.md)");
  std::error_code ec;
  if (!std::filesystem::is_regular_file(file, ec))
    throw InputError(fmt::format(
        "architecture.file '{}' does not exist (a relative path is taken against the suite "
        "file's folder, or the working folder on the command line)",
        file));
  torch::jit::Module m;
  try {
    m = torch::jit::load(file, torch::kCPU);
  } catch (const c10::Error& e) {
    throw InputError(
        fmt::format("architecture.file '{}' is not a TorchScript module that LibTorch {} loads "
                    "(save it with torch.jit.save(torch.jit.script(net), path)): {}",
                    file, TORCH_VERSION, one_line(e.what_without_backtrace())));
  }
  int64_t params = 0;
  for (const auto& p : m.parameters()) params += p.numel();
  if (params == 0)
    throw InputError(fmt::format(
        "architecture.file '{}' has no parameters: nothing to train (was it saved after "
        "torch.jit.freeze, which turns parameters into constants?)",
        file));
  InitCount count;
  if (mode != "file") initialise(m, mode, "", count);
  // the shapes, checked once on a zero input of the representation's shape
  auto sizes = c.input.sizes();
  sizes.insert(sizes.begin(), 2);
  const std::string input =
      fmt::format("{} input of batch 2 ([{}])", c.input.str(), fmt::join(sizes, ", "));
  {
    torch::NoGradGuard ng;
    m.eval();
    c10::IValue out;
    try {
      out = m.forward({torch::zeros(sizes)});
    } catch (const std::exception& e) {
      const auto* ce = dynamic_cast<const c10::Error*>(&e);
      throw InputError(
          fmt::format("architecture.file '{}': forward fails on the representation's {}: {}", file,
                      input, one_line(ce ? ce->what_without_backtrace() : e.what())));
    }
    if (!out.isTensor())
      throw InputError(fmt::format(
          "architecture.file '{}': forward returns {} on a {}; it must return one Tensor "
          "[batch, outputs]",
          file, out.type()->annotation_str(), input));
    const auto y = out.toTensor();
    if (y.dim() != 2 || y.size(0) != 2 || y.size(1) != c.outputs)
      throw InputError(fmt::format(
          "architecture.file '{}': forward returns [{}] on a {}; a network of this label split "
          "needs [2, {}] (outputs per network: 6 for split 6d, 3 for 3d, 1 for 1d)",
          file, fmt::join(y.sizes(), ", "), input, c.outputs));
    if (!y.is_floating_point())
      throw InputError(fmt::format("architecture.file '{}': forward returns {} values, not float",
                                   file, c10::toString(y.scalar_type())));
  }
  std::string notes;
  if (mode == "file") {
    notes = "the file's weights, the same for every seed (init = \"file\")";
  } else {
    notes = fmt::format("{} torch.nn layers initialised from the seed ({})", count.layers,
                        mode == "octbench" ? "as the built-ins: truncated normal, σ = 0.01"
                                           : "PyTorch's own defaults");
    if (!count.kept.empty())
      notes += fmt::format("; {} parameter{} of other modules keep the file's values ({}{})",
                           count.kept.size(), count.kept.size() == 1 ? "" : "s", count.kept.front(),
                           count.kept.size() > 1 ? ", ..." : "");
  }
  return std::make_shared<TorchScriptNetwork>(std::move(m), std::move(notes), file);
}

ArchitectureEntry torchscript_entry() {
  ArchitectureEntry e;
  e.name = "torchscript";
  e.help =
      "a module written in PyTorch and saved with torch.jit.save (scripted or traced), "
      "trained like a built-in; forward: [N, C, ...] -> [N, outputs]";
  e.params = {
      ParamSpec::file("file", "the .pt file (relative: to the suite file's folder)"),
      ParamSpec::choice("init", "pytorch", {"pytorch", "octbench", "file"},
                        "initial weights: pytorch (each torch.nn layer's own defaults, drawn "
                        "from the seed), octbench (the built-ins' truncated normal, from the "
                        "seed) or file (the file's weights for every seed)")};
  e.layouts = {Layout::Volume, Layout::Image, Layout::Slices};
  e.from_file = true;
  e.create = create;
  e.origin = OCTB_BUILTIN_ORIGIN;
  return e;
}

}  // namespace

static const bool OCTB_UNIQUE(octb_arch_registered_) =
    architectures().add_static(torchscript_entry());

}  // namespace octb
