// The fused LayerNorm + activation (kernels/norm_act_launch.h): a warp per
// row with the row's features in registers, loaded and stored as whole
// vectors where the width and alignment allow (feature_of below). The backward pass
// sums the parameters' gradients per block in registers and shared memory in
// a fixed order, and the caller sums the blocks: no atomics, so a run
// repeats bit for bit.
#include <cuda_bf16.h>

#include <algorithm>
#include <cstdint>
#include <initializer_list>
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

// Where a row's features lie in its lane's registers. Contiguous (width =
// 32 kPerLane, every pointer aligned to a lane's share): lane l holds features
// l kPerLane .. l kPerLane + kPerLane - 1, loaded and stored as whole vectors
// (a bfloat16 row of 256 in one 16-byte load a lane). Strided (any other
// width or alignment): lane l holds features l, l + 32, ...
template <int kPerLane, bool kContiguous>
__device__ inline int feature_of(int lane, int i) {
  return kContiguous ? lane * kPerLane + i : lane + 32 * i;
}

// kPerLane values of T as one aligned vector (at most 16 bytes a load).
template <int kPerLane, class T>
struct alignas(kPerLane * sizeof(T) < 16 ? kPerLane * sizeof(T) : 16) LaneVector {
  T v[kPerLane];
};

// Bytes of a lane's share of a contiguous row: the alignment every pointer
// needs for the contiguous layout.
template <int kPerLane, class T>
constexpr size_t lane_alignment() {
  return alignof(LaneVector<kPerLane, T>);
}

// v[i] = row[feature_of(lane, i)] as float (0 past the width).
template <int kPerLane, bool kContiguous, class T>
__device__ inline void load_lane(const T* row, int width, int lane, float (&v)[kPerLane]) {
  if constexpr (kContiguous) {
    const LaneVector<kPerLane, T> p = reinterpret_cast<const LaneVector<kPerLane, T>*>(row)[lane];
#pragma unroll
    for (int i = 0; i < kPerLane; ++i) v[i] = to_float(p.v[i]);
  } else {
#pragma unroll
    for (int i = 0; i < kPerLane; ++i) {
      const int c = feature_of<kPerLane, false>(lane, i);
      v[i] = c < width ? to_float(row[c]) : 0.0f;
    }
  }
}

// row[feature_of(lane, i)] = v[i] (within the width).
template <int kPerLane, bool kContiguous, class T>
__device__ inline void store_lane(T* row, int width, int lane, const float (&v)[kPerLane]) {
  if constexpr (kContiguous) {
    LaneVector<kPerLane, T> p;
#pragma unroll
    for (int i = 0; i < kPerLane; ++i) p.v[i] = from_float<T>(v[i]);
    reinterpret_cast<LaneVector<kPerLane, T>*>(row)[lane] = p;
  } else {
#pragma unroll
    for (int i = 0; i < kPerLane; ++i) {
      const int c = feature_of<kPerLane, false>(lane, i);
      if (c < width) row[c] = from_float<T>(v[i]);
    }
  }
}

// A row's mean and rstd from its lane values v (0 past the width).
template <int kPerLane, bool kContiguous>
__device__ inline void row_statistics(const NormActArgs& a, int lane, const float (&v)[kPerLane], float& mean,
                                      float& rstd) {
  float sum = 0.0f;
#pragma unroll
  for (int i = 0; i < kPerLane; ++i) sum += v[i];
  mean = warp_sum(sum) / float(a.width);
  float squares = 0.0f;
#pragma unroll
  for (int i = 0; i < kPerLane; ++i) {
    const float d = feature_of<kPerLane, kContiguous>(lane, i) < a.width ? v[i] - mean : 0.0f;
    squares += d * d;
  }
  rstd = rsqrtf(warp_sum(squares) / float(a.width) + a.eps);
}

// Rows each warp of the forward pass takes, their loads issued together:
// with one row a warp too few bytes are in flight for the memory's
// bandwidth (a bfloat16 row of 256 is 512 bytes). Four blocks an SM (at
// most 64 registers a thread).
constexpr int kForwardRowsPerWarp = 2;
constexpr int kForwardRowsPerBlock = kWarpsPerBlock * kForwardRowsPerWarp;

