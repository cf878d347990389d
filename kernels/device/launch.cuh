#pragma once
// The one launch helper (ordinary or overlapped), checked at once: the
// launch's own error (a bad configuration) throws here, asynchronous faults
// surface at the next checked call.
#include <cuda_runtime.h>

#include <cstdint>
#include <utility>

#include "cuda_check.h"

namespace hexnav {

constexpr int kThreadsPerBlock = 256;

inline unsigned blocks_for(int64_t n, int threads = kThreadsPerBlock) {
  return unsigned((n + threads - 1) / threads);
}

namespace detail {
// Both launches below: one call, checked at once.
template <class... Params, class... Args>
void launch(bool overlapped, const char* name, void (*kernel)(Params...), dim3 grid, dim3 block,
            size_t shared_bytes, cudaStream_t stream, Args&&... args) {
  if (grid.x == 0) return;
  cudaLaunchAttribute overlap;
  overlap.id = cudaLaunchAttributeProgrammaticStreamSerialization;
  overlap.val.programmaticStreamSerializationAllowed = 1;
  cudaLaunchConfig_t config = {};
  config.gridDim = grid;
  config.blockDim = block;
  config.dynamicSmemBytes = shared_bytes;
  config.stream = stream;
  config.attrs = overlapped ? &overlap : nullptr;
  config.numAttrs = overlapped ? 1 : 0;
  const cudaError_t err = cudaLaunchKernelEx(&config, kernel, std::forward<Args>(args)...);
  if (err != cudaSuccess) throw_cuda_error(err, name, __FILE__, __LINE__);
}
}  // namespace detail

// An ordinary launch: the kernel starts once the previous one in the stream
// has finished.
template <class Kernel, class... Args>
void launch_kernel(const char* name, Kernel kernel, dim3 grid, dim3 block, size_t shared_bytes,
                   cudaStream_t stream, Args&&... args) {
  detail::launch(/*overlapped=*/false, name, kernel, grid, block, shared_bytes, stream, std::forward<Args>(args)...);
}

// The same launch as a programmatic dependent launch (compute capability
// 9.0+; elsewhere an ordinary one): the kernel's blocks may be scheduled
// while the previous kernel in the stream still runs, once that kernel lets
// them (let_next_kernel_launch), so the launch latency between the step's
// kernels overlaps their work. The kernel must call wait_for_previous_kernel
// before it touches memory the previous kernels write.
template <class Kernel, class... Args>
void launch_kernel_overlapped(const char* name, Kernel kernel, dim3 grid, dim3 block, size_t shared_bytes,
                              cudaStream_t stream, Args&&... args) {
  detail::launch(/*overlapped=*/true, name, kernel, grid, block, shared_bytes, stream, std::forward<Args>(args)...);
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
