#pragma once
// The fused per-cell attention of HEX-PMA (issue 31): one shared set of
// queries (the PMA's seeds, projected once) attends over each segment of a
// packed token list (a cell's triangles), with an online softmax per
// segment, in one kernel forward and one backward (CUDA:
// kernels/segment_attention.cu; CPU: loops over the same per-row maths,
// core/segment_attention.h). Nothing of the dense [cells, heads, seeds,
// slots] score tensor is ever materialised, and no reduction uses atomics,
// so a run repeats.
#include <torch/types.h>

namespace hexnav::learn {

// softmax_t(scale q.k_t) v_t of every query over every segment:
//   q        [L, H, D] float32   the queries, shared by every segment
//   k, v     [T, H, D] float32   the tokens, segment by segment (on CUDA also bfloat16: q is then
//                                widened, the output is bfloat16, the maths float32)
//   offsets  [C + 1] int64       segment c holds tokens offsets[c] .. offsets[c + 1] - 1 (ascending,
//                                offsets[0] = 0, offsets[C] <= T; the tokens after offsets[C] belong to none)
// returns    [C, L, H, D]        0 for an empty segment (it attends to nothing)
// Differentiable in q, k and v (the tokens of no segment get zero
// gradients). float32: the fused kernels, D = 4, 8 or 16; another floating
// type (float64 for saliency maps) runs segment_attention_reference. All on
// one device (CPU or CUDA).
torch::Tensor segment_attention(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                                const torch::Tensor& offsets, double scale);

// The same function in plain LibTorch ops, each segment's tokens gathered
// into rows of the longest segment's length (memory C x S_max x L x H), the
// twin the fused op is checked against.
torch::Tensor segment_attention_reference(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                                          const torch::Tensor& offsets, double scale);

}  // namespace hexnav::learn
