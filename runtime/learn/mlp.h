#pragma once
// The MLP of DESIGN section 5: "an MLP of L layers at width W" is
// Linear(in -> W), then L - 1 pre-LayerNorm residual layers
// x + Linear(act(LN(x))) at width W, then a final LayerNorm.
#include <torch/nn/module.h>
#include <torch/nn/modules/container/modulelist.h>
#include <torch/nn/modules/linear.h>
#include <torch/nn/modules/normalization.h>
#include <torch/nn/pimpl.h>

#include "learn/model_config.h"

namespace hexnav::learn {

// act(x), elementwise: SiLU or ReLU.
torch::Tensor activate(const torch::Tensor& x, Activation act);

// layer(x), reading the bfloat16 copies of its weight and bias where the
// pass's Bf16Autocast made them (learn/autocast.h).
torch::Tensor linear(const torch::nn::Linear& layer, const torch::Tensor& x);

// norm(x): on CUDA in float32 the fused kernel of learn/norm_act.h (the same
// function, one pass each way), elsewhere the module itself.
torch::Tensor apply_layer_norm(torch::nn::LayerNorm& norm, const torch::Tensor& x);

// One pre-LN residual layer: x + Linear(act(LN(x))), width preserved (on
// CUDA in float32 learn/norm_act.h's fused layer, which keeps only x for the
// backward pass).
class ResidualLayerImpl : public torch::nn::Module {
 public:
  ResidualLayerImpl(int64_t width, Activation act);
  torch::Tensor forward(const torch::Tensor& x);  // [..., W] -> [..., W]

 private:
  Activation m_act;
  torch::nn::LayerNorm m_norm{nullptr};
  torch::nn::Linear m_linear{nullptr};
};
TORCH_MODULE(ResidualLayer);

// An MLP of `layers` layers at `width` on `in` features.
class MlpImpl : public torch::nn::Module {
 public:
  // in: input features; width: W; layers: L >= 1; act: the hidden activation.
  MlpImpl(int64_t in, int64_t width, int64_t layers, Activation act);
  torch::Tensor forward(const torch::Tensor& x);  // [..., in] -> [..., W]
  int64_t width() const { return m_width; }

 private:
  int64_t m_width;
  torch::nn::Linear m_input{nullptr};
  torch::nn::ModuleList m_residual{nullptr};  // L - 1 ResidualLayer
  torch::nn::LayerNorm m_final_norm{nullptr};
};
TORCH_MODULE(Mlp);

// An MLP followed by a plain Linear(width -> out) (Table 5's "256 -> 64"):
// the triangle and navigation encoders' projection to the token width.
class ProjectedMlpImpl : public torch::nn::Module {
 public:
  ProjectedMlpImpl(int64_t in, int64_t width, int64_t layers, int64_t out, Activation act);
  torch::Tensor forward(const torch::Tensor& x);  // [..., in] -> [..., out]

 private:
  Mlp m_mlp{nullptr};
  torch::nn::Linear m_projection{nullptr};
};
TORCH_MODULE(ProjectedMlp);

}  // namespace hexnav::learn
