#pragma once
// The networks' bfloat16 precision (`precision = "bf16"`, issue 31): CUDA
// autocast to bfloat16 over the networks' forward passes, float32 master
// weights, optimiser, losses and backward bookkeeping. LibTorch 2.x only
// (1.13's CUDA autocast has no per-device dtype API and CI has no CUDA).
#include <unordered_map>
#include <vector>

#include <ATen/core/Tensor.h>

namespace hexnav::learn {

// Whether this LibTorch can autocast CUDA to bfloat16.
bool bf16_autocast_available();

// Whether a Bf16Autocast is active on this thread: the fused ops then write
// bfloat16 where autocast's own ops would.
bool bf16_autocast_active();

// CUDA autocast to bfloat16 for the scope when `enabled` (else nothing).
// `parameters` (float32, of the networks the scope's pass runs) get one
// bfloat16 copy each for the scope, made by one kernel, and the products
// take those (product_parameter) instead of autocast's own casts, which cast
// each weight and bias at each use and each of their gradients back (about
// a quarter of a small update's kernels). Autocast's cast cache stays off:
// an optimiser step between two passes would leave a cached cast stale; a
// scope's copies live only as long as the scope.
class Bf16Autocast {
 public:
  explicit Bf16Autocast(bool enabled, const std::vector<at::Tensor>& parameters = {});
  ~Bf16Autocast();
  Bf16Autocast(const Bf16Autocast&) = delete;
  Bf16Autocast& operator=(const Bf16Autocast&) = delete;

 private:
  friend const at::Tensor& product_parameter(const at::Tensor& p);
  bool m_enabled = false, m_was_enabled = false, m_was_caching = false;
  int m_was_dtype = 0;
  std::unordered_map<const void*, at::Tensor> m_copies;  // a parameter's TensorImpl -> its bfloat16 copy
  const Bf16Autocast* m_outer = nullptr;                 // the scope this one is nested in
};

// The weight or bias a product reads: p's bfloat16 copy from the innermost
// Bf16Autocast scope that made one, else p itself.
const at::Tensor& product_parameter(const at::Tensor& p);

// Bfloat16 copies of float32 tensors (one device), differentiable: one
// kernel casts them (one pass over them where they lie back to back in one
// buffer, as DeviceAdam's flat parameters do), and one backward node takes
// all the copies' gradients back to float32 in one buffer. A copy whose
// gradient stays undefined gives its tensor none. Any device (the CPU tests
// compare it against one cast per tensor).
std::vector<at::Tensor> bf16_copies(const std::vector<at::Tensor>& tensors);

}  // namespace hexnav::learn
