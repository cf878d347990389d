#pragma once
// The one launch helper: a 1D grid covering n items, checked at once
// (cudaGetLastError catches bad configurations; asynchronous faults surface
// at the next checked call).
#include <cuda_runtime.h>

#include <cstdint>

#include "cuda_check.h"

namespace hexnav {

constexpr int kThreadsPerBlock = 256;

inline unsigned blocks_for(int64_t n, int threads = kThreadsPerBlock) {
  return unsigned((n + threads - 1) / threads);
}

template <class Kernel, class... Args>
void launch_kernel(const char* name, Kernel kernel, dim3 grid, dim3 block, size_t shared_bytes,
                   cudaStream_t stream, Args... args) {
  if (grid.x == 0) return;
  kernel<<<grid, block, shared_bytes, stream>>>(args...);
  const cudaError_t err = cudaGetLastError();
  if (err != cudaSuccess) throw_cuda_error(err, name, __FILE__, __LINE__);
}

}  // namespace hexnav