template <int kPerLane, bool kContiguous, NormActivation Act, class X, class Y>
__global__ void __launch_bounds__(kNormActThreads, 4)
    norm_act_forward_kernel(NormActArgs a, Y* y, float* mean_out, float* rstd_out, const Y* shift, X* shifted) {
  const int64_t first = (int64_t(blockIdx.x) * kWarpsPerBlock + threadIdx.x / 32) * kForwardRowsPerWarp;
  const int lane = int(threadIdx.x % 32);
  float v[kForwardRowsPerWarp][kPerLane];
#pragma unroll
  for (int k = 0; k < kForwardRowsPerWarp; ++k)
    if (first + k < a.rows)
      load_lane<kPerLane, kContiguous>(static_cast<const X*>(a.x) + (first + k) * a.width, a.width, lane, v[k]);
  float gamma[kPerLane], beta[kPerLane];
  load_lane<kPerLane, kContiguous>(a.gamma, a.width, lane, gamma);
  load_lane<kPerLane, kContiguous>(a.beta, a.width, lane, beta);
#pragma unroll
  for (int k = 0; k < kForwardRowsPerWarp; ++k) {
    const int64_t row = first + k;
    if (row >= a.rows) break;  // the same for the whole warp
    float mean, rstd, out[kPerLane];
    row_statistics<kPerLane, kContiguous>(a, lane, v[k], mean, rstd);
#pragma unroll
    for (int i = 0; i < kPerLane; ++i) out[i] = activate<Act>((v[k][i] - mean) * rstd * gamma[i] + beta[i]);
    store_lane<kPerLane, kContiguous>(y + row * a.width, a.width, lane, out);
    if (shifted != nullptr) {
      float s[kPerLane];
      load_lane<kPerLane, kContiguous>(shift, a.width, lane, s);
#pragma unroll
      for (int i = 0; i < kPerLane; ++i) s[i] += v[k][i];
      store_lane<kPerLane, kContiguous>(shifted + row * a.width, a.width, lane, s);
    }
    if (lane == 0) {
      mean_out[row] = mean;
      rstd_out[row] = rstd;
    }
  }
}

// Rows each backward block takes: at least a row per warp, and at most 4096
// blocks, so the partial sums stay small.
int64_t rows_per_backward_block(int64_t rows) {
  constexpr int64_t kMaxBlocks = 4096;
  const int64_t per_block = (rows + kMaxBlocks - 1) / kMaxBlocks;
  return std::max<int64_t>(kWarpsPerBlock, (per_block + kWarpsPerBlock - 1) / kWarpsPerBlock * kWarpsPerBlock);
}

// The slot of feature c in a warp's [kPerLane][32] shared sums: (i, lane)
// for c = feature_of(lane, i), so a warp's 32 lanes add into 32 banks.
template <int kPerLane, bool kContiguous>
__device__ inline int slot_of(int c) {
  return kContiguous ? (c % kPerLane) * 32 + c / kPerLane : c;
}

