#pragma once
// Attention of one shared set of queries over segments of a packed token
// list: HEX-PMA's per-cell pooling (issue 31). The per-row maths of the
// forward and backward passes, written once for the CUDA kernels
// (kernels/segment_attention.cu) and the CPU loops
// (runtime/learn/segment_attention.cpp).
//
// Layouts (row-major; q and lse float32, the rest stored as T: float32, or
// bfloat16 in the CUDA kernels, the maths float32 either way):
//   q    [L, H, D]     the queries, the same for every segment
//   k, v [T, H, D]     the tokens; segment c holds rows [begin_c, end_c)
//   out  [C, L, H, D]  softmax_t(scale q.k_t) v_t over segment c's tokens
//   lse  [C, L, H]     log sum_t exp(scale q.k_t), the softmax's normaliser
// An empty segment gives out = 0 (and lse = -inf): it attends to nothing,
// as the dense masked attention does for a row with no valid key.
// D is a template parameter, so the accumulators stay in registers.
#include <math.h>

#include <cstdint>
#include <type_traits>

#include "core/hd.h"

namespace hexnav {

template <int D, class A, class B>
HEXNAV_HD float dot_of(const A* a, const B* b) {
  float s = 0.0f;
  for (int j = 0; j < D; ++j) s += float(a[j]) * float(b[j]);
  return s;
}

// One (segment, query, head) row of the forward pass: an online softmax
// over tokens [begin, end) of head h. q_row: q[l, h, :]. Writes out_row
// [D]; returns the row's lse.
template <int D, class T>
HEXNAV_HD float segment_attention_row(const float* q_row, const T* k, const T* v, int64_t begin, int64_t end,
                                      int32_t h, int32_t H, float scale, T* out_row) {
  float running_max = -INFINITY, sum = 0.0f, acc[D];
  for (int j = 0; j < D; ++j) acc[j] = 0.0f;
  // unrolled on the device: several tokens' loads in flight together
#if defined(__CUDA_ARCH__)
#pragma unroll 4
#endif
  for (int64_t t = begin; t < end; ++t) {
    const T* k_t = k + (t * H + h) * D;
    const T* v_t = v + (t * H + h) * D;
    const float s = scale * dot_of<D>(q_row, k_t);
    const float new_max = s > running_max ? s : running_max;
    const float rescale = expf(running_max - new_max);  // 0 at the first token
    const float p = expf(s - new_max);
    sum = sum * rescale + p;
    for (int j = 0; j < D; ++j) acc[j] = acc[j] * rescale + p * float(v_t[j]);
    running_max = new_max;
  }
  const float inv = sum > 0.0f ? 1.0f / sum : 0.0f;
  for (int j = 0; j < D; ++j) out_row[j] = T(acc[j] * inv);
  return sum > 0.0f ? running_max + logf(sum) : -INFINITY;
}

// The backward pass of one row, its query side: with p_t = exp(scale q.k_t
// - lse), dp_t = dout.v_t and Dsum = dout.out, the score gradient is
// ds_t = p_t (dp_t - Dsum) and dq = scale sum_t ds_t k_t. Adds this
// segment's share of q's gradient to dq_row [D]; returns Dsum, which the
// token side needs.
template <int D, class T>
HEXNAV_HD float segment_attention_dq_row(const float* q_row, const T* k, const T* v, int64_t begin, int64_t end,
                                         int32_t h, int32_t H, float scale, float lse, const T* dout_row,
                                         const T* out_row, float* dq_row) {
  const float dsum = dot_of<D>(dout_row, out_row);
  float dq[D];
  for (int j = 0; j < D; ++j) dq[j] = 0.0f;
#if defined(__CUDA_ARCH__)
#pragma unroll 4
#endif
  for (int64_t t = begin; t < end; ++t) {
    const T* k_t = k + (t * H + h) * D;
    const T* v_t = v + (t * H + h) * D;
    const float p = expf(scale * dot_of<D>(q_row, k_t) - lse);
    const float ds = p * (dot_of<D>(dout_row, v_t) - dsum);
    for (int j = 0; j < D; ++j) dq[j] += ds * float(k_t[j]);
  }
  for (int j = 0; j < D; ++j) dq_row[j] += scale * dq[j];
  return dsum;
}

// The backward pass of one (token, head), its key and value side, summed
// over the L queries of the token's segment c: dk = scale sum_l ds_l q_l,
// dv = sum_l p_l dout_l. lse_c, dsum_c [L, H] and dout_c [L, H, D] are
// segment c's rows. Writes dk_t, dv_t [D].
template <int D, class T>
HEXNAV_HD void segment_attention_dkv_token(const float* q, const T* k_t, const T* v_t, int32_t h, int32_t L,
                                           int32_t H, float scale, const float* lse_c, const float* dsum_c,
                                           const T* dout_c, T* dk_t, T* dv_t) {
  float dk[D], dv[D];
  for (int j = 0; j < D; ++j) dk[j] = dv[j] = 0.0f;
  for (int32_t l = 0; l < L; ++l) {
    const int32_t row = l * H + h;
    const float* q_row = q + int64_t(row) * D;
    const T* dout_row = dout_c + int64_t(row) * D;
    const float p = expf(scale * dot_of<D>(q_row, k_t) - lse_c[row]);
    const float ds = p * (dot_of<D>(dout_row, v_t) - dsum_c[row]);
    for (int j = 0; j < D; ++j) {
      dk[j] += ds * q_row[j];
      dv[j] += p * float(dout_row[j]);
    }
  }
  for (int j = 0; j < D; ++j) {
    dk_t[j] = T(scale * dk[j]);
    dv_t[j] = T(dv[j]);
  }
}

// Calls f(std::integral_constant<int, D>{}) for D = d, one of the head
// widths the fused op is built for (every HEX-PMA size: the paper's cell PMA
// has 16 heads of 4); false, calling nothing, for any other d.
template <class F>
bool with_head_width(int32_t d, F&& f) {
  switch (d) {
    case 4: f(std::integral_constant<int, 4>{}); return true;
    case 8: f(std::integral_constant<int, 8>{}); return true;
    case 16: f(std::integral_constant<int, 16>{}); return true;
    default: return false;
  }
}

inline bool segment_attention_head_width_supported(int32_t d) { return with_head_width(d, [](auto) {}); }

}  // namespace hexnav
