// HEX-ATTN (DESIGN section 5): triangle tokens; per cell a learned CLS token
// and self-attention layers, the cell's CLS output is its token; the
// cell-centre encoding; a global CLS token and self-attention layers over the
// cells; the navigation query's cross-attention over every token of the last
// layer (CLS included); the output mixing.
#include <torch/torch.h>

#include "learn/attention.h"
#include "learn/encoder.h"
#include "learn/mlp.h"
#include "learn/packing.h"

namespace hexnav::learn {

namespace {

class HexAttnEncoder : public Encoder {
 public:
  HexAttnEncoder(const ModelConfig& c, Activation act) : m_config(c) {
    const int64_t D = c.d_model;
    m_triangle_encoder = register_module(
        "triangle_encoder", ProjectedMlp(c.triangle_features, c.hex_tri_mlp_width, c.hex_tri_mlp_layers, D, act));
    m_cell_cls = register_parameter("cell_cls", make_learned_tokens(1, D));
    m_cell_attention = register_module("cell_attention", torch::nn::ModuleList());
    for (int64_t i = 0; i < c.hex_attn_cell_layers; ++i)
      m_cell_attention->push_back(AttentionBlock(D, c.hex_cell_heads, act));
    m_center_encoder = register_module("center_encoder", Mlp(2, D, c.hex_center_mlp_layers, act));
    m_grid_cls = register_parameter("grid_cls", make_learned_tokens(1, D));
    m_grid_attention = register_module("grid_attention", torch::nn::ModuleList());
    for (int64_t i = 0; i < c.hex_attn_grid_layers; ++i)
      m_grid_attention->push_back(AttentionBlock(D, c.hex_grid_heads, act));
    m_nav_encoder = register_module(
        "nav_encoder", ProjectedMlp(c.nav_features, c.hex_nav_mlp_width, c.hex_nav_mlp_layers, D, act));
    m_cross_attention = register_module("cross_attention", AttentionBlock(D, c.hex_cross_heads, act));
    m_mixing = register_module("mixing", Mlp(D, c.h_width, c.hex_mix_layers, act));
  }

  torch::Tensor forward(const ObsBatch& obs) override {
    const int64_t N = obs.nav.size(0), M = m_config.M, K = m_config.K_cell, D = m_config.d_model;
    torch::Tensor tri_valid = obs.tri_mask.to(torch::kBool).reshape({N * M, K});  // [N*M, K]
    torch::Tensor cell_valid = obs.cell_mask.to(torch::kBool);                    // [N, M]

    torch::Tensor cells;                                                            // [N, M, D] (CLS outputs)
    if (m_config.pack_slots) {
      // the per-cell networks on occupied cells and their triangles only;
      // an empty cell's CLS output is masked at the grid level, so zero
      const PackedCells p = pack_hex_cells(obs.E, cell_valid, tri_valid, D,
                                           [&](const torch::Tensor& rows) { return m_triangle_encoder(rows); });
      auto [x, x_valid] = prepend_token(m_cell_cls, p.tokens, p.tri_valid);      // [C, K+1, D], [C, K+1]
      x = self_attention(m_cell_attention, x, x_valid);
      cells = scatter_rows(x.select(1, 0), p.index, N * M).view({N, M, D});
    } else {
      torch::Tensor tokens = m_triangle_encoder(obs.E).reshape({N * M, K, D});    // [N*M, K, D]
      auto [x, x_valid] = prepend_token(m_cell_cls, tokens, tri_valid);           // [N*M, K+1, D], [N*M, K+1]
      x = self_attention(m_cell_attention, x, x_valid);
      cells = x.select(1, 0).view({N, M, D});
    }
    cells = cells + m_center_encoder(obs.centers);                                 // [N, M, D]

    auto [g, g_valid] = prepend_token(m_grid_cls, cells, cell_valid);             // [N, M+1, D], [N, M+1]
    g = self_attention(m_grid_attention, g, g_valid);

    torch::Tensor query = m_nav_encoder(obs.nav).unsqueeze(1);                    // [N, 1, D]
    torch::Tensor summary = m_cross_attention(query, g, g_valid).squeeze(1);      // [N, D]
    return m_mixing(summary);                                                     // [N, h_width]
  }

  int64_t output_width() const override { return m_config.h_width; }

 private:
  // MAB(X, X) layers in turn; x [B, S, D], valid [B, S] -> [B, S, D].
  static torch::Tensor self_attention(torch::nn::ModuleList& layers, torch::Tensor x, const torch::Tensor& valid) {
    for (const auto& layer : *layers) x = layer->as<AttentionBlock>()->forward(x, x, valid);
    return x;
  }

  ModelConfig m_config;
  ProjectedMlp m_triangle_encoder{nullptr};
  torch::Tensor m_cell_cls;  // [1, D]
  torch::nn::ModuleList m_cell_attention{nullptr};
  Mlp m_center_encoder{nullptr};
  torch::Tensor m_grid_cls;  // [1, D]
  torch::nn::ModuleList m_grid_attention{nullptr};
  ProjectedMlp m_nav_encoder{nullptr};
  AttentionBlock m_cross_attention{nullptr};
  Mlp m_mixing{nullptr};
};

}  // namespace

std::shared_ptr<Encoder> make_hex_attn_encoder(const ModelConfig& config, Activation act) {
  return std::make_shared<HexAttnEncoder>(config, act);
}

}  // namespace hexnav::learn
