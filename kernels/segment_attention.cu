// The fused segment attention of HEX-PMA's per-cell pooling (issue 31). A
// fixed grid of blocks strides over the segments (cells); in each, a thread
// per (query, head) row in the forward pass and the query side of the
// backward pass, a thread per (token, head) on the key and value side. Every
// output element is written by one thread, and each row's share of q's
// gradient is summed by one thread per block in segment order: no atomics,
// so a run repeats bit for bit. k, v, out and their gradients are float32
// or bfloat16 in memory, the maths float32.
#include <cuda_bf16.h>

#include <algorithm>

#include "core/error.h"
#include "core/segment_attention.h"
#include "device/launch.cuh"
#include "segment_attention_launch.h"

namespace hexnav {

namespace {

constexpr int kSegmentThreads = 256;
// Blocks of either pass: enough to fill the GPU several times over, few
// enough that the backward pass's partial sums of q's gradient stay small.
constexpr int32_t kMaxSegmentBlocks = 2048;

int32_t segment_blocks(int32_t segments) { return std::max(1, std::min(segments, kMaxSegmentBlocks)); }

template <int D, class T>
__global__ void __launch_bounds__(kSegmentThreads)
    segment_attention_forward_kernel(SegmentAttentionArgs a, T* out, float* lse) {
  const T* k = static_cast<const T*>(a.k);
  const T* v = static_cast<const T*>(a.v);
  const int32_t rows = a.queries * a.heads;
  for (int64_t c = blockIdx.x; c < a.segments; c += gridDim.x) {
    const int64_t begin = a.offsets[c], end = a.offsets[c + 1];
    for (int32_t r = threadIdx.x; r < rows; r += blockDim.x) {
      const int64_t row = c * rows + r;
      lse[row] = segment_attention_row<D>(a.q + int64_t(r) * D, k, v, begin, end, r % a.heads, a.heads, a.scale,
                                          out + row * D);
    }
  }
}

template <int D, class T>
__global__ void __launch_bounds__(kSegmentThreads)
    segment_attention_backward_kernel(SegmentAttentionArgs a, const T* out, const float* lse, const T* dout,
                                      float* dq_partial, T* dk, T* dv) {
  extern __shared__ float dsum[];  // [L * H]: dout.out of each row of the segment at hand
  const T* k = static_cast<const T*>(a.k);
  const T* v = static_cast<const T*>(a.v);
  const int32_t rows = a.queries * a.heads;
  // this block's share of q's gradient: row r is thread r's alone, summed
  // in registers where the block has a thread a row, else in place
  float* dq_block = dq_partial + int64_t(blockIdx.x) * rows * D;
  const bool row_a_thread = rows <= int32_t(blockDim.x);
  float dq_own[D];
  for (int j = 0; j < D; ++j) dq_own[j] = 0.0f;
  if (!row_a_thread)
    for (int32_t r = threadIdx.x; r < rows; r += blockDim.x)
      for (int j = 0; j < D; ++j) dq_block[int64_t(r) * D + j] = 0.0f;
  for (int64_t c = blockIdx.x; c < a.segments; c += gridDim.x) {
    const int64_t begin = a.offsets[c], end = a.offsets[c + 1];
    const float* lse_c = lse + c * rows;
    const T* dout_c = dout + c * rows * D;
    for (int32_t r = threadIdx.x; r < rows; r += blockDim.x) {
      dsum[r] = segment_attention_dq_row<D>(a.q + int64_t(r) * D, k, v, begin, end, r % a.heads, a.heads, a.scale,
                                            lse_c[r], dout_c + int64_t(r) * D, out + (c * rows + r) * D,
                                            row_a_thread ? dq_own : dq_block + int64_t(r) * D);
    }
    __syncthreads();
    const int64_t pairs = (end - begin) * a.heads;
    for (int64_t i = threadIdx.x; i < pairs; i += blockDim.x) {
      const int64_t t = begin + i / a.heads;
      const int32_t h = int32_t(i % a.heads);
      const int64_t at = (t * a.heads + h) * D;
      segment_attention_dkv_token<D>(a.q, k + at, v + at, h, a.queries, a.heads, a.scale, lse_c, dsum, dout_c,
                                     dk + at, dv + at);
    }
    __syncthreads();  // dsum is the next segment's
  }
  if (row_a_thread && int32_t(threadIdx.x) < rows)
    for (int j = 0; j < D; ++j) dq_block[int64_t(threadIdx.x) * D + j] = dq_own[j];
  // the rows of no segment (before the first, after the last: a pool's
  // unfilled tail) take a zero gradient
  const int64_t first = a.offsets[0], last = a.offsets[a.segments], width = int64_t(a.heads) * D;
  const int64_t outside = (first + a.tokens - last) * width;
  for (int64_t i = int64_t(blockIdx.x) * blockDim.x + threadIdx.x; i < outside; i += int64_t(gridDim.x) * blockDim.x) {
    const int64_t t = i / width < first ? i / width : last + (i / width - first);
    dk[t * width + i % width] = T(0.0f);
    dv[t * width + i % width] = T(0.0f);
  }
}

template <class T>
struct Storage {
  using type = T;
};

// f(head width, storage) for the built ones; throws naming any other.
template <class F>
void with_built(const SegmentAttentionArgs& a, F&& f) {
  const bool built = with_head_width(a.head_width, [&](auto width) {
    switch (a.storage) {
      case SegmentAttentionStorage::f32: return f(width, Storage<float>{});
      case SegmentAttentionStorage::bf16: return f(width, Storage<__nv_bfloat16>{});
    }
    throw Error("segment attention: storage " + std::to_string(int(a.storage)) + " is not built (float32, bfloat16)");
  });
  if (!built) throw Error("segment attention: head width " + std::to_string(a.head_width) + " is not built (4, 8 or 16)");
}

}  // namespace

void launch_segment_attention_forward(const SegmentAttentionArgs& a, void* out, float* lse, cudaStream_t stream) {
  with_built(a, [&](auto width, auto storage) {
    using T = typename decltype(storage)::type;
    launch_kernel("segment_attention_forward_kernel",
                  segment_attention_forward_kernel<decltype(width)::value, T>, dim3(unsigned(segment_blocks(a.segments))),
                  dim3(kSegmentThreads), 0, stream, a, static_cast<T*>(out), lse);
  });
}

int32_t segment_attention_backward_blocks(int32_t segments) { return segment_blocks(segments); }

void launch_segment_attention_backward(const SegmentAttentionArgs& a, const void* out, const float* lse,
                                       const void* dout, float* dq_partial, void* dk, void* dv, cudaStream_t stream) {
  const size_t shared = size_t(a.queries) * size_t(a.heads) * sizeof(float);  // Dsum of each row
  with_built(a, [&](auto width, auto storage) {
    using T = typename decltype(storage)::type;
    launch_kernel("segment_attention_backward_kernel",
                  segment_attention_backward_kernel<decltype(width)::value, T>,
                  dim3(unsigned(segment_blocks(a.segments))), dim3(kSegmentThreads), shared, stream, a,
                  static_cast<const T*>(out), lse, static_cast<const T*>(dout), dq_partial, static_cast<T*>(dk),
                  static_cast<T*>(dv));
  });
}

}  // namespace hexnav
