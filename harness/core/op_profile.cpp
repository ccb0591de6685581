#include "octbench/op_profile.h"

#include <ATen/record_function.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <map>
#include <mutex>
#include <stdexcept>

namespace octb {

struct OpProfile::State {
  std::mutex mu;
  std::vector<std::string> phases{"(none)"};
  std::atomic<size_t> phase{0};
  std::map<std::pair<size_t, std::string>, std::pair<double, int64_t>> totals;
  at::CallbackHandle handle = 0;
};

namespace {

OpProfile::State* g_active = nullptr;
std::mutex g_active_mu;

using Clock = std::chrono::steady_clock;

struct Frame {
  Clock::time_point start;
  double child_s = 0;
  size_t phase = 0;
};
thread_local std::vector<Frame> t_stack;

std::unique_ptr<at::ObserverContext> on_start(const at::RecordFunction&) {
  auto* s = g_active;
  t_stack.push_back({Clock::now(), 0.0, s ? s->phase.load() : 0});
  return nullptr;
}

void on_end(const at::RecordFunction& fn, at::ObserverContext*) {
  if (t_stack.empty()) return;  // started before the observer was added
  const Frame f = t_stack.back();
  t_stack.pop_back();
  const double wall = std::chrono::duration<double>(Clock::now() - f.start).count();
  if (!t_stack.empty()) t_stack.back().child_s += wall;
  auto* s = g_active;
  if (!s) return;
  std::lock_guard<std::mutex> lock(s->mu);
  auto& t = s->totals[{f.phase, std::string(fn.name())}];
  t.first += std::max(0.0, wall - f.child_s);
  ++t.second;
}

bool starts_with(const std::string& s, const char* p) { return s.rfind(p, 0) == 0; }
bool has(const std::string& s, const char* p) { return s.find(p) != std::string::npos; }

}  // namespace

OpProfile::OpProfile() : state_(std::make_unique<State>()) {
  std::lock_guard<std::mutex> lock(g_active_mu);
  if (g_active) throw std::logic_error("OpProfile: another profile is already active");
  g_active = state_.get();
  state_->handle = at::addGlobalCallback(
      at::RecordFunctionCallback(&on_start, &on_end)
          .needsInputs(false)
          .scopes({at::RecordScope::FUNCTION, at::RecordScope::BACKWARD_FUNCTION}));
}

OpProfile::~OpProfile() {
  std::lock_guard<std::mutex> lock(g_active_mu);
  at::removeCallback(state_->handle);
  g_active = nullptr;
}

void OpProfile::set_phase(const std::string& phase) {
  std::lock_guard<std::mutex> lock(state_->mu);
  auto it = std::find(state_->phases.begin(), state_->phases.end(), phase);
  if (it == state_->phases.end()) it = state_->phases.insert(state_->phases.end(), phase);
  state_->phase = static_cast<size_t>(it - state_->phases.begin());
}

std::vector<OpProfile::Entry> OpProfile::entries() const {
  std::lock_guard<std::mutex> lock(state_->mu);
  std::vector<Entry> out;
  for (const auto& [key, v] : state_->totals)
    out.push_back({state_->phases[key.first], key.second, v.first, v.second});
  std::sort(out.begin(), out.end(),
            [](const Entry& a, const Entry& b) { return a.self_s > b.self_s; });
  return out;
}

std::string operator_class(const std::string& name) {
  if (!starts_with(name, "aten::")) return "autograd nodes";  // ConvolutionBackward0, ...
  const std::string op = name.substr(6);
  if (has(op, "convolution") || has(op, "conv3d") || has(op, "conv2d") || has(op, "conv_depthwise"))
    return "convolution";
  if (has(op, "batch_norm")) return "batch norm";
  if (op == "cat" || op == "_cat" || op == "stack") return "concatenation";
  if (has(op, "pad")) return "padding";
  if (has(op, "pool")) return "pooling";
  if (op == "copy_" || op == "to" || op == "_to_copy" || op == "contiguous" || op == "clone" ||
      op == "to_dense" || op == "to_mkldnn" || op == "empty_like" || op == "empty" ||
      op == "empty_strided" || op == "zeros_like" || op == "zero_" || op == "fill_" ||
      op == "resize_")
    return "copies and reorders";
  if (has(op, "relu") || has(op, "clamp") || op == "threshold_backward" || has(op, "sigmoid") ||
      has(op, "gelu") || has(op, "elu") || has(op, "silu") || op == "hardtanh" ||
      op == "hardtanh_backward")
    return "activations";
  if (op == "linear" || op == "addmm" || op == "mm" || op == "matmul" || op == "bmm" || op == "t")
    return "linear";
  if (has(op, "mse_loss")) return "loss";
  if (op == "sum" || op == "mean" || op == "var" || op == "var_mean" || op == "norm" ||
      op == "max" || op == "amax")
    return "reductions";
  if (op == "add" || op == "add_" || op == "mul" || op == "mul_" || op == "sub" || op == "sub_" ||
      op == "div" || op == "div_" || op == "addcmul_" || op == "addcdiv_" || op == "sqrt" ||
      op == "lerp_" || op == "expand" || op == "neg")
    return "element-wise";
  return "other";
}

}  // namespace octb
