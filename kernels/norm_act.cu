// The fused LayerNorm + activation (kernels/norm_act_launch.h): a warp per
// row with the row's features in registers (lane l holds features l, l + 32,
// ...: every load and store is a whole 128-byte line). The backward pass
// sums the parameters' gradients per block in registers and shared memory in
// a fixed order, and the caller sums the blocks: no atomics, so a run
// repeats bit for bit.
#include <cuda_bf16.h>

#include <algorithm>
#include <string>
#include <type_traits>

#include "core/error.h"
#include "device/launch.cuh"
#include "norm_act_launch.h"

namespace hexnav {

namespace {

constexpr int kWarpsPerBlock = 8;
constexpr int kNormActThreads = kWarpsPerBlock * 32;

__device__ inline float warp_sum(float v) {
  for (int offset = 16; offset > 0; offset >>= 1) v += __shfl_xor_sync(0xffffffffu, v, offset);
  return v;
}

__device__ inline float to_float(float v) { return v; }
__device__ inline float to_float(__nv_bfloat16 v) { return __bfloat162float(v); }

template <class T>
__device__ inline T from_float(float v) {
  if constexpr (std::is_same_v<T, __nv_bfloat16>) return __float2bfloat16_rn(v);
  else return v;
}

__device__ inline float sigmoid(float a) { return 1.0f / (1.0f + expf(-a)); }

template <NormActivation Act>
__device__ inline float activate(float a) {
  if constexpr (Act == NormActivation::silu) return a * sigmoid(a);
  if constexpr (Act == NormActivation::relu) return a > 0.0f ? a : 0.0f;
  return a;
}

// d act(a) / d a
template <NormActivation Act>
__device__ inline float activate_slope(float a) {
  if constexpr (Act == NormActivation::silu) {
    const float s = sigmoid(a);
    return s * (1.0f + a * (1.0f - s));
  }
  if constexpr (Act == NormActivation::relu) return a > 0.0f ? 1.0f : 0.0f;
  return 1.0f;
}

// A row's features into v (0 past the width); its mean and rstd.
template <int kPerLane, class X>
__device__ inline void load_row(const NormActArgs& a, int64_t row, int lane, float (&v)[kPerLane], float& mean,
                                float& rstd) {
  const X* x = static_cast<const X*>(a.x) + row * a.width;
  float sum = 0.0f;
#pragma unroll
  for (int i = 0; i < kPerLane; ++i) {
    const int c = lane + 32 * i;
    v[i] = c < a.width ? to_float(x[c]) : 0.0f;
    sum += v[i];
  }
  mean = warp_sum(sum) / float(a.width);
  float squares = 0.0f;
#pragma unroll
  for (int i = 0; i < kPerLane; ++i) {
    const float d = lane + 32 * i < a.width ? v[i] - mean : 0.0f;
    squares += d * d;
  }
  rstd = rsqrtf(warp_sum(squares) / float(a.width) + a.eps);
}

template <int kPerLane, NormActivation Act, class X, class Y>
__global__ void __launch_bounds__(kNormActThreads)
    norm_act_forward_kernel(NormActArgs a, Y* y, float* mean_out, float* rstd_out, const Y* shift, X* shifted) {
  const int64_t row = int64_t(blockIdx.x) * kWarpsPerBlock + threadIdx.x / 32;
  const int lane = int(threadIdx.x % 32);
  if (row >= a.rows) return;
  float v[kPerLane], mean, rstd;
  load_row<kPerLane, X>(a, row, lane, v, mean, rstd);
  Y* out = y + row * a.width;
#pragma unroll
  for (int i = 0; i < kPerLane; ++i) {
    const int c = lane + 32 * i;
    if (c < a.width) out[c] = from_float<Y>(activate<Act>((v[i] - mean) * rstd * a.gamma[c] + a.beta[c]));
  }
  if (shifted != nullptr) {
    X* s = shifted + row * a.width;
#pragma unroll
    for (int i = 0; i < kPerLane; ++i) {
      const int c = lane + 32 * i;
      if (c < a.width) s[c] = from_float<X>(v[i] + to_float(shift[c]));
    }
  }
  if (lane == 0) {
    mean_out[row] = mean;
    rstd_out[row] = rstd;
  }
}

// Rows each backward block takes: at least a row per warp, and at most 4096
// blocks, so the partial sums stay small.
int64_t rows_per_backward_block(int64_t rows) {
  constexpr int64_t kMaxBlocks = 4096;
  const int64_t per_block = (rows + kMaxBlocks - 1) / kMaxBlocks;
  return std::max<int64_t>(kWarpsPerBlock, (per_block + kWarpsPerBlock - 1) / kWarpsPerBlock * kWarpsPerBlock);
}

template <int kPerLane, NormActivation Act, class X, class Y>
__global__ void __launch_bounds__(kNormActThreads)
    norm_act_backward_kernel(NormActArgs a, const Y* dy, const float* mean_in, const float* rstd_in,
                             const X* residual, X* dx, float* dgamma_partial, float* dbeta_partial,
                             float* residual_partial, int64_t rows_per_block) {
  __shared__ float dgamma_warp[kWarpsPerBlock][kNormActMaxWidth];
  __shared__ float dbeta_warp[kWarpsPerBlock][kNormActMaxWidth];
  __shared__ float residual_warp[kWarpsPerBlock][kNormActMaxWidth];
  const int warp = int(threadIdx.x / 32), lane = int(threadIdx.x % 32);
  float dgamma[kPerLane] = {}, dbeta[kPerLane] = {}, residual_sum[kPerLane] = {};
  const int64_t first = int64_t(blockIdx.x) * rows_per_block;
  const int64_t last = first + rows_per_block < a.rows ? first + rows_per_block : a.rows;
  const float inv_width = 1.0f / float(a.width);
  for (int64_t row = first + warp; row < last; row += kWarpsPerBlock) {
    const X* x = static_cast<const X*>(a.x) + row * a.width;
    const Y* g_out = dy + row * a.width;
    const float mean = mean_in[row], rstd = rstd_in[row];
    float u[kPerLane], g[kPerLane], sum_g = 0.0f, sum_gu = 0.0f;
#pragma unroll
    for (int i = 0; i < kPerLane; ++i) {
      const int c = lane + 32 * i;
      u[i] = g[i] = 0.0f;
      if (c >= a.width) continue;
      u[i] = (to_float(x[c]) - mean) * rstd;
      const float da = to_float(g_out[c]) * activate_slope<Act>(u[i] * a.gamma[c] + a.beta[c]);
      dgamma[i] += da * u[i];
      dbeta[i] += da;
      g[i] = da * a.gamma[c];
      sum_g += g[i];
      sum_gu += g[i] * u[i];
    }
    sum_g = warp_sum(sum_g) * inv_width;
    sum_gu = warp_sum(sum_gu) * inv_width;
    X* out = dx + row * a.width;
#pragma unroll
    for (int i = 0; i < kPerLane; ++i) {
      const int c = lane + 32 * i;
      if (c >= a.width) continue;
      const float r = residual != nullptr ? to_float(residual[row * a.width + c]) : 0.0f;
      residual_sum[i] += r;
      out[c] = from_float<X>(rstd * (g[i] - sum_g - u[i] * sum_gu) + r);
    }
  }
#pragma unroll
  for (int i = 0; i < kPerLane; ++i) {
    const int c = lane + 32 * i;
    if (c < a.width) {
      dgamma_warp[warp][c] = dgamma[i];
      dbeta_warp[warp][c] = dbeta[i];
      residual_warp[warp][c] = residual_sum[i];
    }
  }
  __syncthreads();
  for (int c = int(threadIdx.x); c < a.width; c += kNormActThreads) {
    float sg = 0.0f, sb = 0.0f, sr = 0.0f;
    for (int w = 0; w < kWarpsPerBlock; ++w) {  // in warp order: the same sum every run
      sg += dgamma_warp[w][c];
      sb += dbeta_warp[w][c];
      sr += residual_warp[w][c];
    }
    dgamma_partial[int64_t(blockIdx.x) * a.width + c] = sg;
    dbeta_partial[int64_t(blockIdx.x) * a.width + c] = sb;
    if (residual_partial != nullptr) residual_partial[int64_t(blockIdx.x) * a.width + c] = sr;
  }
}

template <class T>
struct Storage {
  using type = T;
};

// f(per-lane features, activation, x's storage, y's storage) for the built
// widths, activations and storages.
template <class F>
void with_norm_act(const NormActArgs& a, F&& f) {
  if (a.width < 1 || a.width > kNormActMaxWidth)
    throw Error("norm_act: width " + std::to_string(a.width) + " is not built (1 .. 256)");
  using Act = NormActivation;
  using S = NormActStorage;
  auto by_storage = [&](auto per_lane, auto act) {
    if (a.x_storage == S::f32 && a.y_storage == S::f32) return f(per_lane, act, Storage<float>{}, Storage<float>{});
    if (a.x_storage == S::f32 && a.y_storage == S::bf16)
      return f(per_lane, act, Storage<float>{}, Storage<__nv_bfloat16>{});
    if (a.x_storage == S::bf16 && a.y_storage == S::bf16)
      return f(per_lane, act, Storage<__nv_bfloat16>{}, Storage<__nv_bfloat16>{});
    throw Error("norm_act: x stored as " + std::to_string(int(a.x_storage)) + " and y as " +
                std::to_string(int(a.y_storage)) + " is not built (float32 x: float32 or bfloat16 y; bfloat16 x: "
                "bfloat16 y)");
  };
  auto by_act = [&](auto per_lane) {
    switch (a.act) {
      case Act::identity: return by_storage(per_lane, std::integral_constant<Act, Act::identity>{});
      case Act::silu: return by_storage(per_lane, std::integral_constant<Act, Act::silu>{});
      case Act::relu: return by_storage(per_lane, std::integral_constant<Act, Act::relu>{});
    }
    throw Error("norm_act: unknown activation " + std::to_string(int(a.act)));
  };
  if (a.width <= 32) by_act(std::integral_constant<int, 1>{});
  else if (a.width <= 64) by_act(std::integral_constant<int, 2>{});
  else if (a.width <= 128) by_act(std::integral_constant<int, 4>{});
  else by_act(std::integral_constant<int, 8>{});
}

}  // namespace

void launch_norm_act_forward(const NormActArgs& a, void* y, float* mean, float* rstd, const void* shift,
                             void* shifted, cudaStream_t stream) {
  if (shifted != nullptr && a.x_storage != a.y_storage)
    throw Error("norm_act: a shifted copy of x needs x and y stored alike (x " + std::to_string(int(a.x_storage)) +
                ", y " + std::to_string(int(a.y_storage)) + ")");
  with_norm_act(a, [&](auto per_lane, auto act, auto x_storage, auto y_storage) {
    using X = typename decltype(x_storage)::type;
    using Y = typename decltype(y_storage)::type;
    launch_kernel("norm_act_forward_kernel",
                  norm_act_forward_kernel<decltype(per_lane)::value, decltype(act)::value, X, Y>,
                  dim3(unsigned((a.rows + kWarpsPerBlock - 1) / kWarpsPerBlock)), dim3(kNormActThreads), 0, stream, a,
                  static_cast<Y*>(y), mean, rstd, static_cast<const Y*>(shift), static_cast<X*>(shifted));
  });
}

int32_t norm_act_backward_blocks(int64_t rows) {
  const int64_t per_block = rows_per_backward_block(rows);
  return int32_t((rows + per_block - 1) / per_block);
}

void launch_norm_act_backward(const NormActArgs& a, const void* dy, const float* mean, const float* rstd,
                              const void* residual, void* dx, float* dgamma_partial, float* dbeta_partial,
                              float* residual_partial, cudaStream_t stream) {
  with_norm_act(a, [&](auto per_lane, auto act, auto x_storage, auto y_storage) {
    using X = typename decltype(x_storage)::type;
    using Y = typename decltype(y_storage)::type;
    launch_kernel("norm_act_backward_kernel",
                  norm_act_backward_kernel<decltype(per_lane)::value, decltype(act)::value, X, Y>,
                  dim3(unsigned(norm_act_backward_blocks(a.rows))), dim3(kNormActThreads), 0, stream, a,
                  static_cast<const Y*>(dy), mean, rstd, static_cast<const X*>(residual), static_cast<X*>(dx),
                  dgamma_partial, dbeta_partial, residual_partial, rows_per_backward_block(a.rows));
  });
}

}  // namespace hexnav
