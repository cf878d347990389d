// The fused segment attention (learn/segment_attention.h) against its
// LibTorch twin, on the CPU and on CUDA; the token pool of pack_tokens
// (learn/packing.h) and its overflow rule; HEX-PMA's pooled encoder against
// the dense one.
#include "learn_test_util.h"

#include "learn/packing.h"
#include "learn/segment_attention.h"

using namespace hexnav::learn;

namespace {

// Segments of random lengths 0..max_len (some empty), then `padding` tokens
// of no segment; offsets [C + 1] int64.
torch::Tensor random_offsets(int64_t C, int64_t max_len) {
  torch::Tensor lengths = torch::randint(0, max_len + 1, {C}, torch::kInt64);
  lengths.index_put_({torch::randperm(C).narrow(0, 0, C / 4)}, 0);  // a quarter of them empty
  return torch::cat({torch::zeros({1}, torch::kInt64), lengths.cumsum(0)});
}

struct Case {
  torch::Tensor q, k, v, offsets;
  double scale;
};

Case random_case(int64_t L, int64_t H, int64_t D, int64_t C, int64_t max_len, int64_t padding, torch::Device device) {
  const torch::Tensor offsets = random_offsets(C, max_len);
  const int64_t T = offsets[C].item<int64_t>() + padding;
  return {torch::randn({L, H, D}).to(device), torch::randn({T, H, D}).to(device), torch::randn({T, H, D}).to(device),
          offsets.to(device), 1.0 / std::sqrt(double(D))};
}

double relative_diff(const torch::Tensor& a, const torch::Tensor& b) {
  const double scale = std::max(1.0, b.abs().max().item<double>());
  return (a - b).abs().max().item<double>() / scale;
}

// Forward within 1e-5 and gradients within 1e-4 (relative to the largest
// value) of the reference, on a random output gradient.
void check_against_reference(const Case& c) {
  std::vector<torch::Tensor> fused_in, ref_in;
  for (const torch::Tensor* t : {&c.q, &c.k, &c.v}) {
    fused_in.push_back(t->clone().requires_grad_(true));
    ref_in.push_back(t->clone().requires_grad_(true));
  }
  torch::Tensor fused = segment_attention(fused_in[0], fused_in[1], fused_in[2], c.offsets, c.scale);
  torch::Tensor ref = segment_attention_reference(ref_in[0], ref_in[1], ref_in[2], c.offsets, c.scale);
  REQUIRE(fused.sizes() == ref.sizes());
  CHECK(relative_diff(fused, ref) < 1e-5);
  const torch::Tensor dout = torch::randn_like(ref);
  (fused * dout).sum().backward();
  (ref * dout).sum().backward();
  const char* names[] = {"q", "k", "v"};
  for (int i = 0; i < 3; ++i) {
    INFO("gradient of " << names[i]);
    REQUIRE(fused_in[size_t(i)].grad().defined());
    CHECK(relative_diff(fused_in[size_t(i)].grad(), ref_in[size_t(i)].grad()) < 1e-4);
  }
  // the tokens after the last segment belong to none: no gradient reaches them
  const int64_t used = c.offsets[c.offsets.size(0) - 1].item<int64_t>();
  const int64_t T = c.k.size(0);
  if (used < T) {
    CHECK(fused_in[1].grad().narrow(0, used, T - used).abs().max().item<double>() == 0.0);
    CHECK(fused_in[2].grad().narrow(0, used, T - used).abs().max().item<double>() == 0.0);
  }
}

// out and the three gradients of one call, for the repeat checks.
std::vector<torch::Tensor> run_once(const Case& c, const torch::Tensor& dout) {
  torch::Tensor q = c.q.clone().requires_grad_(true), k = c.k.clone().requires_grad_(true),
                v = c.v.clone().requires_grad_(true);
  torch::Tensor out = segment_attention(q, k, v, c.offsets, c.scale);
  (out * dout).sum().backward();
  return {out.detach(), q.grad(), k.grad(), v.grad()};
}

bool cuda_present() { return torch::cuda::is_available(); }

}  // namespace

TEST_CASE("the fused segment attention equals its LibTorch twin on the CPU: output and gradients") {
  test::deterministic_setup(31);
  for (int64_t D : {4, 8, 16}) {
    INFO("head width " << D);
    check_against_reference(random_case(/*L=*/16, /*H=*/4, D, /*C=*/23, /*max_len=*/9, /*padding=*/5, torch::kCPU));
  }
  INFO("the paper's cell PMA: 16 seeds, 16 heads of 4, up to 64 tokens a cell");
  check_against_reference(random_case(16, 16, 4, 7, 64, 3, torch::kCPU));
}

