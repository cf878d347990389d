#include "learn/attention.h"

#include <cmath>
#include <limits>
#include <vector>

#include <c10/core/impl/LocalDispatchKeySet.h>
#include <torch/nn/init.h>

#include "learn/autocast.h"
#include "learn/mlp.h"
#include "learn/segment_attention.h"

namespace hexnav::learn {

namespace {

// The most negative finite value of a floating dtype: a masked score that
// softmax turns into exactly 0 beside any real score, and that keeps an
// all-masked row finite (it becomes uniform, then zeroed).
double lowest_finite(c10::ScalarType type) {
  switch (type) {
    case torch::kFloat64: return std::numeric_limits<double>::lowest();
    case torch::kFloat16: return -65504.0;
    case torch::kBFloat16: return -3.38e38;
    default: return std::numeric_limits<float>::lowest();
  }
}

// softmax(x) over `dim` in x's type: under bf16 autocast, whose softmax
// widens its input to float32, the scores stay bfloat16 (a cast each way
// fewer, and half the bytes; the reduction inside is float32 either way).
torch::Tensor softmax_in_type(const torch::Tensor& x, int64_t dim) {
  const c10::impl::ExcludeDispatchKeyGuard no_autocast(c10::DispatchKey::AutocastCUDA);
  return torch::softmax(x, dim);
}

// softmax(q k^T * scale) v over the valid keys, for every query row at once.
torch::Tensor attend(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                     const torch::Tensor& valid, double scale) {
  torch::Tensor scores = torch::matmul(q, k.transpose(-2, -1)) * scale;        // [B, H, L, S]
  scores = scores.masked_fill(valid.logical_not(), lowest_finite(scores.scalar_type()));
  // A row with no valid key is uniform here; the product with the mask
  // zeroes it (and its gradient) without a NaN. Rows with a valid key are
  // unchanged: their masked weights are already exactly 0.
  torch::Tensor weights = softmax_in_type(scores, -1) * valid.to(scores.scalar_type());  // [B, H, L, S]
  return torch::matmul(weights, v);                                            // [B, H, L, d_head]
}

// Query rows per CPU chunk. LibTorch's CPU bmm multiplies a batch of
// matrices in one fused loop only while each product has fewer than 400
// multiply-adds; past that it makes one BLAS call per matrix through
// select(), and the per-cell attention's thousands of (cell, head) products
// of 16 x 16 x 4 then cost most of an update. With r query rows, every
// product of the forward and backward pass (q k^T, w v and their gradients)
// has r * S * d_head multiply-adds. Each row's softmax is its own, so the
// chunks give the same result. 0 = one piece (the products are large enough
// for BLAS, or the device is not the CPU).
int64_t cpu_query_rows_per_chunk(const torch::Tensor& q, int64_t S) {
  constexpr int64_t kFusedBmmLimit = 400;  // ATen's bmm: fused below this many multiply-adds
  const int64_t per_row = S * q.size(3);
  if (!q.device().is_cpu() || per_row == 0 || per_row >= kFusedBmmLimit) return 0;
  return (kFusedBmmLimit - 1) / per_row;
}

}  // namespace

torch::Tensor masked_attention(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                               const torch::Tensor& key_valid) {
  TORCH_CHECK(q.dim() == 4 && k.dim() == 4 && v.dim() == 4, "masked_attention: q ", q.sizes(), ", k ", k.sizes(),
              ", v ", v.sizes(), " must be [B, H, L|S, d_head]");
  TORCH_CHECK(key_valid.dim() == 2 && key_valid.size(0) == k.size(0) && key_valid.size(1) == k.size(2),
              "masked_attention: key_valid ", key_valid.sizes(), " must be [B, S] for k ", k.sizes());
  TORCH_CHECK(key_valid.scalar_type() == torch::kBool, "masked_attention: key_valid must be bool (true = attend), got ",
              key_valid.scalar_type());
  const double scale = 1.0 / std::sqrt(double(q.size(3)));
  const torch::Tensor valid = key_valid.unsqueeze(1).unsqueeze(2);             // [B, 1, 1, S]
  const int64_t L = q.size(2), rows = cpu_query_rows_per_chunk(q, k.size(2));
  if (rows == 0 || rows >= L) return attend(q, k, v, valid, scale);
  std::vector<torch::Tensor> parts;
  for (int64_t l = 0; l < L; l += rows) parts.push_back(attend(q.narrow(2, l, std::min(rows, L - l)), k, v, valid, scale));
  return torch::cat(parts, 2);                                                 // [B, H, L, d_head]
}

MultiHeadAttentionImpl::MultiHeadAttentionImpl(int64_t width, int64_t heads) : m_heads(heads) {
  TORCH_CHECK(heads >= 1 && width % heads == 0, "MultiHeadAttention: heads = ", heads, " must divide width = ", width);
  m_q = register_module("q", torch::nn::Linear(width, width));
  m_k = register_module("k", torch::nn::Linear(width, width));
  m_v = register_module("v", torch::nn::Linear(width, width));
  m_out = register_module("out", torch::nn::Linear(width, width));
}

torch::Tensor MultiHeadAttentionImpl::forward(const torch::Tensor& x, const torch::Tensor& y,
                                              const torch::Tensor& key_valid) {
  const int64_t B = x.size(0), L = x.size(1), S = y.size(1), D = x.size(2), d_head = D / m_heads;
  auto split = [&](const torch::Tensor& t, int64_t n) {  // [B, n, D] -> [B, H, n, d_head]
    return t.view({B, n, m_heads, d_head}).transpose(1, 2);
  };
  torch::Tensor q = split(linear(m_q, x), L), k = split(linear(m_k, y), S), v = split(linear(m_v, y), S);
  torch::Tensor o = masked_attention(q, k, v, key_valid);       // [B, H, L, d_head]
  return linear(m_out, o.transpose(1, 2).reshape({B, L, D}));  // [B, L, D]
}

torch::Tensor MultiHeadAttentionImpl::forward_segments(const torch::Tensor& x, const torch::Tensor& y,
                                                       const torch::Tensor& offsets) {
  const int64_t L = x.size(0), T = y.size(0), D = x.size(1), d_head = D / m_heads, C = offsets.size(0) - 1;
  torch::Tensor q = linear(m_q, x).view({L, m_heads, d_head}), k = linear(m_k, y).view({T, m_heads, d_head}),
                v = linear(m_v, y).view({T, m_heads, d_head});
  torch::Tensor o = segment_attention(q, k, v, offsets, 1.0 / std::sqrt(double(d_head)));  // [C, L, H, d_head]
  return linear(m_out, o.reshape({C, L, D}));                                               // [C, L, D]
}

bool MultiHeadAttentionImpl::folds_queries(int64_t L) const { return m_heads * L <= m_q->weight.size(0); }

torch::Tensor MultiHeadAttentionImpl::forward_shared_queries(const torch::Tensor& x, const torch::Tensor& y,
                                                             const torch::Tensor& key_valid) {
  TORCH_CHECK(x.dim() == 2 && y.dim() == 3 && x.size(1) == y.size(2), "forward_shared_queries: x ", x.sizes(),
              " must be [L, D] and y ", y.sizes(), " [B, S, D]");
  TORCH_CHECK(key_valid.scalar_type() == torch::kBool && key_valid.dim() == 2 && key_valid.size(0) == y.size(0) &&
                  key_valid.size(1) == y.size(1),
              "forward_shared_queries: key_valid ", key_valid.sizes(), " must be bool [B, S] for y ", y.sizes());
  const int64_t B = y.size(0), L = x.size(0), D = x.size(1), H = m_heads, d_head = D / H;
  const torch::Tensor q = linear(m_q, x).view({L, H, d_head});                                   // [L, H, d_head]
  // The queries as one block-diagonal [D, H L]: column (h, l) holds query l
  // of head h in head h's rows, zeros elsewhere; W_k^T folded in
  const torch::Tensor heads = torch::eye(H, q.options()).view({H, 1, H, 1});
  const torch::Tensor queries = (q.permute({1, 2, 0}).unsqueeze(2) * heads).reshape({D, H * L});
  const torch::Tensor fold = product_parameter(m_k->weight).t().matmul(queries) * (1.0 / std::sqrt(double(d_head)));
  torch::Tensor scores = torch::bmm(fold.t().unsqueeze(0).expand({B, H * L, D}), y.transpose(1, 2));  // [B, H L, S]
  // in place: the product's backward reads its inputs, not its output
  scores.masked_fill_(key_valid.unsqueeze(1).logical_not(), lowest_finite(scores.scalar_type()));
  // A set with no valid key is uniform here; its weighted sum is zeroed
  // below (a [B] factor, where attend() multiplies all the weights by the
  // mask): in a set with a valid key the masked weights are already 0
  const torch::Tensor any_valid = key_valid.any(1).to(scores.scalar_type()).view({B, 1, 1});
  const torch::Tensor pooled = torch::bmm(softmax_in_type(scores, -1), y) * any_valid;        // [B, H L, D]
  // each head's values: its rows of W_v on its weighted sums of y, plus
  // b_v where the weights sum to 1 (a set with a valid key)
  const torch::Tensor by_head = pooled.view({B, H, L, D}).transpose(0, 1).reshape({H, B * L, D});
  const torch::Tensor w_v = product_parameter(m_v->weight).view({H, d_head, D});
  torch::Tensor o = torch::bmm(by_head, w_v.transpose(1, 2));                                 // [H, B L, d_head]
  o = o.view({H, B, L, d_head}).permute({1, 2, 0, 3}).reshape({B, L, D});
  o = o + product_parameter(m_v->bias).to(o.scalar_type()) * any_valid;
  return linear(m_out, o);                                                                    // [B, L, D]
}

AttentionBlockImpl::AttentionBlockImpl(int64_t width, int64_t heads, Activation act) : m_act(act) {
  m_attention = register_module("attention", MultiHeadAttention(width, heads));
  m_norm_attention = register_module("norm_attention", torch::nn::LayerNorm(torch::nn::LayerNormOptions({width})));
  m_feed_forward = register_module("feed_forward", torch::nn::Linear(width, width));
  m_norm_output = register_module("norm_output", torch::nn::LayerNorm(torch::nn::LayerNormOptions({width})));
}

torch::Tensor AttentionBlockImpl::forward(const torch::Tensor& x, const torch::Tensor& y,
                                          const torch::Tensor& key_valid) {
  return finish(x, m_attention(x, y, key_valid));  // [B, L, D]
}

torch::Tensor AttentionBlockImpl::forward_segments(const torch::Tensor& x, const torch::Tensor& y,
                                                   const torch::Tensor& offsets) {
  return finish(x, m_attention->forward_segments(x, y, offsets));  // [C, L, D], x broadcast over the segments
}

torch::Tensor AttentionBlockImpl::forward_shared_queries(const torch::Tensor& x, const torch::Tensor& y,
                                                         const torch::Tensor& key_valid) {
  return finish(x, m_attention->forward_shared_queries(x, y, key_valid));  // [B, L, D], x broadcast over the sets
}

torch::Tensor AttentionBlockImpl::finish(const torch::Tensor& x, const torch::Tensor& attended) {
  // in attended's type: under bf16 autocast float32 seeds would widen the
  // whole [cells, seeds, D] sum to float32
  torch::Tensor h = apply_layer_norm(m_norm_attention, x.to(attended.scalar_type()) + attended);  // [B, L, D]
  return apply_layer_norm(m_norm_output, h + activate(linear(m_feed_forward, h), m_act));  // [B, L, D]
}

torch::Tensor make_learned_tokens(int64_t count, int64_t width) {
  torch::Tensor t = torch::empty({count, width});
  torch::nn::init::xavier_uniform_(t);
  return t;
}

PoolingAttentionImpl::PoolingAttentionImpl(int64_t width, int64_t heads, int64_t seeds, Activation act) {
  m_seeds = register_parameter("seeds", make_learned_tokens(seeds, width));
  m_block = register_module("block", AttentionBlock(width, heads, act));
}

torch::Tensor PoolingAttentionImpl::forward(const torch::Tensor& z, const torch::Tensor& valid) {
  if (z.is_cuda() && m_block->folds_queries(m_seeds.size(0))) return forward_folded(z, valid);
  const torch::Tensor& seeds = product_parameter(m_seeds);
  torch::Tensor s = seeds.unsqueeze(0).expand({z.size(0), seeds.size(0), seeds.size(1)});  // [B, k, D]
  return m_block(s, z, valid);                                                                   // [B, k, D]
}

torch::Tensor PoolingAttentionImpl::forward_folded(const torch::Tensor& z, const torch::Tensor& valid) {
  return m_block->forward_shared_queries(product_parameter(m_seeds), z, valid);  // [B, k, D]
}

torch::Tensor PoolingAttentionImpl::forward_segments(const torch::Tensor& z, const torch::Tensor& offsets) {
  return m_block->forward_segments(product_parameter(m_seeds), z, offsets);  // [C, k, D]
}

std::pair<torch::Tensor, torch::Tensor> prepend_token(const torch::Tensor& token, const torch::Tensor& tokens,
                                                      const torch::Tensor& valid) {
  const int64_t B = tokens.size(0);
  torch::Tensor first = token.view({1, 1, -1}).expand({B, 1, tokens.size(2)});            // [B, 1, D]
  torch::Tensor first_valid = torch::ones({B, 1}, valid.options());                       // [B, 1]
  return {torch::cat({first, tokens}, 1), torch::cat({first_valid, valid}, 1)};
}

}  // namespace hexnav::learn
