#pragma once
// Warp-wide building blocks of the kernels (CUDA only).
#include <cuda_runtime.h>

#include <cstdint>

namespace hexnav {

constexpr int32_t kWarpSize = 32;
constexpr unsigned kAllLanes = 0xffffffffu;

// The inclusive prefix sum of `value` over the 32 lanes of a warp: lane i
// gets the sum of lanes 0..i (log2(32) shuffle steps, Hillis-Steele). Every
// lane of the warp must call it; `lane` is the caller's lane index.
__device__ inline int32_t warp_inclusive_sum(int32_t value, int32_t lane) {
  for (int32_t d = 1; d < kWarpSize; d <<= 1) {
    const int32_t v = __shfl_up_sync(kAllLanes, value, d);
    if (lane >= d) value += v;
  }
  return value;
}

}  // namespace hexnav
