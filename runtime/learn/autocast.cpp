#include "learn/autocast.h"

#include <ATen/autocast_mode.h>
#include <c10/util/Exception.h>
#include <torch/version.h>

namespace hexnav::learn {

bool bf16_autocast_available() { return TORCH_VERSION_MAJOR >= 2; }

#if TORCH_VERSION_MAJOR >= 2

bool bf16_autocast_active() {
  return at::autocast::is_autocast_enabled(at::kCUDA) && at::autocast::get_autocast_dtype(at::kCUDA) == at::kBFloat16;
}

Bf16Autocast::Bf16Autocast(bool enabled) : m_enabled(enabled) {
  if (!m_enabled) return;
  m_was_enabled = at::autocast::is_autocast_enabled(at::kCUDA);
  m_was_caching = at::autocast::is_autocast_cache_enabled();
  m_was_dtype = int(at::autocast::get_autocast_dtype(at::kCUDA));
  at::autocast::set_autocast_dtype(at::kCUDA, at::kBFloat16);
  at::autocast::set_autocast_cache_enabled(false);
  at::autocast::set_autocast_enabled(at::kCUDA, true);
}

Bf16Autocast::~Bf16Autocast() {
  if (!m_enabled) return;
  at::autocast::set_autocast_enabled(at::kCUDA, m_was_enabled);
  at::autocast::set_autocast_dtype(at::kCUDA, at::ScalarType(m_was_dtype));
  at::autocast::set_autocast_cache_enabled(m_was_caching);
}

#else

bool bf16_autocast_active() { return false; }

Bf16Autocast::Bf16Autocast(bool enabled) : m_enabled(enabled) {
  TORCH_CHECK(!enabled, "precision \"bf16\" needs LibTorch 2.x with CUDA; this build has LibTorch ",
              TORCH_VERSION_MAJOR, ".", TORCH_VERSION_MINOR);
}

Bf16Autocast::~Bf16Autocast() = default;

#endif

}  // namespace hexnav::learn
