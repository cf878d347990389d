#pragma once
// The fused LayerNorm + activation of the MLP blocks (issue 31): on CUDA in
// float32 one kernel forward and one backward (kernels/norm_act.cu) where
// LibTorch runs a LayerNorm, an activation and their two backward passes,
// and a residual layer x + Linear(act(LN(x))) that keeps only x for its
// backward pass where the layer is large (the normed activations are
// recomputed there: a third of the memory; small ones are kept, sparing a
// launch). Elsewhere (the CPU, other types, wider rows) the same
// functions in LibTorch ops, which are also the twins the tests check the
// kernels against.
#include <torch/types.h>

#include "learn/model_config.h"

namespace hexnav::learn {

// What follows the norm.
enum class AfterNorm { identity, silu, relu };

AfterNorm after_norm(Activation act);

// Whether norm_act and residual_norm_act_linear take the fused kernels for x
// (CUDA, float32, last dimension at most 256, a build with the learner's
// CUDA kernels).
bool norm_act_fused(const torch::Tensor& x);

// act(LayerNorm(x) * weight + bias) over the last dimension W of x [..., W];
// weight, bias [W]. Differentiable in all three.
torch::Tensor norm_act(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias, double eps,
                       AfterNorm act);
torch::Tensor norm_act_reference(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias,
                                 double eps, AfterNorm act);

// x + linear(act(LayerNorm(x))): the pre-LN residual layer of learn/mlp.h,
// x [..., W], norm_weight and norm_bias [W], linear_weight [W, W],
// linear_bias [W]. Differentiable in all five.
torch::Tensor residual_norm_act_linear(const torch::Tensor& x, const torch::Tensor& norm_weight,
                                       const torch::Tensor& norm_bias, double eps, AfterNorm act,
                                       const torch::Tensor& linear_weight, const torch::Tensor& linear_bias);
torch::Tensor residual_norm_act_linear_reference(const torch::Tensor& x, const torch::Tensor& norm_weight,
                                                 const torch::Tensor& norm_bias, double eps, AfterNorm act,
                                                 const torch::Tensor& linear_weight, const torch::Tensor& linear_bias);

}  // namespace hexnav::learn
