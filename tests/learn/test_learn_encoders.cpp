#include "learn_test_util.h"

#include <iostream>

using namespace hexnav::learn;

namespace {

bool all_finite(const torch::Tensor& t) { return torch::isfinite(t).all().item<bool>(); }

// obs with its cells reordered by `cell_perm` [M] and the triangles of every
// cell reordered by a random permutation of its own.
ObsBatch permute_hex(const ObsBatch& obs, const torch::Tensor& cell_perm) {
  const int64_t N = obs.E.size(0), M = obs.E.size(1), K = obs.E.size(2), F = obs.E.size(3);
  torch::Tensor tri_perm = std::get<1>(torch::rand({N, M, K}).sort(-1));  // [N, M, K]
  ObsBatch out = obs;
  out.E = obs.E.gather(2, tri_perm.unsqueeze(3).expand({N, M, K, F})).index_select(1, cell_perm);
  out.tri_mask = obs.tri_mask.gather(2, tri_perm).index_select(1, cell_perm);
  out.centers = obs.centers.index_select(1, cell_perm);
  out.cell_mask = obs.cell_mask.index_select(1, cell_perm);
  return out;
}

}  // namespace

TEST_CASE("every encoder at the small size gives a finite h of the configured width") {
  const ModelConfig c = model_config(ModelSize::small);
  for (EncoderKind kind : all_encoder_kinds()) {
    for (Activation act : {Activation::silu, Activation::relu}) {
      test::deterministic_setup(10);
      auto encoder = make_encoder(kind, c, act);
      ObsBatch obs = test::random_obs(kind, c, 5);
      check_obs_batch(obs, kind, c);
      torch::Tensor h = encoder->forward(obs);
      INFO(encoder_kind_name(kind));
      CHECK(encoder->output_width() == c.h_width);
      CHECK(h.sizes() == c10::IntArrayRef({5, c.h_width}));
      CHECK(all_finite(h));
    }
  }
}

TEST_CASE("every encoder at the paper size gives a finite h of width 256 for a batch of 2") {
  const ModelConfig c = model_config(ModelSize::paper);
  for (EncoderKind kind : all_encoder_kinds()) {
    test::deterministic_setup(11);
    auto encoder = make_encoder(kind, c, Activation::silu);
    torch::NoGradGuard no_grad;
    torch::Tensor h = encoder->forward(test::random_obs(kind, c, 2));
    INFO(encoder_kind_name(kind));
    CHECK(h.sizes() == c10::IntArrayRef({2, 256}));
    CHECK(all_finite(h));
  }
}

TEST_CASE("an observation of the wrong shape is rejected with its shape in the message") {
  const ModelConfig c = model_config(ModelSize::small);
  ObsBatch obs = test::random_obs(EncoderKind::hex_pma, c, 2);
  obs.E = obs.E.narrow(1, 0, c.M - 1);
  CHECK_THROWS_WITH(check_obs_batch(obs, EncoderKind::hex_pma, c), Catch::Contains("ObsBatch.E has shape"));
  CHECK_THROWS_AS(parse_encoder_kind("impalaa"), std::invalid_argument);
}

TEST_CASE("HEX-PMA and HEX-ATTN are invariant to permuting triangles within a cell and permuting cells") {
  const ModelConfig c = model_config(ModelSize::small);
  for (EncoderKind kind : {EncoderKind::hex_pma, EncoderKind::hex_attn}) {
    test::deterministic_setup(12);
    auto encoder = make_encoder(kind, c, Activation::silu);
    torch::NoGradGuard no_grad;
    ObsBatch obs = test::random_obs(kind, c, 4);
    ObsBatch permuted = permute_hex(obs, torch::randperm(c.M));
    const double diff = test::max_abs_diff(encoder->forward(obs), encoder->forward(permuted));
    std::cout << encoder_kind_name(kind) << ": max |h - h_permuted| = " << diff << "\n";
    // The attention sums run over the keys in another order: float32
    // reassociation, about 1e-7 relative on values of order 1 after LN.
    CHECK(diff < 1e-5);
  }
}

TEST_CASE("TRANSFORMER is invariant to permuting its triangles") {
  const ModelConfig c = model_config(ModelSize::small);
  test::deterministic_setup(13);
  auto encoder = make_encoder(EncoderKind::transformer, c, Activation::silu);
  torch::NoGradGuard no_grad;
  ObsBatch obs = test::random_obs(EncoderKind::transformer, c, 4);
  torch::Tensor perm = torch::randperm(c.N_max);
  ObsBatch permuted = obs;
  permuted.T = obs.T.index_select(1, perm);
  permuted.mask = obs.mask.index_select(1, perm);
  const double diff = test::max_abs_diff(encoder->forward(obs), encoder->forward(permuted));
  std::cout << "transformer: max |h - h_permuted| = " << diff << "\n";
  CHECK(diff < 1e-5);  // float32 reassociation of the attention sums, as above
}

