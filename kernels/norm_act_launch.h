#pragma once
// Launchers of the fused LayerNorm + activation of the learner's MLP blocks
// (issue 31; runtime/learn/norm_act.h wraps them as differentiable LibTorch
// ops). A warp per row, the row in registers: one read and one write of the
// activations where LibTorch's LayerNorm and activation make two each, and a
// backward that needs only the input and the per-row statistics.
// CUDA-free header.
#include <cuda_runtime_api.h>

#include <cstdint>

namespace hexnav {

// The activation after the norm.
enum class NormActivation : int32_t { identity = 0, silu = 1, relu = 2 };

// How a tensor of the op stores its values; the maths is float32 either way.
enum class NormActStorage : int32_t { f32 = 0, bf16 = 1 };

// Widths the kernels hold in registers: up to 32 x 8 features a row.
constexpr int32_t kNormActMaxWidth = 256;

// x (and a residual gradient and dx) are stored as x_storage; y and dy as
// y_storage: float32 and float32, float32 and bfloat16 (a float32 residual
// stream feeding a bfloat16 product), or bfloat16 and bfloat16.
struct NormActArgs {
  const void* x = nullptr;       // [rows, width] device, row-major
  const float* gamma = nullptr;  // [width] the norm's weight
  const float* beta = nullptr;   // [width] the norm's bias
  int64_t rows = 0;
  int32_t width = 0;             // 1 .. kNormActMaxWidth
  float eps = 1e-5f;
  NormActivation act = NormActivation::identity;
  NormActStorage x_storage = NormActStorage::f32;
  NormActStorage y_storage = NormActStorage::f32;
};

// y = act(gamma * (x - mean) * rstd + beta) [rows, width], with each row's
// mean and rstd = 1 / sqrt(var + eps) [rows] (the biased variance, as
// LayerNorm's). Where `shifted` is not null, also shifted = x + shift
// [rows, width] (x's storage; shift [width] in y's, which must then be x's):
// a residual layer's stream plus its linear bias, read in one pass with x,
// for the product to add its output to.
void launch_norm_act_forward(const NormActArgs& a, void* y, float* mean, float* rstd, const void* shift,
                             void* shifted, cudaStream_t stream);

// Blocks of the backward pass for `rows` rows: the rows of
// dgamma_partial and dbeta_partial, whose column sums (taken by the caller in
// a fixed order: no atomics) are the parameters' gradients.
int32_t norm_act_backward_blocks(int64_t rows);

// From dy [rows, width] (the gradient of y) and the forward's mean and rstd:
// dx [rows, width] (plus `residual` [rows, width] where it is not null: a
// residual branch's gradient, added in the same pass), and each block's
// partial sums of dgamma and dbeta [norm_act_backward_blocks(rows), width],
// and of the residual's columns where residual_partial is not null (the
// gradient of the bias of the linear layer whose output the residual is).
void launch_norm_act_backward(const NormActArgs& a, const void* dy, const float* mean, const float* rstd,
                              const void* residual, void* dx, float* dgamma_partial, float* dbeta_partial,
                              float* residual_partial, cudaStream_t stream);

}  // namespace hexnav
