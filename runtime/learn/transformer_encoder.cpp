// TRANSFORMER (DESIGN section 5): a triangle MLP and projection ("2 + 1"), a
// CLS token and self-attention layers over the N_max triangles (masked), a
// navigation encoder "4 + 2", the navigation query's cross-attention over
// every token of the last layer (CLS included), the output mixing.
#include <torch/torch.h>

#include "learn/attention.h"
#include "learn/encoder.h"
#include "learn/mlp.h"
#include "learn/packing.h"

namespace hexnav::learn {

namespace {

class TransformerEncoder : public Encoder {
 public:
  TransformerEncoder(const ModelConfig& c, Activation act) : m_config(c), m_act(act) {
    const int64_t D = c.d_model;
    m_triangle_encoder = register_module(
        "triangle_encoder", ProjectedMlp(c.triangle_features, c.tf_tri_mlp_width, c.tf_tri_mlp_layers, D, act));
    m_cls = register_parameter("cls", make_learned_tokens(1, D));
    m_self_attention = register_module("self_attention", torch::nn::ModuleList());
    for (int64_t i = 0; i < c.tf_layers; ++i) m_self_attention->push_back(AttentionBlock(D, c.tf_heads, act));
    m_nav_encoder = register_module("nav_encoder", Mlp(c.nav_features, c.tf_nav_mlp_width, c.tf_nav_mlp_layers, act));
    m_nav_down = register_module("nav_down", torch::nn::Linear(c.tf_nav_mlp_width, c.tf_nav_down_width));
    m_nav_out = register_module("nav_out", torch::nn::Linear(c.tf_nav_down_width, D));
    m_cross_attention = register_module("cross_attention", AttentionBlock(D, c.tf_cross_heads, act));
    m_mixing = register_module("mixing", Mlp(D, c.h_width, c.tf_mix_layers, act));
  }

  torch::Tensor forward(const ObsBatch& obs) override {
    torch::Tensor valid = obs.mask.to(torch::kBool);                      // [N, N_max]
    const int64_t N = obs.T.size(0), N_max = obs.T.size(1), F = obs.T.size(2), D = m_config.d_model;
    torch::Tensor tokens =                                               // [N, N_max, D]
        m_config.pack_slots
            ? on_rows(obs.T.reshape({N * N_max, F}), true_indices(valid),
                      [&](const torch::Tensor& rows) { return m_triangle_encoder(rows); })
                  .view({N, N_max, D})
            : m_triangle_encoder(obs.T);
    auto [x, x_valid] = prepend_token(m_cls, tokens, valid);              // [N, N_max+1, D], [N, N_max+1]
    for (const auto& layer : *m_self_attention) x = layer->as<AttentionBlock>()->forward(x, x, x_valid);

    torch::Tensor nav = linear(m_nav_out, activate(linear(m_nav_down, m_nav_encoder(obs.nav)), m_act));  // [N, D]
    torch::Tensor summary = m_cross_attention(nav.unsqueeze(1), x, x_valid).squeeze(1);   // [N, D]
    return m_mixing(summary);                                                              // [N, h_width]
  }

  int64_t output_width() const override { return m_config.h_width; }

 private:
  ModelConfig m_config;
  Activation m_act;
  ProjectedMlp m_triangle_encoder{nullptr};
  torch::Tensor m_cls;  // [1, D]
  torch::nn::ModuleList m_self_attention{nullptr};
  Mlp m_nav_encoder{nullptr};
  torch::nn::Linear m_nav_down{nullptr};  // the 2 layers down to D: Linear, act, Linear
  torch::nn::Linear m_nav_out{nullptr};
  AttentionBlock m_cross_attention{nullptr};
  Mlp m_mixing{nullptr};
};

}  // namespace

std::shared_ptr<Encoder> make_transformer_encoder(const ModelConfig& config, Activation act) {
  return std::make_shared<TransformerEncoder>(config, act);
}

}  // namespace hexnav::learn
