#include "learn/norm_act.h"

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
  torch::Tensor shifted;  // x2 + shift, where a shift was given
};

// The fused forward kernel over x2 [R, W] (contiguous, CUDA float32 or
// bfloat16), y in y_type; the statistics in float32; where `shift` [W] (of
// x2's type, as y_type must then be) is defined, also x2 + shift.
Normed fused_forward(const torch::Tensor& x2, const torch::Tensor& weight, const torch::Tensor& bias, double eps,
                     AfterNorm act, torch::ScalarType y_type, const torch::Tensor& shift = {}) {
  const auto stats = x2.options().dtype(torch::kFloat32);
  Normed n{torch::empty_like(x2, x2.options().dtype(y_type)), torch::empty({x2.size(0)}, stats),
           torch::empty({x2.size(0)}, stats), shift.defined() ? torch::empty_like(x2) : torch::Tensor()};
#if defined(HEXNAV_LEARN_CUDA_KERNELS)
  const c10::cuda::CUDAGuard guard(x2.device());
  const torch::Tensor s = shift.defined() ? shift.contiguous() : shift;
  launch_norm_act_forward(kernel_args(x2, weight, bias, eps, act, y_type), n.y.data_ptr(), n.mean.data_ptr<float>(),
                          n.rstd.data_ptr<float>(), s.defined() ? s.data_ptr() : nullptr,
                          n.shifted.defined() ? n.shifted.data_ptr() : nullptr,
                          c10::cuda::getCurrentCUDAStream().stream());
#else
  (void)weight, (void)bias, (void)eps, (void)act, (void)shift;
  TORCH_CHECK(false, "norm_act: this build has no CUDA kernels for the learner");
#endif
  return n;
}

struct NormGradients {
  torch::Tensor dx;            // [R, W] in x2's type, the residual added where defined
  torch::Tensor dweight, dbias;  // [W] float32
  torch::Tensor residual_sum;  // [W] float32: the residual's column sums, where defined
};

// The fused backward kernel; dy in the forward's y type. The parameters'
// gradients (and the residual's sums) from the blocks' partial sums in one
// reduction, in a fixed order.
NormGradients fused_backward(const torch::Tensor& dy, const torch::Tensor& x2,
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
  // [dweight, dbias, residual sums] partials of each block
  torch::Tensor partials =
      torch::empty({residual.defined() ? 3 : 2, blocks, x2.size(1)}, x2.options().dtype(torch::kFloat32));
  launch_norm_act_backward(kernel_args(x2, weight, bias, eps, act, dy.scalar_type()), dy.data_ptr(),
                           mean.data_ptr<float>(), rstd.data_ptr<float>(),
                           residual.defined() ? residual.data_ptr() : nullptr, dx.data_ptr(),
                           partials[0].data_ptr<float>(), partials[1].data_ptr<float>(),
                           residual.defined() ? partials[2].data_ptr<float>() : nullptr,
                           c10::cuda::getCurrentCUDAStream().stream());
  const torch::Tensor sums = partials.sum(1);  // [2 or 3, W]
  return {dx, sums[0], sums[1], residual.defined() ? sums[2] : torch::Tensor()};
#else
  (void)dy, (void)weight, (void)bias, (void)eps, (void)act, (void)mean, (void)rstd, (void)residual;
  TORCH_CHECK(false, "norm_act: this build has no CUDA kernels for the learner");
  return {dx, dx, dx, dx};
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
    const NormGradients g = fused_backward(dy, s[0], s[1], s[2], ctx->saved_data["eps"].toDouble(),
                                           AfterNorm(ctx->saved_data["act"].toInt()), s[3], s[4], {});
    return {g.dx.view(grad_outputs[0].sizes()), g.dweight, g.dbias, torch::Tensor(), torch::Tensor()};
  }
};

// Normed activations of up to this many values are kept for the backward
// pass (a 64-row update's kernels are launch-bound: a recompute is one more
// on the critical path); larger ones are recomputed there (the token rows
// of a large batch: hundreds of MB a layer).
constexpr int64_t kKeepNormedUpTo = int64_t(1) << 20;

class ResidualNormActLinearFunction : public torch::autograd::Function<ResidualNormActLinearFunction> {
 public:
  static torch::Tensor forward(AutogradContext* ctx, const torch::Tensor& x, const torch::Tensor& norm_weight,
                               const torch::Tensor& norm_bias, const torch::Tensor& linear_weight,
                               const torch::Tensor& linear_bias, double eps, int64_t act) {
    const torch::Tensor x2 = rows_of(x), nw = norm_weight.contiguous(), nb = norm_bias.contiguous();
    const torch::ScalarType y_type = normed_type(x2);  // the product's type
    const bool same_type = y_type == x2.scalar_type();
    // x + b written by the norm kernel beside the normed activations, for the
    // product to add its output to (one launch fewer, the residual stream
    // read once); a float32 residual stream feeding a bfloat16 product stays
    // float32, the bias in the product's epilogue
    Normed n = fused_forward(x2, nw, nb, eps, AfterNorm(act), y_type,
                             same_type ? linear_bias.to(y_type) : torch::Tensor());
    torch::Tensor y;
    if (same_type) y = n.shifted.addmm_(n.y, linear_weight.to(y_type).t());
    else y = x2 + torch::addmm(linear_bias.to(y_type), n.y, linear_weight.to(y_type).t());
    // large normed activations are not kept: the backward pass recomputes them
    const torch::Tensor kept = n.y.numel() <= kKeepNormedUpTo ? n.y : torch::Tensor();
    ctx->save_for_backward({x2, nw, nb, linear_weight, n.mean, n.rstd, kept});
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
    // the forward pass's values, kept or recomputed
    const torch::Tensor h = s[6].defined() ? s[6] : fused_forward(x2, nw, nb, eps, act, y_type).y;
    const torch::Tensor dy_product = dy.to(y_type);
    const torch::Tensor dlinear_weight = dy_product.t().mm(h).to(linear_weight.scalar_type());
    const torch::Tensor dh = dy_product.mm(linear_weight.to(y_type));
    // dx includes the residual's dy; the linear bias's gradient is dy's column sums
    const NormGradients g = fused_backward(dh, x2, nw, nb, eps, act, mean, rstd, dy);
    return {g.dx.view(grad_outputs[0].sizes()), g.dweight, g.dbias, dlinear_weight,
            g.residual_sum.to(linear_weight.scalar_type()), torch::Tensor(), torch::Tensor()};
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
  // the linear layer's parameters in float32, or both bfloat16 (a Bf16Autocast's copies)
  const bool linear_types = linear_bias.scalar_type() == linear_weight.scalar_type() &&
                            (linear_weight.scalar_type() == torch::kFloat32 ||
                             (linear_weight.scalar_type() == torch::kBFloat16 && bf16_autocast_active()));
  if (!norm_act_fused(x) || norm_weight.scalar_type() != torch::kFloat32 ||
      norm_bias.scalar_type() != torch::kFloat32 || !linear_types)
    return residual_norm_act_linear_reference(x, norm_weight, norm_bias, eps, act, linear_weight, linear_bias);
  return ResidualNormActLinearFunction::apply(x, norm_weight, norm_bias, linear_weight, linear_bias, eps,
                                              int64_t(act));
}

}  // namespace hexnav::learn
