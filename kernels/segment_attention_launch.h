#pragma once
// Launchers of the fused segment attention (core/segment_attention.h has the
// maths and the layouts; runtime/learn/segment_attention.h wraps them as a
// differentiable LibTorch op). CUDA-free header.
#include <cuda_runtime_api.h>

#include <cstdint>

namespace hexnav {

// How k, v, out, dout, dk and dv are stored; q, lse and dq are float32, and
// the maths is float32 either way.
enum class SegmentAttentionStorage : int32_t { f32 = 0, bf16 = 1 };

struct SegmentAttentionArgs {
  const float* q = nullptr;          // [L, H, D] device
  const void* k = nullptr;           // [T, H, D] device
  const void* v = nullptr;           // [T, H, D] device
  const int64_t* offsets = nullptr;  // [C + 1] device, ascending: segment c = tokens [offsets[c], offsets[c + 1])
  int64_t tokens = 0;                // T
  int32_t segments = 0;              // C
  int32_t queries = 0;               // L
  int32_t heads = 0;                 // H
  int32_t head_width = 0;            // D: 4, 8 or 16 (segment_attention_head_width_supported)
  float scale = 1.0f;                // score = scale q.k
  SegmentAttentionStorage storage = SegmentAttentionStorage::f32;
};

// out [C, L, H, D] (a.storage), lse [C, L, H].
void launch_segment_attention_forward(const SegmentAttentionArgs& a, void* out, float* lse, cudaStream_t stream);

// Blocks of the backward pass for C segments: the rows of dq_partial.
int32_t segment_attention_backward_blocks(int32_t segments);

// From the forward's out and lse and the output gradient dout [C, L, H, D]:
// dq_partial [segment_attention_backward_blocks(C), L, H, D] (each block's
// share of q's gradient, summed by the caller: no atomics, so the sum is
// deterministic), and dk and dv [T, H, D] (a.storage), zero on the rows
// of no segment.
void launch_segment_attention_backward(const SegmentAttentionArgs& a, const void* out, const float* lse,
                                       const void* dout, float* dq_partial, void* dk, void* dv, cudaStream_t stream);

}  // namespace hexnav
