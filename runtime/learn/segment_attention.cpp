#include "learn/segment_attention.h"

#include <limits>
#include <vector>

#include <ATen/Parallel.h>
#include <torch/autograd.h>
#include <torch/torch.h>

#include "core/segment_attention.h"

#if defined(HEXNAV_LEARN_CUDA_KERNELS)
#include <c10/cuda/CUDAGuard.h>
#include <c10/cuda/CUDAStream.h>

#include "segment_attention_launch.h"
#endif

namespace hexnav::learn {

namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

// The dimensions of one call, checked once.
struct Dims {
  int64_t L, H, D, T, C;
};

Dims check_inputs(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                  const torch::Tensor& offsets) {
  TORCH_CHECK(q.dim() == 3 && k.dim() == 3 && v.dim() == 3, "segment_attention: q ", q.sizes(), ", k ", k.sizes(),
              ", v ", v.sizes(), " must be [L, H, D], [T, H, D], [T, H, D]");
  TORCH_CHECK(k.sizes() == v.sizes() && k.size(1) == q.size(1) && k.size(2) == q.size(2), "segment_attention: q ",
              q.sizes(), ", k ", k.sizes(), " and v ", v.sizes(), " disagree on heads or head width");
  // the fused CUDA kernels' bfloat16 storage: float32 q, bfloat16 k and v
  const bool cuda_bf16 = q.is_cuda() && q.scalar_type() == torch::kFloat32 &&
                         k.scalar_type() == torch::kBFloat16 && v.scalar_type() == torch::kBFloat16;
  for (const torch::Tensor* t : {&q, &k, &v})
    TORCH_CHECK(cuda_bf16 || (t->is_floating_point() && t->scalar_type() == q.scalar_type()), "segment_attention: ",
                "q, k and v must be of one floating type (float32 for the fused kernels, or on CUDA float32 q with ",
                "bfloat16 k and v), got ", q.scalar_type(), ", ", k.scalar_type(), " and ", v.scalar_type());
  TORCH_CHECK(offsets.dim() == 1 && offsets.size(0) >= 1 && offsets.scalar_type() == torch::kInt64,
              "segment_attention: offsets must be [C + 1] int64, got ", offsets.sizes(), " of ",
              offsets.scalar_type());
  TORCH_CHECK(q.device() == k.device() && k.device() == v.device() && v.device() == offsets.device(),
              "segment_attention: q, k, v and offsets must be on one device");
  TORCH_CHECK((q.scalar_type() != torch::kFloat32 && !cuda_bf16) ||
                  segment_attention_head_width_supported(int32_t(q.size(2))),
              "segment_attention: head width ", q.size(2), " is not built (4, 8 or 16)");
  TORCH_CHECK(q.size(0) * q.size(1) <= 8192, "segment_attention: ", q.size(0), " queries x ", q.size(1),
              " heads is more rows than a block's shared memory holds (8192)");
  return {q.size(0), q.size(1), q.size(2), k.size(0), offsets.size(0) - 1};
}

template <int D>
void cpu_forward(const float* q, const float* k, const float* v, const int64_t* offsets, const Dims& d, float scale,
                 float* out, float* lse) {
  const int64_t rows = d.L * d.H;
  at::parallel_for(0, d.C, 64, [&](int64_t first, int64_t last) {
    for (int64_t c = first; c < last; ++c)
      for (int64_t r = 0; r < rows; ++r)
        lse[c * rows + r] = segment_attention_row<D>(q + r * D, k, v, offsets[c], offsets[c + 1], int32_t(r % d.H),
                                                     int32_t(d.H), scale, out + (c * rows + r) * D);
  });
}

template <int D>
void cpu_backward(const float* q, const float* k, const float* v, const int64_t* offsets, const Dims& d, float scale,
                  const float* out, const float* lse, const float* dout, float* dq_partial, float* dk, float* dv) {
  const int64_t rows = d.L * d.H;
  at::parallel_for(0, d.C, 64, [&](int64_t first, int64_t last) {
    std::vector<float> dsum(static_cast<size_t>(rows));
    for (int64_t c = first; c < last; ++c) {
      const int64_t begin = offsets[c], end = offsets[c + 1];
      const float* lse_c = lse + c * rows;
      const float* dout_c = dout + c * rows * D;
      for (int64_t r = 0; r < rows; ++r)
        dsum[size_t(r)] = segment_attention_dq_row<D>(q + r * D, k, v, begin, end, int32_t(r % d.H), int32_t(d.H),
                                                      scale, lse_c[r], dout_c + r * D, out + (c * rows + r) * D,
                                                      dq_partial + (c * rows + r) * D);
      for (int64_t t = begin; t < end; ++t)
        for (int64_t h = 0; h < d.H; ++h) {
          const int64_t at = (t * d.H + h) * D;
          segment_attention_dkv_token<D>(q, k + at, v + at, int32_t(h), int32_t(d.L), int32_t(d.H), scale, lse_c,
                                         dsum.data(), dout_c, dk + at, dv + at);
        }
    }
  });
}

#if defined(HEXNAV_LEARN_CUDA_KERNELS)
SegmentAttentionArgs cuda_args(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                               const torch::Tensor& offsets, const Dims& d, double scale) {
  TORCH_CHECK(d.C <= std::numeric_limits<int32_t>::max(), "segment_attention: ", d.C, " segments, at most 2^31 - 1");
  SegmentAttentionArgs a;
  a.q = q.data_ptr<float>();
  a.k = k.data_ptr();
  a.v = v.data_ptr();
  a.storage = k.scalar_type() == torch::kBFloat16 ? SegmentAttentionStorage::bf16 : SegmentAttentionStorage::f32;
  a.offsets = offsets.data_ptr<int64_t>();
  a.tokens = d.T;
  a.segments = int32_t(d.C);
  a.queries = int32_t(d.L);
  a.heads = int32_t(d.H);
  a.head_width = int32_t(d.D);
  a.scale = float(scale);
  return a;
}
#endif

// out and lse of the forward pass (inputs contiguous).
std::pair<torch::Tensor, torch::Tensor> forward_pass(const torch::Tensor& q, const torch::Tensor& k,
                                                     const torch::Tensor& v, const torch::Tensor& offsets,
                                                     const Dims& d, double scale) {
  torch::Tensor out = torch::empty({d.C, d.L, d.H, d.D}, k.options());  // in k's storage
  torch::Tensor lse = torch::empty({d.C, d.L, d.H}, q.options());
  if (q.is_cuda()) {
#if defined(HEXNAV_LEARN_CUDA_KERNELS)
    const c10::cuda::CUDAGuard guard(q.device());
    launch_segment_attention_forward(cuda_args(q, k, v, offsets, d, scale), out.data_ptr(), lse.data_ptr<float>(),
                                     c10::cuda::getCurrentCUDAStream().stream());
#else
    TORCH_CHECK(false, "segment_attention: this build has no CUDA kernels for the learner");
#endif
  } else {
    with_head_width(int32_t(d.D), [&](auto width) {  // check_inputs admitted the width
      cpu_forward<decltype(width)::value>(q.data_ptr<float>(), k.data_ptr<float>(), v.data_ptr<float>(),
                                          offsets.data_ptr<int64_t>(), d, float(scale), out.data_ptr<float>(),
                                          lse.data_ptr<float>());
    });
  }
  return {out, lse};
}

class SegmentAttentionFunction : public torch::autograd::Function<SegmentAttentionFunction> {
 public:
  static torch::Tensor forward(AutogradContext* ctx, const torch::Tensor& q, const torch::Tensor& k,
                               const torch::Tensor& v, const torch::Tensor& offsets, double scale) {
    const torch::Tensor qc = q.contiguous(), kc = k.contiguous(), vc = v.contiguous(), oc = offsets.contiguous();
    const Dims d = check_inputs(qc, kc, vc, oc);
    auto [out, lse] = forward_pass(qc, kc, vc, oc, d, scale);
    ctx->save_for_backward({qc, kc, vc, oc, out, lse});
    ctx->saved_data["scale"] = scale;
    return out;
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad_outputs) {
    const variable_list saved = ctx->get_saved_variables();
    const torch::Tensor &q = saved[0], &k = saved[1], &v = saved[2], &offsets = saved[3], &out = saved[4],
                        &lse = saved[5];
    const double scale = ctx->saved_data["scale"].toDouble();
    const torch::Tensor dout = grad_outputs[0].to(out.scalar_type()).contiguous();
    const Dims d = check_inputs(q, k, v, offsets);
    torch::Tensor dq_partial, dk, dv;
    if (q.is_cuda()) {
#if defined(HEXNAV_LEARN_CUDA_KERNELS)
      // a share of q's gradient per block; the kernel zeroes the rows of no segment
      dq_partial = torch::empty({segment_attention_backward_blocks(int32_t(d.C)), d.L, d.H, d.D}, q.options());
      dk = torch::empty_like(k);
      dv = torch::empty_like(v);
      const c10::cuda::CUDAGuard guard(q.device());
      launch_segment_attention_backward(cuda_args(q, k, v, offsets, d, scale), out.data_ptr(), lse.data_ptr<float>(),
                                        dout.data_ptr(), dq_partial.data_ptr<float>(), dk.data_ptr(), dv.data_ptr(),
                                        c10::cuda::getCurrentCUDAStream().stream());
#else
      TORCH_CHECK(false, "segment_attention: this build has no CUDA kernels for the learner");
#endif
    } else {
      // a share of q's gradient per segment
      dq_partial = torch::zeros({d.C, d.L, d.H, d.D}, q.options());
      dk = torch::zeros_like(k);
      dv = torch::zeros_like(v);
      with_head_width(int32_t(d.D), [&](auto width) {
        cpu_backward<decltype(width)::value>(q.data_ptr<float>(), k.data_ptr<float>(), v.data_ptr<float>(),
                                             offsets.data_ptr<int64_t>(), d, float(scale), out.data_ptr<float>(),
                                             lse.data_ptr<float>(), dout.data_ptr<float>(),
                                             dq_partial.data_ptr<float>(), dk.data_ptr<float>(), dv.data_ptr<float>());
      });
    }
    // the shares of q's gradient, summed in a fixed order
    return {dq_partial.sum(0), dk, dv, torch::Tensor(), torch::Tensor()};
  }
};

}  // namespace

