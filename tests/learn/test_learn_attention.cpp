#include "learn_test_util.h"

#include <cmath>

using namespace hexnav::learn;

TEST_CASE("masked attention equals a plain softmax over the valid keys") {
  test::deterministic_setup(1);
  const int64_t B = 3, H = 2, L = 4, S = 6, d = 5;
  torch::Tensor q = torch::randn({B, H, L, d}), k = torch::randn({B, H, S, d}), v = torch::randn({B, H, S, d});
  torch::Tensor valid = torch::rand({B, S}) < 0.6;
  valid.index_put_({torch::indexing::Slice(), 0}, true);  // every row has a valid key
  torch::Tensor out = masked_attention(q, k, v, valid);
  REQUIRE(out.sizes() == c10::IntArrayRef({B, H, L, d}));
  for (int64_t b = 0; b < B; ++b) {
    torch::Tensor idx = valid[b].nonzero().squeeze(1);
    torch::Tensor kb = k[b].index_select(1, idx), vb = v[b].index_select(1, idx);
    torch::Tensor w = torch::softmax(torch::matmul(q[b], kb.transpose(-2, -1)) / std::sqrt(double(d)), -1);
    // float32 reassociation across a different reduction length: 1e-6.
    CHECK(test::max_abs_diff(out[b], torch::matmul(w, vb)) < 1e-6);
  }
}

TEST_CASE("a query whose keys are all masked attends to nothing, with finite gradients") {
  test::deterministic_setup(2);
  const int64_t B = 2, H = 2, L = 3, S = 4, d = 4;
  torch::Tensor q = torch::randn({B, H, L, d}, torch::requires_grad());
  torch::Tensor k = torch::randn({B, H, S, d}, torch::requires_grad());
  torch::Tensor v = torch::randn({B, H, S, d}, torch::requires_grad());
  torch::Tensor valid = torch::zeros({B, S}, torch::kBool);
  valid.index_put_({1, 2}, true);  // row 0: nothing valid; row 1: one key
  torch::Tensor out = masked_attention(q, k, v, valid);
  CHECK(out[0].abs().max().item<double>() == 0.0);
  // One valid key: every query returns its value.
  CHECK(test::max_abs_diff(out[1], v[1].select(1, 2).unsqueeze(1).expand({H, L, d})) < 1e-6);
  out.sum().backward();
  for (const torch::Tensor& t : {q, k, v}) {
    REQUIRE(t.grad().defined());
    CHECK(torch::isfinite(t.grad()).all().item<bool>());
  }
  CHECK(q.grad()[0].abs().max().item<double>() == 0.0);
}

TEST_CASE("masked keys get exactly zero weight: their keys and values change nothing") {
  test::deterministic_setup(3);
  const int64_t B = 2, H = 4, L = 3, S = 9, d = 8;
  torch::Tensor q = torch::randn({B, H, L, d}), k = torch::randn({B, H, S, d}), v = torch::randn({B, H, S, d});
  torch::Tensor valid = torch::rand({B, S}) < 0.5;
  valid.index_put_({torch::indexing::Slice(), 1}, true);
  torch::Tensor invalid = valid.logical_not().view({B, 1, S, 1});
  torch::Tensor k2 = torch::where(invalid, torch::randn({B, H, S, d}) * 100.0, k);
  torch::Tensor v2 = torch::where(invalid, torch::randn({B, H, S, d}) * 100.0, v);
  CHECK(torch::equal(masked_attention(q, k, v, valid), masked_attention(q, k2, v2, valid)));
}

TEST_CASE("an MLP of L layers at width W is a Linear, L - 1 residual layers and a final LayerNorm") {
  test::deterministic_setup(4);
  const int64_t in = 7, W = 32;
  for (int64_t L : {1, 2, 4}) {
    Mlp mlp(in, W, L, Activation::silu);
    int64_t count = 0;
    for (const auto& p : mlp->parameters()) count += p.numel();
    const int64_t expected = (in * W + W) + (L - 1) * (2 * W + W * W + W) + 2 * W;
    CHECK(count == expected);
    torch::Tensor y = mlp(torch::randn({5, in}));
    CHECK(y.sizes() == c10::IntArrayRef({5, W}));
    // The final LayerNorm (weight 1, bias 0 at initialisation): mean 0 per row.
    CHECK(y.mean(-1).abs().max().item<double>() < 1e-5);
  }
}

