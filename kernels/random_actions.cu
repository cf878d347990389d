#include <cuda_runtime.h>

#include "device/launch.cuh"
#include "env/random_policy.h"
#include "random_actions.h"

namespace hexnav {

__global__ void random_actions_kernel(uint64_t seed, uint32_t step, int32_t B, Vec2* actions) {
  const int32_t e = int32_t(blockIdx.x) * blockDim.x + threadIdx.x;
  if (e < B) actions[e] = random_action(seed, uint32_t(e), step);
}

void launch_random_actions(uint64_t seed, uint32_t step, int32_t B, float* d_actions, cudaStream_t stream) {
  launch_kernel("random_actions_kernel", random_actions_kernel, dim3(blocks_for(B)), dim3(kThreadsPerBlock), 0,
                stream, seed, step, B, reinterpret_cast<Vec2*>(d_actions));
}

double measure_device_write_bandwidth(size_t bytes) {
  void* buffer = nullptr;
  HEXNAV_CUDA_CHECK(cudaMalloc(&buffer, bytes));
  cudaEvent_t start, stop;
  HEXNAV_CUDA_CHECK(cudaEventCreate(&start));
  HEXNAV_CUDA_CHECK(cudaEventCreate(&stop));
  float best_ms = 1e30f;
  for (int pass = 0; pass < 6; ++pass) {
    HEXNAV_CUDA_CHECK(cudaEventRecord(start));
    HEXNAV_CUDA_CHECK(cudaMemsetAsync(buffer, pass, bytes));
    HEXNAV_CUDA_CHECK(cudaEventRecord(stop));
    HEXNAV_CUDA_CHECK(cudaEventSynchronize(stop));
    float ms = 0;
    HEXNAV_CUDA_CHECK(cudaEventElapsedTime(&ms, start, stop));
    if (pass > 0 && ms < best_ms) best_ms = ms;  // pass 0 warms up
  }
  HEXNAV_CUDA_CHECK(cudaEventDestroy(start));
  HEXNAV_CUDA_CHECK(cudaEventDestroy(stop));
  HEXNAV_CUDA_CHECK(cudaFree(buffer));
  return double(bytes) / (double(best_ms) * 1e-3);
}

}  // namespace hexnav
