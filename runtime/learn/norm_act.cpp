#include "learn/norm_act.h"

#include <array>

#include "learn/autocast.h"
#include "learn/mlp.h"

#include <torch/autograd.h>
#include <torch/torch.h>

#if defined(HEXNAV_LEARN_CUDA_KERNELS)
#include <c10/cuda/CUDAGuard.h>
#include <c10/cuda/CUDAStream.h>

#include "norm_act_launch.h"
#endif

namespace hexnav::learn {

namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

torch::Tensor after(const torch::Tensor& a, AfterNorm act) {
  if (act == AfterNorm::identity) return a;
  return activate(a, act == AfterNorm::silu ? Activation::silu : Activation::relu);
}

void check_norm(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias, const char* op) {
  TORCH_CHECK(x.dim() >= 1 && x.size(-1) >= 1, op, ": x ", x.sizes(), " has no features to normalise");
  const int64_t W = x.size(-1);
  TORCH_CHECK(weight.sizes() == c10::IntArrayRef({W}) && bias.sizes() == c10::IntArrayRef({W}), op,
              ": the norm's weight ", weight.sizes(), " and bias ", bias.sizes(), " must be [", W, "] for x ",
              x.sizes());
}

#if defined(HEXNAV_LEARN_CUDA_KERNELS)
NormActivation kernel_activation(AfterNorm act) {
  switch (act) {
    case AfterNorm::silu: return NormActivation::silu;
    case AfterNorm::relu: return NormActivation::relu;
    case AfterNorm::identity: break;
  }
  return NormActivation::identity;
}

NormActStorage kernel_storage(torch::ScalarType type) {
  return type == torch::kBFloat16 ? NormActStorage::bf16 : NormActStorage::f32;
}

NormActArgs kernel_args(const torch::Tensor& x2, const torch::Tensor& weight, const torch::Tensor& bias, double eps,
                        AfterNorm act, torch::ScalarType y_type) {
  NormActArgs a;
  a.x = x2.data_ptr();
  a.gamma = weight.data_ptr<float>();
  a.beta = bias.data_ptr<float>();
  a.rows = x2.size(0);
  a.width = int32_t(x2.size(1));
  a.eps = float(eps);
  a.act = kernel_activation(act);
  a.x_storage = kernel_storage(x2.scalar_type());
  a.y_storage = kernel_storage(y_type);
  return a;
}
#endif

// The type the fused ops write the normed activations in: bfloat16 under
// bf16 autocast (they feed its bfloat16 products), else x's.
torch::ScalarType normed_type(const torch::Tensor& x) {
  return bf16_autocast_active() ? torch::kBFloat16 : x.scalar_type();
}

struct Normed {
  torch::Tensor y, mean, rstd;
};

// The fused forward kernel over x2 [R, W] (contiguous, CUDA float32 or
// bfloat16), y in y_type; the statistics in float32.
Normed fused_forward(const torch::Tensor& x2, const torch::Tensor& weight, const torch::Tensor& bias, double eps,
                     AfterNorm act, torch::ScalarType y_type) {
  const auto stats = x2.options().dtype(torch::kFloat32);
  Normed n{torch::empty_like(x2, x2.options().dtype(y_type)), torch::empty({x2.size(0)}, stats),
           torch::empty({x2.size(0)}, stats)};
#if defined(HEXNAV_LEARN_CUDA_KERNELS)
  const c10::cuda::CUDAGuard guard(x2.device());
  launch_norm_act_forward(kernel_args(x2, weight, bias, eps, act, y_type), n.y.data_ptr(), n.mean.data_ptr<float>(),
                          n.rstd.data_ptr<float>(), c10::cuda::getCurrentCUDAStream().stream());
#else
  (void)weight, (void)bias, (void)eps, (void)act;
  TORCH_CHECK(false, "norm_act: this build has no CUDA kernels for the learner");
#endif
  return n;
}

// dx [R, W] in x2's type (plus residual, of that type, where defined),
// dweight and dbias [W] in float32; dy in the forward's y type.
std::array<torch::Tensor, 3> fused_backward(const torch::Tensor& dy, const torch::Tensor& x2,
                                            const torch::Tensor& weight, const torch::Tensor& bias, double eps,
                                            AfterNorm act, const torch::Tensor& mean, const torch::Tensor& rstd,
                                            const torch::Tensor& residual) {
  torch::Tensor dx = torch::empty_like(x2);
#if defined(HEXNAV_LEARN_CUDA_KERNELS)
  TORCH_CHECK(dy.is_contiguous() && (!residual.defined() || (residual.is_contiguous() &&
                                                              residual.scalar_type() == x2.scalar_type())),
              "norm_act: the backward pass's gradients must be contiguous, the residual's of x's type");
  const c10::cuda::CUDAGuard guard(x2.device());
  const int64_t blocks = norm_act_backward_blocks(x2.size(0));
  const auto partials = x2.options().dtype(torch::kFloat32);
  torch::Tensor dweight = torch::empty({blocks, x2.size(1)}, partials);
  torch::Tensor dbias = torch::empty({blocks, x2.size(1)}, partials);
  launch_norm_act_backward(kernel_args(x2, weight, bias, eps, act, dy.scalar_type()), dy.data_ptr(),
                           mean.data_ptr<float>(), rstd.data_ptr<float>(),
                           residual.defined() ? residual.data_ptr() : nullptr, dx.data_ptr(),
                           dweight.data_ptr<float>(), dbias.data_ptr<float>(),
                           c10::cuda::getCurrentCUDAStream().stream());
  return {dx, dweight.sum(0), dbias.sum(0)};  // the blocks' partial sums, in a fixed order
#else
  (void)dy, (void)weight, (void)bias, (void)eps, (void)act, (void)mean, (void)rstd, (void)residual;
  TORCH_CHECK(false, "norm_act: this build has no CUDA kernels for the learner");
  return {dx, dx, dx};
#endif
}

torch::Tensor rows_of(const torch::Tensor& x) { return x.reshape({-1, x.size(-1)}).contiguous(); }

class NormActFunction : public torch::autograd::Function<NormActFunction> {
 public:
  static torch::Tensor forward(AutogradContext* ctx, const torch::Tensor& x, const torch::Tensor& weight,
                               const torch::Tensor& bias, double eps, int64_t act) {
    const torch::Tensor x2 = rows_of(x), w = weight.contiguous(), b = bias.contiguous();
    const torch::ScalarType y_type = normed_type(x2);
    Normed n = fused_forward(x2, w, b, eps, AfterNorm(act), y_type);
    ctx->save_for_backward({x2, w, b, n.mean, n.rstd});
    ctx->saved_data["eps"] = eps;
    ctx->saved_data["act"] = act;
    ctx->saved_data["y_type"] = int64_t(y_type);
    return n.y.view(x.sizes());
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad_outputs) {
    const variable_list s = ctx->get_saved_variables();
    const auto y_type = torch::ScalarType(ctx->saved_data["y_type"].toInt());
    const torch::Tensor dy = rows_of(grad_outputs[0].to(y_type));
    auto [dx, dweight, dbias] = fused_backward(dy, s[0], s[1], s[2], ctx->saved_data["eps"].toDouble(),
                                               AfterNorm(ctx->saved_data["act"].toInt()), s[3], s[4], {});
    return {dx.view(grad_outputs[0].sizes()), dweight, dbias, torch::Tensor(), torch::Tensor()};
  }
};

class ResidualNormActLinearFunction : public torch::autograd::Function<ResidualNormActLinearFunction> {
 public:
  static torch::Tensor forward(AutogradContext* ctx, const torch::Tensor& x, const torch::Tensor& norm_weight,
                               const torch::Tensor& norm_bias, const torch::Tensor& linear_weight,
                               const torch::Tensor& linear_bias, double eps, int64_t act) {
    const torch::Tensor x2 = rows_of(x), nw = norm_weight.contiguous(), nb = norm_bias.contiguous();
    const torch::ScalarType y_type = normed_type(x2);  // the product's type
    Normed n = fused_forward(x2, nw, nb, eps, AfterNorm(act), y_type);
    // the bias in the product's epilogue; a float32 residual stream stays float32
    torch::Tensor y = torch::addmm(linear_bias.to(y_type), n.y, linear_weight.to(y_type).t());
    if (y_type == x2.scalar_type()) y.add_(x2);
    else y = x2 + y;
    // the normed activations are not kept: the backward pass recomputes them
    ctx->save_for_backward({x2, nw, nb, linear_weight, n.mean, n.rstd});
    ctx->saved_data["eps"] = eps;
    ctx->saved_data["act"] = act;
    ctx->saved_data["y_type"] = int64_t(y_type);
    return y.view(x.sizes());
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad_outputs) {
    const variable_list s = ctx->get_saved_variables();
    const torch::Tensor &x2 = s[0], &nw = s[1], &nb = s[2], &linear_weight = s[3], &mean = s[4], &rstd = s[5];
    const double eps = ctx->saved_data["eps"].toDouble();
    const AfterNorm act = AfterNorm(ctx->saved_data["act"].toInt());
    const auto y_type = torch::ScalarType(ctx->saved_data["y_type"].toInt());
    const torch::Tensor dy = rows_of(grad_outputs[0].to(x2.scalar_type()));        // the residual stream's type
    const torch::Tensor h = fused_forward(x2, nw, nb, eps, act, y_type).y;  // the same values as the forward pass's
    const torch::Tensor dy_product = dy.to(y_type);
    const torch::Tensor dlinear_weight = dy_product.t().mm(h).to(linear_weight.scalar_type());
    const torch::Tensor dlinear_bias = dy.sum(0, /*keepdim=*/false, linear_weight.scalar_type());
    const torch::Tensor dh = dy_product.mm(linear_weight.to(y_type));
    auto [dx, dnw, dnb] = fused_backward(dh, x2, nw, nb, eps, act, mean, rstd, dy);  // dx includes the residual's dy
    return {dx.view(grad_outputs[0].sizes()), dnw, dnb, dlinear_weight, dlinear_bias, torch::Tensor(), torch::Tensor()};
  }
};

}  // namespace

