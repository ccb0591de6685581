#include "octbench/frozen_network.h"

#include <fmt/format.h>
#include <torch/csrc/jit/frontend/tracer.h>

#include <chrono>

#include "octbench/error.h"
#include "octbench/layers.h"

namespace octb {

namespace {
std::string sizes_str(c10::IntArrayRef s) { return fmt::format("[{}]", fmt::join(s, ", ")); }
}  // namespace

std::shared_ptr<torch::jit::Graph> trace_network(Network& net,
                                                 const std::vector<int64_t>& input_sizes,
                                                 c10::ScalarType dtype) {
  struct Restore {
    explicit Restore(Network& n) : net(n) {}
    Network& net;
    bool was_training = net.is_training(), was_fast = fast_inference();
    std::vector<std::pair<torch::Tensor, bool>> params;
    ~Restore() {
      for (auto& [p, rg] : params) p.requires_grad_(rg);
      set_fast_inference(was_fast);
      net.train(was_training);
    }
  } restore(net);
  net.eval();
  set_fast_inference(false);
  for (auto& p : net.parameters())
    restore.params.emplace_back(p, p.requires_grad()), p.requires_grad_(false);
  torch::NoGradGuard ng;
  return trace_function(torch::zeros(input_sizes, dtype),
                        [&](const torch::Tensor& x) { return net.forward(x); });
}

std::shared_ptr<torch::jit::Graph> trace_function(
    const torch::Tensor& example, const std::function<torch::Tensor(const torch::Tensor&)>& fn) {
  auto traced = torch::jit::tracer::trace(
      {example}, [&](torch::jit::Stack s) -> torch::jit::Stack { return {fn(s[0].toTensor())}; },
      [](const torch::autograd::Variable&) { return std::string(); }, /*strict=*/false,
      /*force_outplace=*/false);
  return traced.first->graph;
}

torch::jit::Module module_from_graph(std::shared_ptr<torch::jit::Graph> graph,
                                     const std::string& name,
                                     std::shared_ptr<torch::jit::CompilationUnit> cu) {
  // A trace holds the traced network's own tensors as constants, which require
  // gradients again once trace_network is done: a module saved with them
  // cannot be loaded ("Unsupported value kind: Tensor"), and they would follow
  // later changes to the network. Detached copies instead.
  for (auto* n : graph->nodes())
    if (n->kind() == c10::prim::Constant && n->hasAttribute(c10::attr::value) &&
        n->kindOf(c10::attr::value) == torch::jit::AttributeKind::t)
      n->t_(c10::attr::value, n->t(c10::attr::value).detach().clone());
  torch::jit::Module m(c10::QualifiedName(name), std::move(cu));
  m.register_attribute("training", c10::BoolType::get(), false);
  graph->insertInput(0, "self")->setType(m._ivalue()->type());
  m.type()->addMethod(m._ivalue()->compilation_unit()->create_function(
      c10::QualifiedName(*m.type()->name(), "forward"), graph));
  m.eval();
  return m;
}

FrozenNetwork::FrozenNetwork(Network& net, std::vector<int64_t> input_sizes, bool bf16)
    : sizes_(std::move(input_sizes)), bf16_(bf16) {
  const auto t0 = std::chrono::steady_clock::now();
  // bf16: the network's own tensors are converted for the trace and given
  // their fp32 values back afterwards (set_data keeps every reference valid)
  std::vector<std::pair<torch::Tensor, torch::Tensor>> saved;
  if (bf16_) {
    torch::NoGradGuard ng;
    for (auto& p : net.parameters()) saved.emplace_back(p, p.detach().clone());
    for (auto& b : net.buffers()) saved.emplace_back(b, b.detach().clone());
    net.to(torch::kBFloat16);
  }
  auto restore = [&] {
    for (auto& [t, v] : saved) t.set_data(v);
  };
  try {
    // aten::conv + batch_norm in the trace, which freezing folds
    auto graph = trace_network(net, sizes_, bf16_ ? torch::kBFloat16 : torch::kFloat32);
    // The trace holds the network's own tensors as constants, and restore() below
    // gives them their fp32 values back: the frozen graph must keep bf16 copies
    // (else its linear layers met fp32 weights: "expected scalar type BFloat16").
    if (bf16_)
      for (auto* n : graph->nodes())
        if (n->kind() == c10::prim::Constant && n->hasAttribute(c10::attr::value) &&
            n->kindOf(c10::attr::value) == torch::jit::AttributeKind::t)
          n->t_(c10::attr::value, n->t(c10::attr::value).clone());
    torch::NoGradGuard ng;
    auto m = module_from_graph(graph, "octbench_frozen",
                               std::make_shared<torch::jit::CompilationUnit>());
    auto frozen = torch::jit::freeze(m);
    module_ = torch::jit::optimize_for_inference(frozen);
  } catch (const std::exception& e) {
    restore();
    throw Error(fmt::format("cannot freeze the network for inference at input {}: {}",
                            sizes_str(sizes_), std::string(e.what()).substr(0, 400)));
  }
  restore();
  const std::string g = module_.get_method("forward").graph()->toString();
  for (size_t p = g.find("prim::mkldnn_convolution"); p != std::string::npos;
       p = g.find("prim::mkldnn_convolution", p + 1))
    ++prepacked_;
  prepare_s_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

torch::Tensor FrozenNetwork::forward(const torch::Tensor& x) {
  if (x.sizes() != c10::IntArrayRef(sizes_) || !x.device().is_cpu() ||
      x.scalar_type() != torch::kFloat32)
    throw InputError(fmt::format(
        "frozen network traced for a CPU float input of {}, given {} {} on {}", sizes_str(sizes_),
        c10::toString(x.scalar_type()), sizes_str(x.sizes()), x.device().str()));
  torch::NoGradGuard ng;
  if (!bf16_) return module_.forward({x}).toTensor();
  return module_.forward({x.to(torch::kBFloat16)}).toTensor().to(torch::kFloat32);
}

}  // namespace octb
