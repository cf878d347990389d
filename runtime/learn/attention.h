#pragma once
// Masked multi-head attention written by hand (DESIGN section 5,
// LEARNER-NOTES "Attention"): the maths in one function, the parameters in
// modules. No host reads, no data-dependent shapes: capturable in a CUDA
// graph, and the same results in LibTorch 1.13 and 2.11.
#include <torch/nn/module.h>
#include <torch/nn/modules/linear.h>
#include <torch/nn/modules/normalization.h>
#include <torch/nn/pimpl.h>

#include "learn/model_config.h"

namespace hexnav::learn {

// Scaled dot-product attention of every query over the keys that are valid.
//   q         [B, H, L, d_head]  queries
//   k, v      [B, H, S, d_head]  keys and values
//   key_valid [B, S] bool        true = the key may be attended to
// returns     [B, H, L, d_head]  softmax(q k^T / sqrt(d_head)) v over valid keys
// A query whose keys are all invalid attends to nothing: its output is 0 and
// its gradients are finite (never NaN). Invalid keys get exactly zero weight,
// so their k and v, whatever their values, cannot change the output.
torch::Tensor masked_attention(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                               const torch::Tensor& key_valid);

// Multi-head attention: linear q/k/v/out projections around masked_attention.
class MultiHeadAttentionImpl : public torch::nn::Module {
 public:
  MultiHeadAttentionImpl(int64_t width, int64_t heads);
  // x [B, L, D] queries, y [B, S, D] keys and values, key_valid [B, S] bool
  // (true = attend) -> [B, L, D].
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& y, const torch::Tensor& key_valid);
  // One set of queries x [L, D] over each segment of the packed tokens
  // y [T, D] (offsets [C + 1] int64, learn/segment_attention.h), through the
  // fused segment attention -> [C, L, D]; equals forward(x expanded to C
  // rows, each segment's tokens as keys) with an empty segment's keys all
  // invalid.
  torch::Tensor forward_segments(const torch::Tensor& x, const torch::Tensor& y, const torch::Tensor& offsets);
  // One set of queries x [L, D] shared by every set of y [B, S, D]
  // (key_valid [B, S] bool) -> [B, L, D]: forward(x expanded to B rows, y,
  // key_valid), with the key and value projections folded into the
  // queries. The scores are y (W_k^T Q) over all heads at once (b_k shifts
  // each query's scores alike, so softmax drops it), and each head's values
  // are W_v applied after the weighted sum of y: no [B, S, D] keys or
  // values, no per-head transposes. Costs B S D (H L) multiply-adds a
  // product where the projections cost B S D D: the cheaper form when
  // folds_queries(L).
  torch::Tensor forward_shared_queries(const torch::Tensor& x, const torch::Tensor& y, const torch::Tensor& key_valid);
  // Whether L shared queries take forward_shared_queries's folded products
  // on CUDA: while heads x L is at most the width.
  bool folds_queries(int64_t L) const;

 private:
  int64_t m_heads;
  torch::nn::Linear m_q{nullptr}, m_k{nullptr}, m_v{nullptr}, m_out{nullptr};
};
TORCH_MODULE(MultiHeadAttention);

// The multihead attention block MAB(X, Y) = LN(H + rFF(H)),
// H = LN(X + MHA(X, Y, Y)), rFF(x) = act(Linear(x)) at the token width.
// Self-attention is MAB(X, X); cross-attention from q over tokens T is MAB(q, T).
class AttentionBlockImpl : public torch::nn::Module {
 public:
  AttentionBlockImpl(int64_t width, int64_t heads, Activation act);
  // x [B, L, D], y [B, S, D], key_valid [B, S] bool (true = attend) -> [B, L, D].
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& y, const torch::Tensor& key_valid);
  // x [L, D] shared by every segment, y [T, D] packed, offsets [C + 1] -> [C, L, D].
  torch::Tensor forward_segments(const torch::Tensor& x, const torch::Tensor& y, const torch::Tensor& offsets);
  // x [L, D] shared by every set of y [B, S, D], key_valid [B, S] -> [B, L, D]
  // (MultiHeadAttention::forward_shared_queries).
  torch::Tensor forward_shared_queries(const torch::Tensor& x, const torch::Tensor& y, const torch::Tensor& key_valid);
  bool folds_queries(int64_t L) const { return m_attention->folds_queries(L); }

 private:
  torch::Tensor finish(const torch::Tensor& x, const torch::Tensor& attended);  // LN(H + rFF(H)), H = LN(x + attended)
  Activation m_act;
  MultiHeadAttention m_attention{nullptr};
  torch::nn::LayerNorm m_norm_attention{nullptr};
  torch::nn::Linear m_feed_forward{nullptr};
  torch::nn::LayerNorm m_norm_output{nullptr};
};
TORCH_MODULE(AttentionBlock);

// Pooling by multihead attention, PMA_k(Z) = MAB(S, Z): k learned seeds S
// are the queries over the set Z.
class PoolingAttentionImpl : public torch::nn::Module {
 public:
  PoolingAttentionImpl(int64_t width, int64_t heads, int64_t seeds, Activation act);
  // z [B, S, D] set, valid [B, S] bool (true = element present) -> [B, k, D].
  // An empty set gives LN(LN(S) + rFF(LN(S))): the seeds alone, finite.
  // On CUDA through the folded products where they are cheaper
  // (MultiHeadAttention::forward_shared_queries: the grid PMA); the CPU
  // keeps the expanded seeds' products (the learning test's fixed numbers).
  torch::Tensor forward(const torch::Tensor& z, const torch::Tensor& valid);
  // The same through the folded products on any device (the tests).
  torch::Tensor forward_folded(const torch::Tensor& z, const torch::Tensor& valid);
  // The PMA of each segment of the packed set z [T, D] (offsets [C + 1]
  // int64, learn/segment_attention.h) -> [C, k, D]: forward's result for
  // each segment as a set, the seeds projected once for all of them.
  torch::Tensor forward_segments(const torch::Tensor& z, const torch::Tensor& offsets);

 private:
  torch::Tensor m_seeds;  // [k, D]
  AttentionBlock m_block{nullptr};
};
TORCH_MODULE(PoolingAttention);

// A learned token [D] prepended to a set, with its validity (always true).
// tokens [B, S, D], valid [B, S] bool -> ([B, S+1, D], [B, S+1] bool).
std::pair<torch::Tensor, torch::Tensor> prepend_token(const torch::Tensor& token, const torch::Tensor& tokens,
                                                      const torch::Tensor& valid);

// A learned token parameter [D], initialised like the PMA seeds.
torch::Tensor make_learned_tokens(int64_t count, int64_t width);  // [count, width]

}  // namespace hexnav::learn
