#pragma once
// Random-policy actions on the device (runtime/env/random_policy.h, the same
// numbers the host computes), and a device write-bandwidth probe for the
// benchmarks' bounds. CUDA-free header.
#include <cuda_runtime_api.h>

#include <cstdint>

namespace hexnav {

// d_actions[e] = random_action(seed, e, step) for e < B; [B, 2] float32.
void launch_random_actions(uint64_t seed, uint32_t step, int32_t B, float* d_actions, cudaStream_t stream);

// Measured write bandwidth of the current device in bytes/s: the best of a
// few timed cudaMemsetAsync passes over `bytes` bytes.
double measure_device_write_bandwidth(size_t bytes);

}  // namespace hexnav