AfterNorm after_norm(Activation act) { return act == Activation::silu ? AfterNorm::silu : AfterNorm::relu; }

bool norm_act_fused(const torch::Tensor& x) {
#if defined(HEXNAV_LEARN_CUDA_KERNELS)
  return x.is_cuda() && (x.scalar_type() == torch::kFloat32 || x.scalar_type() == torch::kBFloat16) &&
         x.dim() >= 1 && x.size(-1) >= 1 && x.size(-1) <= kNormActMaxWidth;
#else
  (void)x;
  return false;
#endif
}

torch::Tensor norm_act_reference(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias,
                                 double eps, AfterNorm act) {
  check_norm(x, weight, bias, "norm_act");
  return after(torch::layer_norm(x, {x.size(-1)}, weight, bias, eps), act);
}

torch::Tensor norm_act(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias, double eps,
                       AfterNorm act) {
  check_norm(x, weight, bias, "norm_act");
  if (!norm_act_fused(x) || weight.scalar_type() != torch::kFloat32 || bias.scalar_type() != torch::kFloat32)
    return norm_act_reference(x, weight, bias, eps, act);
  return NormActFunction::apply(x, weight, bias, eps, int64_t(act));
}

torch::Tensor residual_norm_act_linear_reference(const torch::Tensor& x, const torch::Tensor& norm_weight,
                                                 const torch::Tensor& norm_bias, double eps, AfterNorm act,
                                                 const torch::Tensor& linear_weight, const torch::Tensor& linear_bias) {
  return x + torch::linear(norm_act_reference(x, norm_weight, norm_bias, eps, act), linear_weight, linear_bias);
}

