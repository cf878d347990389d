#include "learn/autocast.h"

#include <ATen/autocast_mode.h>
#include <c10/util/Exception.h>
#include <torch/autograd.h>
#include <torch/torch.h>
#include <torch/version.h>

namespace hexnav::learn {

namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

// The innermost Bf16Autocast scope of this thread that made copies.
thread_local const Bf16Autocast* t_copies_scope = nullptr;

// Whether the tensors lie back to back, in order, in one storage: then one
// view covers them all.
bool back_to_back(at::TensorList tensors) {
  if (tensors.empty()) return false;
  int64_t offset = tensors[0].storage_offset();
  for (const at::Tensor& t : tensors) {
    if (!t.is_contiguous() || !t.storage().is_alias_of(tensors[0].storage()) || t.storage_offset() != offset)
      return false;
    offset += t.numel();
  }
  return true;
}

class Bf16CopiesFunction : public torch::autograd::Function<Bf16CopiesFunction> {
 public:
  static variable_list forward(AutogradContext* ctx, at::TensorList tensors) {
    ctx->set_materialize_grads(false);  // an unused copy's gradient stays undefined, not zeros
    int64_t total = 0;
    for (const at::Tensor& t : tensors) total += t.numel();
    at::Tensor wide;
    if (back_to_back(tensors)) {
      wide = tensors[0].detach().as_strided({total}, {1}, tensors[0].storage_offset());
    } else {
      std::vector<at::Tensor> rows;
      for (const at::Tensor& t : tensors) rows.push_back(t.detach().reshape({-1}));
      wide = torch::cat(rows);
    }
    const at::Tensor narrow = wide.to(torch::kBFloat16);  // [total]
    variable_list copies;
    int64_t at = 0;
    for (const at::Tensor& t : tensors) {
      copies.push_back(narrow.narrow(0, at, t.numel()).view(t.sizes()));
      at += t.numel();
    }
    return copies;
  }

  static variable_list backward(AutogradContext*, variable_list grads) {
    std::vector<at::Tensor> rows;
    for (const at::Tensor& g : grads)
      if (g.defined()) rows.push_back(g.reshape({-1}));
    variable_list out(grads.size());
    if (rows.empty()) return out;
    const at::Tensor wide = torch::cat(rows).to(torch::kFloat32);  // the defined gradients, in order
    int64_t at = 0;
    for (size_t i = 0; i < grads.size(); ++i) {
      if (!grads[i].defined()) continue;
      out[i] = wide.narrow(0, at, grads[i].numel()).view(grads[i].sizes());
      at += grads[i].numel();
    }
    return out;
  }
};

}  // namespace

std::vector<at::Tensor> bf16_copies(const std::vector<at::Tensor>& tensors) {
  if (tensors.empty()) return {};
  for (const at::Tensor& t : tensors)
    TORCH_CHECK(t.scalar_type() == torch::kFloat32 && t.device() == tensors[0].device(),
                "bf16_copies: every tensor must be float32 on ", tensors[0].device(), "; one is ", t.scalar_type(),
                " on ", t.device());
  return Bf16CopiesFunction::apply(at::TensorList(tensors));
}

const at::Tensor& product_parameter(const at::Tensor& p) {
  for (const Bf16Autocast* s = t_copies_scope; s != nullptr; s = s->m_outer) {
    const auto found = s->m_copies.find(p.unsafeGetTensorImpl());
    if (found != s->m_copies.end()) return found->second;
  }
  return p;
}

#if TORCH_VERSION_MAJOR >= 2

bool bf16_autocast_available() { return true; }

bool bf16_autocast_active() {
  return at::autocast::is_autocast_enabled(at::kCUDA) && at::autocast::get_autocast_dtype(at::kCUDA) == at::kBFloat16;
}

Bf16Autocast::Bf16Autocast(bool enabled, const std::vector<at::Tensor>& parameters) : m_enabled(enabled) {
  if (!m_enabled) return;
  m_was_enabled = at::autocast::is_autocast_enabled(at::kCUDA);
  m_was_caching = at::autocast::is_autocast_cache_enabled();
  m_was_dtype = int(at::autocast::get_autocast_dtype(at::kCUDA));
  at::autocast::set_autocast_dtype(at::kCUDA, at::kBFloat16);
  at::autocast::set_autocast_cache_enabled(false);
  at::autocast::set_autocast_enabled(at::kCUDA, true);
  if (parameters.empty() || !parameters[0].is_cuda()) return;
  const std::vector<at::Tensor> copies = bf16_copies(parameters);
  for (size_t i = 0; i < parameters.size(); ++i) m_copies.emplace(parameters[i].unsafeGetTensorImpl(), copies[i]);
  m_outer = t_copies_scope;
  t_copies_scope = this;
}

Bf16Autocast::~Bf16Autocast() {
  if (!m_enabled) return;
  if (!m_copies.empty()) t_copies_scope = m_outer;
  at::autocast::set_autocast_enabled(at::kCUDA, m_was_enabled);
  at::autocast::set_autocast_dtype(at::kCUDA, at::ScalarType(m_was_dtype));
  at::autocast::set_autocast_cache_enabled(m_was_caching);
}

#else

bool bf16_autocast_available() { return false; }

bool bf16_autocast_active() { return false; }

Bf16Autocast::Bf16Autocast(bool enabled, const std::vector<at::Tensor>&) : m_enabled(enabled) {
  TORCH_CHECK(!enabled, "precision \"bf16\" needs LibTorch 2.x with CUDA; this build has LibTorch ",
              TORCH_VERSION_MAJOR, ".", TORCH_VERSION_MINOR);
}

Bf16Autocast::~Bf16Autocast() = default;

#endif

}  // namespace hexnav::learn