// Each warp sums its rows' parameter gradients in its own shared rows (a
// lane only ever adds into its own features' slots, in row order), then the
// block sums its warps in warp order: the same sums every run. The sums out
// of registers leave room for four blocks an SM (at most 64 registers a
// thread): the loads of enough rows in flight to approach the memory's
// bandwidth.
template <int kPerLane, bool kContiguous, NormActivation Act, class X, class Y>
__global__ void __launch_bounds__(kNormActThreads, 4)
    norm_act_backward_kernel(NormActArgs a, const Y* dy, const float* mean_in, const float* rstd_in,
                             const X* residual, X* dx, float* dgamma_partial, float* dbeta_partial,
                             float* residual_partial, int64_t rows_per_block) {
  __shared__ float dgamma_warp[kWarpsPerBlock][kPerLane * 32];
  __shared__ float dbeta_warp[kWarpsPerBlock][kPerLane * 32];
  __shared__ float residual_warp[kWarpsPerBlock][kPerLane * 32];
  const int warp = int(threadIdx.x / 32), lane = int(threadIdx.x % 32);
#pragma unroll
  for (int i = 0; i < kPerLane; ++i) dgamma_warp[warp][i * 32 + lane] = dbeta_warp[warp][i * 32 + lane] =
      residual_warp[warp][i * 32 + lane] = 0.0f;
  const int64_t first = int64_t(blockIdx.x) * rows_per_block;
  const int64_t last = first + rows_per_block < a.rows ? first + rows_per_block : a.rows;
  const float inv_width = 1.0f / float(a.width);
  for (int64_t row = first + warp; row < last; row += kWarpsPerBlock) {
    // every load of the row first: they are in flight together
    float u[kPerLane], g[kPerLane], r[kPerLane];
    load_lane<kPerLane, kContiguous>(static_cast<const X*>(a.x) + row * a.width, a.width, lane, u);
    load_lane<kPerLane, kContiguous>(dy + row * a.width, a.width, lane, g);
    if (residual != nullptr) load_lane<kPerLane, kContiguous>(residual + row * a.width, a.width, lane, r);
    const float mean = mean_in[row], rstd = rstd_in[row];
    float sum_g = 0.0f, sum_gu = 0.0f;
#pragma unroll
    for (int i = 0; i < kPerLane; ++i) {
      // past the width u and g are 0 and contribute nothing
      const int c = feature_of<kPerLane, kContiguous>(lane, i);
      const float gamma = c < a.width ? a.gamma[c] : 0.0f, beta = c < a.width ? a.beta[c] : 0.0f;
      u[i] = c < a.width ? (u[i] - mean) * rstd : 0.0f;
      const float da = g[i] * activate_slope<Act>(u[i] * gamma + beta);
      dgamma_warp[warp][i * 32 + lane] += da * u[i];
      dbeta_warp[warp][i * 32 + lane] += da;
      if (residual != nullptr) residual_warp[warp][i * 32 + lane] += r[i];
      g[i] = da * gamma;
      sum_g += g[i];
      sum_gu += g[i] * u[i];
    }
    sum_g = warp_sum(sum_g) * inv_width;
    sum_gu = warp_sum(sum_gu) * inv_width;
    float out[kPerLane];
#pragma unroll
    for (int i = 0; i < kPerLane; ++i)
      out[i] = rstd * (g[i] - sum_g - u[i] * sum_gu) + (residual != nullptr ? r[i] : 0.0f);
    store_lane<kPerLane, kContiguous>(dx + row * a.width, a.width, lane, out);
  }
  __syncthreads();
  for (int c = int(threadIdx.x); c < a.width; c += kNormActThreads) {
    const int slot = slot_of<kPerLane, kContiguous>(c);
    float sg = 0.0f, sb = 0.0f, sr = 0.0f;
    for (int w = 0; w < kWarpsPerBlock; ++w) {  // in warp order: the same sum every run
      sg += dgamma_warp[w][slot];
      sb += dbeta_warp[w][slot];
      sr += residual_warp[w][slot];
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

// Whether every pointer is aligned to a lane's share of a contiguous row.
template <int kPerLane, class T>
bool lane_aligned(std::initializer_list<const void*> pointers) {
  for (const void* p : pointers)
    if (p != nullptr && reinterpret_cast<uintptr_t>(p) % lane_alignment<kPerLane, T>() != 0) return false;
  return true;
}

// f(contiguous layout?) for a row of width = 32 kPerLane whose x-typed and
// y-typed pointers (and the float32 gamma and beta) are aligned for it;
// the strided layout otherwise (at kPerLane = 1 the two are one).
template <int kPerLane, class X, class Y, class F>
void with_layout(const NormActArgs& a, std::initializer_list<const void*> x_pointers,
                 std::initializer_list<const void*> y_pointers, F&& f) {
  if constexpr (kPerLane > 1) {
    if (a.width == 32 * kPerLane && lane_aligned<kPerLane, X>(x_pointers) && lane_aligned<kPerLane, Y>(y_pointers) &&
        lane_aligned<kPerLane, float>({a.gamma, a.beta}))
      return f(std::true_type{});
  }
  f(std::false_type{});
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
    constexpr int kPerLane = decltype(per_lane)::value;
    with_layout<kPerLane, X, Y>(a, {a.x, shifted}, {y, shift}, [&](auto contiguous) {
      launch_kernel("norm_act_forward_kernel",
                    norm_act_forward_kernel<kPerLane, decltype(contiguous)::value, decltype(act)::value, X, Y>,
                    dim3(unsigned((a.rows + kForwardRowsPerBlock - 1) / kForwardRowsPerBlock)), dim3(kNormActThreads),
                    0, stream,
                    a, static_cast<Y*>(y), mean, rstd, static_cast<const Y*>(shift), static_cast<X*>(shifted));
    });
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
    constexpr int kPerLane = decltype(per_lane)::value;
    with_layout<kPerLane, X, Y>(a, {a.x, residual, dx}, {dy}, [&](auto contiguous) {
      launch_kernel("norm_act_backward_kernel",
                    norm_act_backward_kernel<kPerLane, decltype(contiguous)::value, decltype(act)::value, X, Y>,
                    dim3(unsigned(norm_act_backward_blocks(a.rows))), dim3(kNormActThreads), 0, stream, a,
                    static_cast<const Y*>(dy), mean, rstd, static_cast<const X*>(residual), static_cast<X*>(dx),
                    dgamma_partial, dbeta_partial, residual_partial, rows_per_backward_block(a.rows));
    });
  });
}

}  // namespace hexnav