torch::Tensor segment_attention(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                                const torch::Tensor& offsets, double scale) {
  // On CUDA bfloat16 projections (bf16 autocast) keep k, v and the output
  // in bfloat16 (q, a few hundred values, is widened): the kernels' maths is
  // float32 either way. Other precisions (the saliency maps' float64
  // gradients) take the twin's maths
  const bool bf16 = q.scalar_type() == torch::kBFloat16 || k.scalar_type() == torch::kBFloat16 ||
                    v.scalar_type() == torch::kBFloat16;
  if (bf16 && q.is_cuda())
    return SegmentAttentionFunction::apply(q.to(torch::kFloat32), k.to(torch::kBFloat16), v.to(torch::kBFloat16),
                                           offsets, scale);

  if (q.scalar_type() != torch::kFloat32 && q.scalar_type() == k.scalar_type() && k.scalar_type() == v.scalar_type())
    return segment_attention_reference(q, k, v, offsets, scale);
  return SegmentAttentionFunction::apply(q, k, v, offsets, scale);
}

torch::Tensor segment_attention_reference(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                                          const torch::Tensor& offsets, double scale) {
  const Dims d = check_inputs(q, k, v, offsets);
  // each segment's tokens gathered into [C, S] rows of the longest segment's
  // length S, the rest masked: linear in the tokens, unlike a [C, T] mask
  const torch::Tensor starts = offsets.narrow(0, 0, d.C), lengths = offsets.narrow(0, 1, d.C) - starts;   // [C]
  const int64_t S = d.C == 0 ? 0 : lengths.max().item<int64_t>();
  const torch::Tensor j = torch::arange(S, offsets.options()).unsqueeze(0);                              // [1, S]
  const torch::Tensor in_segment = j < lengths.unsqueeze(1);                                              // [C, S]
  const torch::Tensor token = torch::where(in_segment, starts.unsqueeze(1) + j, torch::zeros_like(j)).reshape({-1});
  auto gather = [&](const torch::Tensor& t) { return t.index_select(0, token).view({d.C, S, t.size(1), t.size(2)}); };
  const torch::Tensor ks = gather(k), vs = gather(v);                                                      // [C, S, H, D]
  torch::Tensor scores = torch::einsum("lhd,cshd->clhs", {q, ks}) * scale;                                // [C, L, H, S]
  const torch::Tensor valid = in_segment.view({d.C, 1, 1, S});
  scores = scores.masked_fill(valid.logical_not(), q.scalar_type() == torch::kFloat64
                                                       ? std::numeric_limits<double>::lowest()
                                                       : std::numeric_limits<float>::lowest());
  // an empty segment's row is uniform here; the product with the mask zeroes it
  const torch::Tensor weights = torch::softmax(scores, -1) * valid.to(scores.scalar_type());
  return torch::einsum("clhs,cshd->clhd", {weights, vs});                                                 // [C, L, H, D]
}

}  // namespace hexnav::learn
