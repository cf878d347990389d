#pragma once
// The networks' bfloat16 precision (`precision = "bf16"`, issue 31): CUDA
// autocast to bfloat16 over the networks' forward passes, float32 master
// weights, optimiser, losses and backward bookkeeping. LibTorch 2.x only
// (1.13's CUDA autocast has no per-device dtype API and CI has no CUDA).
#include <ATen/core/ATen_fwd.h>

namespace hexnav::learn {

// Whether this LibTorch can autocast CUDA to bfloat16.
bool bf16_autocast_available();

// Whether a Bf16Autocast is active on this thread: the fused ops then write
// bfloat16 where autocast's own ops would.
bool bf16_autocast_active();

// CUDA autocast to bfloat16 for the scope when `enabled` (else nothing).
// Weight casts are not cached: an optimiser step between two passes would
// leave a cached cast stale, and a CUDA graph replays the casts anyway.
class Bf16Autocast {
 public:
  explicit Bf16Autocast(bool enabled);
  ~Bf16Autocast();
  Bf16Autocast(const Bf16Autocast&) = delete;
  Bf16Autocast& operator=(const Bf16Autocast&) = delete;

 private:
  bool m_enabled = false, m_was_enabled = false, m_was_caching = false;
  int m_was_dtype = 0;
};

}  // namespace hexnav::learn
