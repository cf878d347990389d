#include "learn/mlp.h"

#include <torch/nn/functional/activation.h>
#include <torch/nn/functional/linear.h>

#include "learn/autocast.h"
#include "learn/norm_act.h"

namespace hexnav::learn {

torch::Tensor activate(const torch::Tensor& x, Activation act) {
  return act == Activation::silu ? torch::silu(x) : torch::relu(x);
}

torch::Tensor linear(const torch::nn::Linear& layer, const torch::Tensor& x) {
  const torch::Tensor &w = product_parameter(layer->weight), &b = product_parameter(layer->bias);
  // On the CPU nn::Linear's own maths (a batched input: matmul, then the
  // bias added), whose roundings the learning test's fixed trajectory pins
  // (test_learn_learns.cpp); on CUDA at::linear, the bias in the product.
  if (!x.is_cuda()) return torch::nn::functional::linear(x, w, b);
  return torch::linear(x, w, b);
}

ResidualLayerImpl::ResidualLayerImpl(int64_t width, Activation act) : m_act(act) {
  m_norm = register_module("norm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({width})));
  m_linear = register_module("linear", torch::nn::Linear(width, width));
}

// norm_act and residual_norm_act_linear take the fused kernels where they
// can, else the modules' own LibTorch ops (the same numbers on the CPU).
torch::Tensor apply_layer_norm(torch::nn::LayerNorm& norm, const torch::Tensor& x) {
  return norm_act(x, norm->weight, norm->bias, norm->options.eps(), AfterNorm::identity);
}

torch::Tensor ResidualLayerImpl::forward(const torch::Tensor& x) {
  return residual_norm_act_linear(x, m_norm->weight, m_norm->bias, m_norm->options.eps(), after_norm(m_act),
                                  product_parameter(m_linear->weight), product_parameter(m_linear->bias));
}

MlpImpl::MlpImpl(int64_t in, int64_t width, int64_t layers, Activation act) : m_width(width) {
  TORCH_CHECK(layers >= 1, "Mlp: layers = ", layers, " must be at least 1");
  m_input = register_module("input", torch::nn::Linear(in, width));
  m_residual = register_module("residual", torch::nn::ModuleList());
  for (int64_t i = 1; i < layers; ++i) m_residual->push_back(ResidualLayer(width, act));
  m_final_norm = register_module("final_norm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({width})));
}

torch::Tensor MlpImpl::forward(const torch::Tensor& x) {
  torch::Tensor y = linear(m_input, x);
  for (const auto& layer : *m_residual) y = layer->as<ResidualLayer>()->forward(y);
  return apply_layer_norm(m_final_norm, y);
}

ProjectedMlpImpl::ProjectedMlpImpl(int64_t in, int64_t width, int64_t layers, int64_t out, Activation act) {
  m_mlp = register_module("mlp", Mlp(in, width, layers, act));
  m_projection = register_module("projection", torch::nn::Linear(width, out));
}

torch::Tensor ProjectedMlpImpl::forward(const torch::Tensor& x) { return linear(m_projection, m_mlp(x)); }

}  // namespace hexnav::learn