TEST_CASE("an attention block maps [B, L, D] queries over [B, S, D] tokens to [B, L, D], finite when all masked") {
  test::deterministic_setup(5);
  AttentionBlock block(16, 4, Activation::silu);
  PoolingAttention pma(16, 4, 3, Activation::silu);
  torch::Tensor x = torch::randn({2, 5, 16}), y = torch::randn({2, 7, 16});
  torch::Tensor none = torch::zeros({2, 7}, torch::kBool);
  torch::Tensor out = block(x, y, none);
  CHECK(out.sizes() == c10::IntArrayRef({2, 5, 16}));
  CHECK(torch::isfinite(out).all().item<bool>());
  torch::Tensor pooled = pma(y, none);
  CHECK(pooled.sizes() == c10::IntArrayRef({2, 3, 16}));
  CHECK(torch::isfinite(pooled).all().item<bool>());
  // An empty set: both rows see the seeds alone (equal up to the BLAS's
  // per-row rounding: OpenBLAS may take another kernel path for an edge row).
  CHECK(test::max_abs_diff(pooled[0], pooled[1]) < 1e-6);
}

TEST_CASE("the folded pooling attention equals the expanded seeds' attention: output and every gradient") {
  test::deterministic_setup(6);
  const int64_t B = 4, S = 9, D = 16, H = 4, seeds = 3;  // H x seeds = 12 <= D: the grid PMA's case
  PoolingAttention pma(D, H, seeds, Activation::silu);
  pma->to(torch::kFloat64);
  REQUIRE(pma->forward_folded(torch::zeros({1, S, D}, torch::kFloat64), torch::ones({1, S}, torch::kBool)).size(1) ==
          seeds);
  torch::Tensor z = torch::randn({B, S, D}, torch::kFloat64).requires_grad_(true);
  torch::Tensor valid = torch::rand({B, S}) < 0.5;
  valid[0].fill_(true);   // a full set
  valid[1].fill_(false);  // an empty one: the seeds alone, zero attention
  valid[2][4] = true;
  torch::Tensor weights = torch::randn({B, seeds, D}, torch::kFloat64);  // a loss that reads every output
  auto run = [&](bool folded) {
    for (auto& p : pma->parameters()) p.mutable_grad() = torch::Tensor();
    z.mutable_grad() = torch::Tensor();
    torch::Tensor out = folded ? pma->forward_folded(z, valid) : pma->forward(z, valid);
    (out * weights).sum().backward();
    std::vector<torch::Tensor> grads{out.detach(), z.grad().clone()};
    for (auto& p : pma->parameters()) grads.push_back(test::grad_or_zeros(p));  // b_k: none when folded
    return grads;
  };
  const std::vector<torch::Tensor> reference = run(false), folded = run(true);
  REQUIRE(reference.size() == folded.size());
  for (size_t i = 0; i < reference.size(); ++i) {
    INFO("tensor " << i << " (0: output, 1: dz, then the parameters in order)");
    const double scale = std::max(1.0, reference[i].abs().max().item<double>());
    CHECK(test::max_abs_diff(reference[i], folded[i]) < 1e-12 * scale);
  }
  // the empty set's output is the seeds alone: equal to a set of other values, all masked
  torch::Tensor other = torch::randn({B, S, D}, torch::kFloat64);
  CHECK(test::max_abs_diff(pma->forward_folded(other, valid)[1], folded[0][1]) < 1e-12);
}

TEST_CASE("the folded pooling attention refuses mismatched shapes, naming them") {
  AttentionBlock block(8, 2, Activation::silu);
  const torch::Tensor y = torch::randn({2, 5, 8});
  CHECK_THROWS_WITH(block->forward_shared_queries(torch::randn({3, 4}), y, torch::ones({2, 5}, torch::kBool)),
                    Catch::Contains("must be [L, D]"));
  CHECK_THROWS_WITH(block->forward_shared_queries(torch::randn({3, 8}), y, torch::ones({2, 4}, torch::kBool)),
                    Catch::Contains("key_valid"));
}
