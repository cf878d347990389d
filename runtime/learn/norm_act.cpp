#include "learn/norm_act.h"

#include <array>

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
  switch (act) {
    case AfterNorm::silu: return torch::silu(a);
    case AfterNorm::relu: return torch::relu(a);
    case AfterNorm::identity: break;
  }
  return a;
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

NormActArgs kernel_args(const torch::Tensor& x2, const torch::Tensor& weight, const torch::Tensor& bias, double eps,
                        AfterNorm act) {
  NormActArgs a;
  a.x = x2.data_ptr<float>();
  a.gamma = weight.data_ptr<float>();
  a.beta = bias.data_ptr<float>();
  a.rows = x2.size(0);
  a.width = int32_t(x2.size(1));
  a.eps = float(eps);
  a.act = kernel_activation(act);
  return a;
}
#endif

struct Normed {
  torch::Tensor y, mean, rstd;
};

// The fused forward kernel over x2 [R, W] (contiguous, CUDA float32).
Normed fused_forward(const torch::Tensor& x2, const torch::Tensor& weight, const torch::Tensor& bias, double eps,
                     AfterNorm act) {
  Normed n{torch::empty_like(x2), torch::empty({x2.size(0)}, x2.options()), torch::empty({x2.size(0)}, x2.options())};
#if defined(HEXNAV_LEARN_CUDA_KERNELS)
  const c10::cuda::CUDAGuard guard(x2.device());
  launch_norm_act_forward(kernel_args(x2, weight, bias, eps, act), n.y.data_ptr<float>(), n.mean.data_ptr<float>(),
                          n.rstd.data_ptr<float>(), c10::cuda::getCurrentCUDAStream().stream());
#else
  (void)weight, (void)bias, (void)eps, (void)act;
  TORCH_CHECK(false, "norm_act: this build has no CUDA kernels for the learner");
#endif
  return n;
}

// dx [R, W] (plus residual where defined), dweight and dbias [W].
std::array<torch::Tensor, 3> fused_backward(const torch::Tensor& dy, const torch::Tensor& x2,
                                            const torch::Tensor& weight, const torch::Tensor& bias, double eps,
                                            AfterNorm act, const torch::Tensor& mean, const torch::Tensor& rstd,
                                            const torch::Tensor& residual) {
  torch::Tensor dx = torch::empty_like(x2);
#if defined(HEXNAV_LEARN_CUDA_KERNELS)
  const c10::cuda::CUDAGuard guard(x2.device());
  const int64_t blocks = norm_act_backward_blocks(x2.size(0));
  torch::Tensor dweight = torch::empty({blocks, x2.size(1)}, x2.options());
  torch::Tensor dbias = torch::empty({blocks, x2.size(1)}, x2.options());
  launch_norm_act_backward(kernel_args(x2, weight, bias, eps, act), dy.data_ptr<float>(), mean.data_ptr<float>(),
                           rstd.data_ptr<float>(), residual.defined() ? residual.data_ptr<float>() : nullptr,
                           dx.data_ptr<float>(), dweight.data_ptr<float>(), dbias.data_ptr<float>(),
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
    Normed n = fused_forward(x2, w, b, eps, AfterNorm(act));
    ctx->save_for_backward({x2, w, b, n.mean, n.rstd});
    ctx->saved_data["eps"] = eps;
    ctx->saved_data["act"] = act;
    return n.y.view(x.sizes());
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad_outputs) {
    const variable_list s = ctx->get_saved_variables();
    const torch::Tensor dy = rows_of(grad_outputs[0]);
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
    Normed n = fused_forward(x2, nw, nb, eps, AfterNorm(act));
    torch::Tensor y = torch::addmm(linear_bias, n.y, linear_weight.t());  // the bias in the product's epilogue
    y.add_(x2);
    // the normed activations are not kept: the backward pass recomputes them
    ctx->save_for_backward({x2, nw, nb, linear_weight, n.mean, n.rstd});
    ctx->saved_data["eps"] = eps;
    ctx->saved_data["act"] = act;
    return y.view(x.sizes());
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad_outputs) {
    const variable_list s = ctx->get_saved_variables();
    const torch::Tensor &x2 = s[0], &nw = s[1], &nb = s[2], &linear_weight = s[3], &mean = s[4], &rstd = s[5];
    const double eps = ctx->saved_data["eps"].toDouble();
    const AfterNorm act = AfterNorm(ctx->saved_data["act"].toInt());
    const torch::Tensor dy = rows_of(grad_outputs[0]);
    const torch::Tensor h = fused_forward(x2, nw, nb, eps, act).y;  // the same values as the forward pass's
    const torch::Tensor dlinear_weight = dy.t().mm(h), dlinear_bias = dy.sum(0), dh = dy.mm(linear_weight);
    auto [dx, dnw, dnb] = fused_backward(dh, x2, nw, nb, eps, act, mean, rstd, dy);  // dx includes the residual's dy
    return {dx.view(grad_outputs[0].sizes()), dnw, dnb, dlinear_weight, dlinear_bias, torch::Tensor(), torch::Tensor()};
  }
};

}  // namespace

AfterNorm after_norm(Activation act) { return act == Activation::silu ? AfterNorm::silu : AfterNorm::relu; }

bool norm_act_fused(const torch::Tensor& x) {
#if defined(HEXNAV_LEARN_CUDA_KERNELS)
  return x.is_cuda() && x.scalar_type() == torch::kFloat32 && x.dim() >= 1 && x.size(-1) >= 1 &&
         x.size(-1) <= kNormActMaxWidth;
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
  if (!norm_act_fused(x) || weight.scalar_type() != x.scalar_type())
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
  if (!norm_act_fused(x) || norm_weight.scalar_type() != x.scalar_type() ||
      linear_weight.scalar_type() != x.scalar_type())
    return residual_norm_act_linear_reference(x, norm_weight, norm_bias, eps, act, linear_weight, linear_bias);
  return ResidualNormActLinearFunction::apply(x, norm_weight, norm_bias, linear_weight, linear_bias, eps,
                                              int64_t(act));
}

}  // namespace hexnav::learn
