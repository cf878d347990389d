#include "learn/model_config.h"

#include <algorithm>
#include <stdexcept>

namespace hexnav::learn {

std::string encoder_kind_name(EncoderKind kind) {
  switch (kind) {
    case EncoderKind::hex_pma: return "hex-pma";
    case EncoderKind::hex_attn: return "hex-attn";
    case EncoderKind::transformer: return "transformer";
    case EncoderKind::impala: return "impala";
    case EncoderKind::impoola: return "impoola";
  }
  throw std::invalid_argument("encoder_kind_name: unknown EncoderKind " + std::to_string(int(kind)));
}

std::vector<EncoderKind> all_encoder_kinds() {
  return {EncoderKind::hex_pma, EncoderKind::hex_attn, EncoderKind::transformer, EncoderKind::impala,
          EncoderKind::impoola};
}

EncoderKind parse_encoder_kind(const std::string& name) {
  for (EncoderKind kind : all_encoder_kinds())
    if (encoder_kind_name(kind) == name) return kind;
  throw std::invalid_argument("encoder kind '" + name +
                              "' is not one of hex-pma, hex-attn, transformer, impala, impoola");
}

std::string observation_kind_of(EncoderKind kind) {
  switch (kind) {
    case EncoderKind::hex_pma:
    case EncoderKind::hex_attn: return "hex";
    case EncoderKind::transformer: return "tris";
    case EncoderKind::impala:
    case EncoderKind::impoola: return "raster";
  }
  throw std::invalid_argument("observation_kind_of: unknown EncoderKind " + std::to_string(int(kind)));
}

std::string model_size_name(ModelSize size) { return size == ModelSize::paper ? "paper" : "small"; }

ModelSize parse_model_size(const std::string& name) {
  if (name == "paper") return ModelSize::paper;
  if (name == "small") return ModelSize::small;
  throw std::invalid_argument("model size '" + name + "' is not one of paper, small");
}

ModelConfig model_config(ModelSize size) {
  ModelConfig c;
  if (size == ModelSize::paper) return c;
  auto width = [](int64_t w) { return std::max<int64_t>(16, w / 4); };
  auto heads = [](int64_t h) { return std::max<int64_t>(1, h / 4); };
  c.M = 8;
  c.K_cell = 16;
  c.N_max = 64;
  c.G = 32;
  c.P = 32;
  c.h_width = width(c.h_width);
  c.d_model = width(c.d_model);
  c.hex_tri_mlp_width = width(c.hex_tri_mlp_width);
  c.hex_cell_heads = heads(c.hex_cell_heads);
  c.hex_grid_heads = heads(c.hex_grid_heads);
  c.hex_nav_mlp_width = width(c.hex_nav_mlp_width);
  c.hex_cross_heads = heads(c.hex_cross_heads);
  c.tf_tri_mlp_width = width(c.tf_tri_mlp_width);
  c.tf_heads = heads(c.tf_heads);
  c.tf_nav_mlp_width = width(c.tf_nav_mlp_width);
  c.tf_nav_down_width = width(c.tf_nav_down_width);
  c.tf_cross_heads = heads(c.tf_cross_heads);
  for (int64_t& ch : c.cnn_channels) ch = width(ch);
  c.cnn_head_width = width(c.cnn_head_width);
  c.policy_width = width(c.policy_width);
  c.critic_action_width = width(c.critic_action_width);
  c.critic_mix_width = width(c.critic_mix_width);
  // Every MLP 2 layers; Dec stays at its single layer (2 would grow it).
  for (int64_t* layers : {&c.hex_tri_mlp_layers, &c.hex_center_mlp_layers, &c.hex_nav_mlp_layers, &c.hex_mix_layers,
                          &c.tf_tri_mlp_layers, &c.tf_nav_mlp_layers, &c.tf_mix_layers, &c.cnn_mix1_layers,
                          &c.cnn_mix2_layers, &c.cnn_vec_layers, &c.policy_layers, &c.critic_action_layers,
                          &c.critic_mix_layers})
    *layers = 2;
  return c;
}

void validate(const ModelConfig& c) {
  auto positive = [](const char* name, int64_t v) {
    if (v < 1) throw std::invalid_argument(std::string("ModelConfig.") + name + " = " + std::to_string(v) +
                                           " must be at least 1");
  };
  positive("M", c.M);
  positive("K_cell", c.K_cell);
  positive("N_max", c.N_max);
  positive("G", c.G);
  positive("P", c.P);
  positive("triangle_features", c.triangle_features);
  positive("nav_features", c.nav_features);
  positive("raster_channels", c.raster_channels);
  positive("action_dim", c.action_dim);
  positive("h_width", c.h_width);
  positive("d_model", c.d_model);
  positive("hex_tri_mlp_width", c.hex_tri_mlp_width);
  positive("hex_tri_mlp_layers", c.hex_tri_mlp_layers);
  positive("hex_center_mlp_layers", c.hex_center_mlp_layers);
  positive("hex_pma_tri_seeds", c.hex_pma_tri_seeds);
  positive("hex_pma_grid_seeds", c.hex_pma_grid_seeds);
  positive("hex_attn_cell_layers", c.hex_attn_cell_layers);
  positive("hex_attn_grid_layers", c.hex_attn_grid_layers);
  positive("hex_nav_mlp_width", c.hex_nav_mlp_width);
  positive("hex_nav_mlp_layers", c.hex_nav_mlp_layers);
  positive("hex_mix_layers", c.hex_mix_layers);
  positive("tf_tri_mlp_width", c.tf_tri_mlp_width);
  positive("tf_tri_mlp_layers", c.tf_tri_mlp_layers);
  positive("tf_layers", c.tf_layers);
  positive("tf_nav_mlp_width", c.tf_nav_mlp_width);
  positive("tf_nav_mlp_layers", c.tf_nav_mlp_layers);
  positive("tf_nav_down_width", c.tf_nav_down_width);
  positive("tf_mix_layers", c.tf_mix_layers);
  positive("cnn_blocks", c.cnn_blocks);
  positive("cnn_head_width", c.cnn_head_width);
  positive("cnn_dec_layers", c.cnn_dec_layers);
  positive("cnn_mix1_layers", c.cnn_mix1_layers);
  positive("cnn_mix2_layers", c.cnn_mix2_layers);
  positive("cnn_vec_layers", c.cnn_vec_layers);
  positive("policy_width", c.policy_width);
  positive("policy_layers", c.policy_layers);
  positive("critic_action_width", c.critic_action_width);
  positive("critic_action_layers", c.critic_action_layers);
  positive("critic_mix_width", c.critic_mix_width);
  positive("critic_mix_layers", c.critic_mix_layers);
  if (c.cnn_channels.size() != 3)
    throw std::invalid_argument("ModelConfig.cnn_channels has " + std::to_string(c.cnn_channels.size()) +
                                " stages; the IMPALA CNN has 3");
  for (int64_t ch : c.cnn_channels) positive("cnn_channels[i]", ch);
  auto divides = [&](const char* name, int64_t heads) {
    positive(name, heads);
    if (c.d_model % heads != 0)
      throw std::invalid_argument(std::string("ModelConfig.") + name + " = " + std::to_string(heads) +
                                  " does not divide d_model = " + std::to_string(c.d_model));
  };
  divides("hex_cell_heads", c.hex_cell_heads);
  divides("hex_grid_heads", c.hex_grid_heads);
  divides("hex_cross_heads", c.hex_cross_heads);
  divides("tf_heads", c.tf_heads);
  divides("tf_cross_heads", c.tf_cross_heads);
  if (c.update_token_capacity < 0 || c.update_token_capacity > c.M * c.K_cell)
    throw std::invalid_argument("ModelConfig.update_token_capacity = " + std::to_string(c.update_token_capacity) +
                                " must be 0 (exact) or 1 to M x K_cell = " + std::to_string(c.M * c.K_cell) +
                                " tokens per observation");
}

}  // namespace hexnav::learn