TEST_CASE("the fused segment attention: an empty segment gives 0, and all segments empty give 0 and no NaN") {
  test::deterministic_setup(32);
  const torch::Tensor offsets = torch::zeros({6}, torch::kInt64);  // 5 empty segments
  torch::Tensor q = torch::randn({3, 2, 4}).requires_grad_(true), k = torch::randn({4, 2, 4}).requires_grad_(true),
                v = torch::randn({4, 2, 4}).requires_grad_(true);
  torch::Tensor out = segment_attention(q, k, v, offsets, 0.5);
  CHECK(out.sizes() == c10::IntArrayRef({5, 3, 2, 4}));
  CHECK(out.abs().max().item<double>() == 0.0);
  out.sum().backward();
  CHECK(q.grad().abs().max().item<double>() == 0.0);
  CHECK(k.grad().abs().max().item<double>() == 0.0);
  CHECK(torch::isfinite(q.grad()).all().item<bool>());
}

TEST_CASE("the fused segment attention repeats bit for bit on the CPU with several threads") {
  test::deterministic_setup(33);
  const Case c = random_case(16, 16, 4, 200, 20, 0, torch::kCPU);
  const torch::Tensor dout = torch::randn({200, 16, 16, 4});
  set_cpu_threads(2);
  const auto a = run_once(c, dout), b = run_once(c, dout);
  set_cpu_threads(1);
  for (size_t i = 0; i < a.size(); ++i) CHECK(torch::equal(a[i], b[i]));
}

TEST_CASE("the fused segment attention refuses bad inputs, naming them") {
  const torch::Tensor q = torch::randn({2, 2, 4}), k = torch::randn({3, 2, 4}), offsets = torch::tensor({0, 2, 3});
  CHECK_THAT(test::torch_error_message([&] {
               segment_attention(torch::randn({2, 2, 5}), torch::randn({3, 2, 5}), torch::randn({3, 2, 5}), offsets,
                                 1.0);
             }),
             Catch::Contains("head width 5"));
  CHECK_THAT(test::torch_error_message([&] { segment_attention(q.to(torch::kFloat64), k, k, offsets, 1.0); }),
             Catch::Contains("one floating type"));
  CHECK_THAT(test::torch_error_message([&] {
               segment_attention(q.to(torch::kInt64), k.to(torch::kInt64), k.to(torch::kInt64), offsets, 1.0);
             }),
             Catch::Contains("one floating type"));
  CHECK_THAT(test::torch_error_message([&] { segment_attention(q, k, k, offsets.to(torch::kInt32), 1.0); }),
             Catch::Contains("offsets must be [C + 1] int64"));
  CHECK_THAT(test::torch_error_message([&] {
               segment_attention(q, torch::randn({3, 4, 4}), torch::randn({3, 4, 4}), offsets, 1.0);
             }),
             Catch::Contains("disagree on heads"));
}

TEST_CASE("the fused segment attention on CUDA equals its twin and the CPU op, and repeats bit for bit", "[gpu]") {
  if (!cuda_present()) {
    WARN("no CUDA device: skipped");
    return;
  }
  test::deterministic_setup(34);
  for (int64_t D : {4, 8, 16}) {
    INFO("head width " << D);
    check_against_reference(random_case(16, 4, D, 23, 9, 5, torch::kCUDA));
  }
  const Case c = random_case(16, 16, 4, 3000, 64, 7, torch::kCUDA);
  check_against_reference(c);
  const torch::Tensor dout = torch::randn({3000, 16, 16, 4}).to(torch::kCUDA);
  const auto a = run_once(c, dout), b = run_once(c, dout);
  for (size_t i = 0; i < a.size(); ++i) CHECK(torch::equal(a[i], b[i]));
  Case cpu{c.q.cpu(), c.k.cpu(), c.v.cpu(), c.offsets.cpu(), c.scale};
  const auto host = run_once(cpu, dout.cpu());
  for (size_t i = 0; i < a.size(); ++i) CHECK(relative_diff(a[i].cpu(), host[i]) < 1e-5);

  // bfloat16 k and v (bf16 autocast's projections): out, dk and dv stored in
  // bfloat16, the maths float32: the float32 op on the same rounded values,
  // within bfloat16's rounding of the stored results
  Case rounded = c;
  rounded.k = c.k.to(torch::kBFloat16).to(torch::kFloat32);
  rounded.v = c.v.to(torch::kBFloat16).to(torch::kFloat32);
  const torch::Tensor dout_rounded = dout.to(torch::kBFloat16).to(torch::kFloat32);
  Case bf16 = rounded;
  bf16.k = rounded.k.to(torch::kBFloat16);
  bf16.v = rounded.v.to(torch::kBFloat16);
  const auto low = run_once(bf16, dout_rounded), full = run_once(rounded, dout_rounded);
  CHECK(low[0].scalar_type() == torch::kBFloat16);
  CHECK(low[1].scalar_type() == torch::kFloat32);
  CHECK(low[2].scalar_type() == torch::kBFloat16);
  const char* names[] = {"out", "d q", "d k", "d v"};
  for (size_t i = 0; i < low.size(); ++i) {
    INFO(names[i]);
    CHECK(relative_diff(low[i].to(torch::kFloat32), full[i]) < 1e-2);  // bfloat16's 8 bits
  }
  const auto low_again = run_once(bf16, dout_rounded);
  for (size_t i = 0; i < low.size(); ++i) CHECK(torch::equal(low[i], low_again[i]));
  const int64_t used = c.offsets[c.offsets.size(0) - 1].item<int64_t>();
  CHECK(low[2].narrow(0, used, c.k.size(0) - used).abs().max().item<double>() == 0.0);  // the pool's tail
}

