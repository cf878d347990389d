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

// The same launch as a programmatic dependent launch (compute capability
// 9.0+; elsewhere an ordinary one): the kernel's blocks may be scheduled
// while the previous kernel in the stream still runs, once that kernel lets
// them (let_next_kernel_launch), so the launch latency between the step's
// kernels overlaps their work. The kernel must call wait_for_previous_kernel
// before it touches memory the previous kernels write.
template <class Kernel, class... Args>
void launch_kernel_overlapped(const char* name, Kernel kernel, dim3 grid, dim3 block, size_t shared_bytes,
                              cudaStream_t stream, Args... args) {
  if (grid.x == 0) return;
  cudaLaunchAttribute overlap;
  overlap.id = cudaLaunchAttributeProgrammaticStreamSerialization;
  overlap.val.programmaticStreamSerializationAllowed = 1;
  cudaLaunchConfig_t config = {};
  config.gridDim = grid;
  config.blockDim = block;
  config.dynamicSmemBytes = shared_bytes;
  config.stream = stream;
  config.attrs = &overlap;
  config.numAttrs = 1;
  const cudaError_t err = cudaLaunchKernelEx(&config, kernel, args...);
  if (err != cudaSuccess) throw_cuda_error(err, name, __FILE__, __LINE__);
}

// In a kernel launched by launch_kernel_overlapped: waits until the previous
// kernels in the stream have completed and their writes are visible (a
// no-op for an ordinary launch).
__device__ inline void wait_for_previous_kernel() {
#if defined(__CUDA_ARCH__) && __CUDA_ARCH__ >= 900
  asm volatile("griddepcontrol.wait;" ::: "memory");
#endif
}

// Lets the next kernel in the stream, if launched overlapped, schedule its
// blocks now (they wait in wait_for_previous_kernel for this kernel to
// finish: letting them launch shares nothing before completion).
__device__ inline void let_next_kernel_launch() {
#if defined(__CUDA_ARCH__) && __CUDA_ARCH__ >= 900
  asm volatile("griddepcontrol.launch_dependents;");
#endif
}

}  // namespace hexnav
