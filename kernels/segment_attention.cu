// The fused segment attention of HEX-PMA's per-cell pooling (issue 31): one
// block per segment (cell); a thread per (query, head) row in the forward
// pass and the query side of the backward pass, a thread per (token, head)
// on the key and value side. Every output element is written by one
// thread: no atomics, so a run repeats bit for bit.
#include "core/segment_attention.h"
#include "device/launch.cuh"
#include "segment_attention_launch.h"

namespace hexnav {

namespace {

constexpr int kSegmentThreads = 256;

template <int D>
__global__ void __launch_bounds__(kSegmentThreads)
    segment_attention_forward_kernel(SegmentAttentionArgs a, float* out, float* lse) {
  const int64_t c = blockIdx.x;
  const int64_t begin = a.offsets[c], end = a.offsets[c + 1];
  const int32_t rows = a.queries * a.heads;
  for (int32_t r = threadIdx.x; r < rows; r += blockDim.x) {
    const int64_t row = c * rows + r;
    lse[row] = segment_attention_row<D>(a.q + int64_t(r) * D, a.k, a.v, begin, end, r % a.heads, a.heads, a.scale,
                                        out + row * D);
  }
}

template <int D>
__global__ void __launch_bounds__(kSegmentThreads)
    segment_attention_backward_kernel(SegmentAttentionArgs a, const float* out, const float* lse, const float* dout,
                                      float* dq_partial, float* dk, float* dv) {
  extern __shared__ float dsum[];  // [L * H]: dout.out of each row of this segment
  const int64_t c = blockIdx.x;
  const int64_t begin = a.offsets[c], end = a.offsets[c + 1];
  const int32_t rows = a.queries * a.heads;
  const float* lse_c = lse + c * rows;
  const float* dout_c = dout + c * rows * D;
  for (int32_t r = threadIdx.x; r < rows; r += blockDim.x) {
    const int64_t row = c * rows + r;
    dsum[r] = segment_attention_dq_row<D>(a.q + int64_t(r) * D, a.k, a.v, begin, end, r % a.heads, a.heads, a.scale,
                                          lse_c[r], dout_c + int64_t(r) * D, out + row * D, dq_partial + row * D);
  }
  __syncthreads();
  const int64_t pairs = (end - begin) * a.heads;
  for (int64_t i = threadIdx.x; i < pairs; i += blockDim.x) {
    const int64_t t = begin + i / a.heads;
    const int32_t h = int32_t(i % a.heads);
    const int64_t at = (t * a.heads + h) * D;
    segment_attention_dkv_token<D>(a.q, a.k + at, a.v + at, h, a.queries, a.heads, a.scale, lse_c, dsum, dout_c,
                                   dk + at, dv + at);
  }
}

}  // namespace

[[noreturn]] void head_width_not_built(int32_t d) {
  throw Error("segment attention: head width " + std::to_string(d) + " is not built (4, 8 or 16)");
}

void launch_segment_attention_forward(const SegmentAttentionArgs& a, float* out, float* lse, cudaStream_t stream) {
  const bool built = with_head_width(a.head_width, [&](auto width) {
    launch_kernel("segment_attention_forward_kernel", segment_attention_forward_kernel<decltype(width)::value>,
                  dim3(unsigned(a.segments)), dim3(kSegmentThreads), 0, stream, a, out, lse);
  });
  if (!built) head_width_not_built(a.head_width);
}

void launch_segment_attention_backward(const SegmentAttentionArgs& a, const float* out, const float* lse,
                                       const float* dout, float* dq_partial, float* dk, float* dv,
                                       cudaStream_t stream) {
  const size_t shared = size_t(a.queries) * size_t(a.heads) * sizeof(float);  // Dsum of each row
  const bool built = with_head_width(a.head_width, [&](auto width) {
    launch_kernel("segment_attention_backward_kernel", segment_attention_backward_kernel<decltype(width)::value>,
                  dim3(unsigned(a.segments)), dim3(kSegmentThreads), shared, stream, a, out, lse, dout, dq_partial,
                  dk, dv);
  });
  if (!built) head_width_not_built(a.head_width);
}

}  // namespace hexnav