TEST_CASE("pack_tokens keeps the best ranks of every cell when the pool overflows, cell by cell, and counts the rest") {
  // N = 1, M = 2 cells, K = 3 slots, F = 1: cell 0 holds ranks 0, 1, 2 and
  // cell 1 ranks 0, 1 (features = 10 m + k). A pool of 4 keeps ranks 0 and 1
  // of both cells and drops cell 0's rank 2.
  torch::Tensor valid = torch::tensor({1, 1, 1, 1, 1, 0}, torch::kBool).view({1, 2, 3});
  torch::Tensor E = torch::tensor({0.f, 1.f, 2.f, 10.f, 11.f, 0.f}).view({1, 2, 3, 1});
  const PackedTokens exact = pack_tokens(E, valid, 5);  // room for exactly the 5 occupied slots
  CHECK(torch::equal(exact.features.view({-1}), torch::tensor({0.f, 1.f, 2.f, 10.f, 11.f})));
  CHECK(torch::equal(exact.offsets, torch::tensor({0, 3, 5}, torch::kInt64)));
  CHECK(dropped_slots(valid, 5).item<int64_t>() == 0);
  const PackedTokens small = pack_tokens(E, valid, 4);
  CHECK(torch::equal(small.features.view({-1}), torch::tensor({0.f, 1.f, 10.f, 11.f})));
  CHECK(torch::equal(small.offsets, torch::tensor({0, 2, 4}, torch::kInt64)));
  CHECK(dropped_slots(valid, 4).item<int64_t>() == 1);
  const PackedTokens roomy = pack_tokens(E, valid, 8);  // 3 zero rows of no cell after the 5 tokens
  CHECK(torch::equal(roomy.features.view({-1}), torch::tensor({0.f, 1.f, 2.f, 10.f, 11.f, 0.f, 0.f, 0.f})));
  CHECK(torch::equal(roomy.offsets, exact.offsets));
  CHECK(dropped_slots(valid, 8).item<int64_t>() == 0);
  CHECK(dropped_slots(valid, 2).item<int64_t>() == 3);
  // over a batch: the pool of 3 keeps rank 0 of every cell of both observations first
  torch::Tensor valid2 = torch::ones({2, 2, 3}, torch::kBool);
  const PackedTokens batch = pack_tokens(torch::randn({2, 2, 3, 1}), valid2, 5);
  CHECK(torch::equal(batch.offsets, torch::tensor({0, 2, 3, 4, 5}, torch::kInt64)));
  CHECK(dropped_slots(valid2, 5).item<int64_t>() == 7);
}

TEST_CASE("HEX-PMA with a token pool equals the dense encoder, and an overflowing pool equals dense without the "
          "dropped ranks") {
  ModelConfig packed = model_config(ModelSize::small);
  ModelConfig dense = packed;
  dense.pack_slots = false;
  test::deterministic_setup(35);
  ObsBatch obs = test::random_obs(EncoderKind::hex_pma, packed, 5, 0.3);
  const int64_t occupied = obs.tri_mask.sum().item<int64_t>();
  for (const int64_t per_observation : {int64_t(0), packed.M * packed.K_cell, (occupied / 5) * 2 / 3}) {
    test::deterministic_setup(36);
    auto a = make_encoder(EncoderKind::hex_pma, packed, Activation::silu);
    test::deterministic_setup(36);
    auto b = make_encoder(EncoderKind::hex_pma, dense, Activation::silu);
    ObsBatch pooled = obs;
    pooled.tokens_per_observation = per_observation;
    // what the pool keeps, as a mask: the dense encoder on it must agree
    ObsBatch reference = obs;
    const int64_t capacity = per_observation > 0 ? 5 * per_observation : occupied;
    const torch::Tensor valid = obs.tri_mask.to(torch::kBool);
    const torch::Tensor by_rank = valid.permute({2, 0, 1}).reshape({-1});
    const torch::Tensor kept = (by_rank & (by_rank.cumsum(0) <= capacity))
                                   .view({packed.K_cell, 5, packed.M}).permute({1, 2, 0});
    reference.tri_mask = kept.to(torch::kUInt8).contiguous();
    reference.E = obs.E * reference.tri_mask.unsqueeze(3);
    INFO("tokens per observation " << per_observation << " (" << occupied << " occupied slots in 5)");
    if (per_observation > 0 && 5 * per_observation < occupied) CHECK(dropped_slots(valid, capacity).item<int64_t>() > 0);
    torch::Tensor ha = a->forward(pooled), hb = b->forward(reference);
    CHECK(test::max_abs_diff(ha, hb) < 1e-5);
    ha.pow(2).sum().backward();
    hb.pow(2).sum().backward();
    auto pb = b->named_parameters();
    for (const auto& p : a->named_parameters()) {
      INFO(p.key());
      const torch::Tensor gb = pb[p.key()].grad();
      CHECK(test::max_abs_diff(p.value().grad(), gb) <= 1e-4 * std::max(1.0, gb.abs().max().item<double>()));
    }
  }
}
