#pragma once
// Launchers of the fused segment attention (core/segment_attention.h has the
// maths and the layouts; runtime/learn/segment_attention.h wraps them as a
// differentiable LibTorch op). CUDA-free header.
#include <cuda_runtime_api.h>

#include <cstdint>

namespace hexnav {

struct SegmentAttentionArgs {
  const float* q = nullptr;        // [L, H, D] device
  const float* k = nullptr;        // [T, H, D] device
  const float* v = nullptr;        // [T, H, D] device
  const int64_t* offsets = nullptr;  // [C + 1] device, ascending: segment c = tokens [offsets[c], offsets[c + 1])
  int32_t segments = 0;            // C
  int32_t queries = 0;             // L
  int32_t heads = 0;               // H
  int32_t head_width = 0;          // D: 4, 8 or 16 (segment_attention_head_width_supported)
  float scale = 1.0f;              // score = scale q.k
};

// out [C, L, H, D], lse [C, L, H]: one block per segment.
void launch_segment_attention_forward(const SegmentAttentionArgs& a, float* out, float* lse, cudaStream_t stream);

// From the forward's out and lse and the output gradient dout [C, L, H, D]:
// dq_partial [C, L, H, D] (each segment's share of q's gradient, summed by
// the caller: no atomics, so the sum is deterministic), dk and dv [T, H, D]
// for the tokens of a segment (the caller zeroes the rows of no segment).
void launch_segment_attention_backward(const SegmentAttentionArgs& a, const float* out, const float* lse,
                                       const float* dout, float* dq_partial, float* dk, float* dv,
                                       cudaStream_t stream);

}  // namespace hexnav