TEST_CASE("masked triangles and masked cells change nothing") {
  const ModelConfig c = model_config(ModelSize::small);
  for (EncoderKind kind : {EncoderKind::hex_pma, EncoderKind::hex_attn}) {
    test::deterministic_setup(14);
    auto encoder = make_encoder(kind, c, Activation::silu);
    torch::NoGradGuard no_grad;
    ObsBatch obs = test::random_obs(kind, c, 4);
    torch::Tensor h = encoder->forward(obs);

    // Garbage in every masked triangle slot.
    ObsBatch tri_garbage = obs;
    torch::Tensor tri_off = (obs.tri_mask == 0).unsqueeze(3);
    tri_garbage.E = torch::where(tri_off, torch::randn_like(obs.E) * 50.0, obs.E);
    // Masked cells: any triangles, masks and centres.
    ObsBatch cell_garbage = obs;
    torch::Tensor cell_off = obs.cell_mask == 0;  // [N, M]
    cell_garbage.E = torch::where(cell_off.view({4, c.M, 1, 1}), torch::randn_like(obs.E) * 50.0, obs.E);
    cell_garbage.tri_mask = torch::where(cell_off.unsqueeze(2), torch::ones_like(obs.tri_mask), obs.tri_mask);
    cell_garbage.centers = torch::where(cell_off.unsqueeze(2), torch::randn_like(obs.centers) * 9.0, obs.centers);

    const double tri_diff = test::max_abs_diff(h, encoder->forward(tri_garbage));
    const double cell_diff = test::max_abs_diff(h, encoder->forward(cell_garbage));
    std::cout << encoder_kind_name(kind) << ": masked triangles change h by " << tri_diff << ", masked cells by "
              << cell_diff << "\n";
    // Masked keys get weight exactly 0, so the sums are the same sums.
    CHECK(tri_diff <= 1e-6);
    CHECK(cell_diff <= 1e-6);
  }
  {
    test::deterministic_setup(15);
    auto encoder = make_encoder(EncoderKind::transformer, c, Activation::silu);
    torch::NoGradGuard no_grad;
    ObsBatch obs = test::random_obs(EncoderKind::transformer, c, 4);
    ObsBatch garbage = obs;
    garbage.T = torch::where((obs.mask == 0).unsqueeze(2), torch::randn_like(obs.T) * 50.0, obs.T);
    const double diff = test::max_abs_diff(encoder->forward(obs), encoder->forward(garbage));
    std::cout << "transformer: masked triangles change h by " << diff << "\n";
    CHECK(diff <= 1e-6);
  }
}

TEST_CASE("empty observations give finite outputs and finite gradients for every parameter") {
  const ModelConfig c = model_config(ModelSize::small);
  for (EncoderKind kind : all_encoder_kinds()) {
    test::deterministic_setup(16);
    auto encoder = make_encoder(kind, c, Activation::silu);
    torch::Tensor h = encoder->forward(test::empty_obs(kind, c, 3));
    INFO(encoder_kind_name(kind));
    REQUIRE(all_finite(h));
    h.pow(2).sum().backward();
    for (const auto& p : encoder->named_parameters()) {
      INFO(p.key());
      REQUIRE(p.value().grad().defined());
      CHECK(all_finite(p.value().grad()));
    }
  }
}

TEST_CASE("packed slots equal the dense encoders: outputs and gradients, also without any triangle") {
  ModelConfig packed = model_config(ModelSize::small);
  ModelConfig dense = packed;
  packed.pack_slots = true;
  dense.pack_slots = false;
  for (EncoderKind kind : {EncoderKind::hex_pma, EncoderKind::hex_attn, EncoderKind::transformer}) {
    for (const bool empty : {false, true}) {
      test::deterministic_setup(17);
      auto a = make_encoder(kind, packed, Activation::silu);
      test::deterministic_setup(17);
      auto b = make_encoder(kind, dense, Activation::silu);
      const ObsBatch obs = empty ? test::empty_obs(kind, packed, 6) : test::random_obs(kind, packed, 6, 0.3);
      torch::Tensor ha = a->forward(obs), hb = b->forward(obs);
      INFO(encoder_kind_name(kind) << (empty ? ", no triangle at all" : ", 30 % of slots occupied"));
      const double h_diff = test::max_abs_diff(ha, hb);
      CHECK(h_diff < 1e-5);
      ha.pow(2).sum().backward();
      hb.pow(2).sum().backward();
      const auto pa = a->named_parameters(), pb = b->named_parameters();
      double grad_diff = 0, grad_max = 0;
      for (const auto& p : pa) {
        const torch::Tensor ga = p.value().grad(), gb = pb[p.key()].grad();
        INFO(p.key());
        REQUIRE(ga.defined());
        REQUIRE(gb.defined());
        grad_diff = std::max(grad_diff, test::max_abs_diff(ga, gb));
        grad_max = std::max(grad_max, gb.abs().max().item<double>());
      }
      std::cout << encoder_kind_name(kind) << (empty ? " (empty)" : "") << ": packed - dense: |h| " << h_diff
                << ", |grad| " << grad_diff << " of " << grad_max << "\n";
      CHECK(grad_diff <= 1e-5 * std::max(1.0, grad_max));
    }
  }
}