torch::Tensor residual_norm_act_linear(const torch::Tensor& x, const torch::Tensor& norm_weight,
                                       const torch::Tensor& norm_bias, double eps, AfterNorm act,
                                       const torch::Tensor& linear_weight, const torch::Tensor& linear_bias) {
  check_norm(x, norm_weight, norm_bias, "residual_norm_act_linear");
  const int64_t W = x.size(-1);
  TORCH_CHECK(linear_weight.sizes() == c10::IntArrayRef({W, W}) && linear_bias.sizes() == c10::IntArrayRef({W}),
              "residual_norm_act_linear: the linear layer's weight ", linear_weight.sizes(), " and bias ",
              linear_bias.sizes(), " must be [", W, ", ", W, "] and [", W, "]");
  if (!norm_act_fused(x) || norm_weight.scalar_type() != torch::kFloat32 ||
      norm_bias.scalar_type() != torch::kFloat32 || linear_weight.scalar_type() != torch::kFloat32)
    return residual_norm_act_linear_reference(x, norm_weight, norm_bias, eps, act, linear_weight, linear_bias);
  return ResidualNormActLinearFunction::apply(x, norm_weight, norm_bias, linear_weight, linear_bias, eps,
                                              int64_t(act));
}

}  // namespace hexnav::learn
