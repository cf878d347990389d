// HEX-PMA (DESIGN section 5): triangle tokens, a masked PMA per cell, the
// cell-centre encoding, a masked PMA over the grid, the navigation query's
// cross-attention and the output mixing.
#include <torch/torch.h>

#include <algorithm>

#include "learn/attention.h"
#include "learn/encoder.h"
#include "learn/mlp.h"
#include "learn/packing.h"

namespace hexnav::learn {

namespace {

class HexPmaEncoder : public Encoder {
 public:
  HexPmaEncoder(const ModelConfig& c, Activation act) : m_config(c) {
    const int64_t D = c.d_model;
    m_triangle_encoder = register_module(
        "triangle_encoder", ProjectedMlp(c.triangle_features, c.hex_tri_mlp_width, c.hex_tri_mlp_layers, D, act));
    m_cell_pma = register_module("cell_pma", PoolingAttention(D, c.hex_cell_heads, c.hex_pma_tri_seeds, act));
    m_center_encoder = register_module("center_encoder", Mlp(2, D, c.hex_center_mlp_layers, act));
    m_grid_pma = register_module("grid_pma", PoolingAttention(D, c.hex_grid_heads, c.hex_pma_grid_seeds, act));
    m_nav_encoder = register_module(
        "nav_encoder", ProjectedMlp(c.nav_features, c.hex_nav_mlp_width, c.hex_nav_mlp_layers, D, act));
    m_cross_attention = register_module("cross_attention", AttentionBlock(D, c.hex_cross_heads, act));
    m_mixing = register_module("mixing", Mlp(D, c.h_width, c.hex_mix_layers, act));
  }

  torch::Tensor forward(const ObsBatch& obs) override {
    const int64_t N = obs.nav.size(0), M = m_config.M, K = m_config.K_cell, D = m_config.d_model;
    const int64_t S_tri = m_config.hex_pma_tri_seeds;
    torch::Tensor tri_valid = obs.tri_mask.to(torch::kBool);                           // [N, M, K]
    torch::Tensor cell_valid = obs.cell_mask.to(torch::kBool);                         // [N, M]

    torch::Tensor cells;                                                               // [N, M, S_tri, D]
    if (m_config.pack_slots && (obs.tokens_per_observation > 0 || obs.E.is_cuda())) {
      // the batch's tokens in one list: the triangle encoder on the list,
      // each cell's PMA over its own tokens in one fused attention (an empty
      // cell's output is the dense one's, masked in the grid PMA). A fixed
      // pool (static shapes: capturable) where the batch has one, else on
      // CUDA exactly the batch's tokens (their count read on the host)
      const int64_t capacity = obs.tokens_per_observation > 0 ? N * obs.tokens_per_observation
                                                              : std::max<int64_t>(1, tri_valid.sum().item<int64_t>());
      const PackedTokens p = obs.packed_features.defined() ? PackedTokens{obs.packed_features, obs.packed_offsets}
                                                           : pack_tokens(obs.E, tri_valid, capacity);
      torch::Tensor tokens = m_triangle_encoder(p.features);                           // [capacity, D]
      cells = m_cell_pma->forward_segments(tokens, p.offsets).view({N, M, S_tri, D});
    } else if (m_config.pack_slots) {
      // the CPU's exact counts (read on the host): the per-cell networks on
      // occupied cells and their triangles only, the cells padded to K slots
      // for the masked attention. An empty cell's PMA output is masked in
      // the grid PMA, so zero. The CPU's eager passes keep these numbers,
      // bit for bit those of the runs before the pool (the learning test's
      // fixed trajectory, test_learn_learns.cpp)
      const torch::Tensor cell_slots = tri_valid.reshape({N * M, K});                  // [N*M, K]
      const PackedCells p = pack_hex_cells(obs.E, cell_valid, cell_slots, D,
                                           [&](const torch::Tensor& rows) { return m_triangle_encoder(rows); });
      cells = scatter_rows(m_cell_pma(p.tokens, p.tri_valid), p.index, N * M).view({N, M, S_tri, D});
    } else {
      torch::Tensor tokens = m_triangle_encoder(obs.E).reshape({N * M, K, D});         // [N*M, K, D]
      cells = m_cell_pma(tokens, tri_valid.reshape({N * M, K})).view({N, M, S_tri, D});
    }
    cells = cells + m_center_encoder(obs.centers).unsqueeze(2);                       // [N, M, S_tri, D]
    torch::Tensor grid_valid = cell_valid.unsqueeze(2).expand({N, M, S_tri}).reshape({N, M * S_tri});
    torch::Tensor grid = m_grid_pma(cells.reshape({N, M * S_tri, D}), grid_valid);   // [N, S_grid, D]

    torch::Tensor query = m_nav_encoder(obs.nav).unsqueeze(1);                        // [N, 1, D]
    torch::Tensor all_valid = torch::ones({N, grid.size(1)}, cell_valid.options());   // [N, S_grid]
    torch::Tensor summary = m_cross_attention(query, grid, all_valid).squeeze(1);     // [N, D]
    return m_mixing(summary);                                                         // [N, h_width]
  }

  int64_t output_width() const override { return m_config.h_width; }

 private:
  ModelConfig m_config;
  ProjectedMlp m_triangle_encoder{nullptr};
  PoolingAttention m_cell_pma{nullptr};
  Mlp m_center_encoder{nullptr};
  PoolingAttention m_grid_pma{nullptr};
  ProjectedMlp m_nav_encoder{nullptr};
  AttentionBlock m_cross_attention{nullptr};
  Mlp m_mixing{nullptr};
};

}  // namespace

std::shared_ptr<Encoder> make_hex_pma_encoder(const ModelConfig& config, Activation act) {
  return std::make_shared<HexPmaEncoder>(config, act);
}

}  // namespace hexnav::learn
