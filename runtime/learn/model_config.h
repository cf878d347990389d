#pragma once
// Network sizes of the learner (DESIGN section 5, the paper's Table 5).
// Plain C++: the command line and the training loop include this header
// without LibTorch.
#include <cstdint>
#include <string>
#include <vector>

namespace hexnav::learn {

// The observation encoder ("base model") of an agent.
enum class EncoderKind {
  hex_pma,      // HEX: per-cell PMA, grid PMA, nav cross-attention
  hex_attn,     // HEX: per-cell CLS + self-attention, grid CLS + self-attention
  transformer,  // TRIS: CLS + self-attention over the flat triangle set
  impala,       // RASTER: two IMPALA CNNs, flatten
  impoola,      // RASTER: two IMPALA CNNs, global average pooling
};

// "hex-pma", "hex-attn", "transformer", "impala", "impoola".
std::string encoder_kind_name(EncoderKind kind);
// The inverse of encoder_kind_name; throws std::invalid_argument naming the
// value and the accepted names.
EncoderKind parse_encoder_kind(const std::string& name);
// Every kind, in the order above.
std::vector<EncoderKind> all_encoder_kinds();

// The observation kind an encoder reads: "hex", "tris" or "raster".
std::string observation_kind_of(EncoderKind kind);

// The hidden activation of a network: SiLU everywhere but the TRANSFORMER's
// critic, which uses ReLU (Table 5).
enum class Activation { silu, relu };

// The two sizes of DESIGN section 5.
enum class ModelSize {
  paper,  // Table 5
  small,  // tests and CPU runs: widths and head counts / 4 (at least 16 and 1), every MLP 2 layers
};

// "paper" / "small"; parse throws std::invalid_argument naming the value.
std::string model_size_name(ModelSize size);
ModelSize parse_model_size(const std::string& name);

// Every width, head count and layer count of the five encoders and the SAC
// heads, plus the observation dimensions they are built for. "An MLP of L
// layers at width W" is Linear(in -> W), L - 1 pre-LN residual layers and a
// final LayerNorm (mlp.h). Defaults are the paper size.
struct ModelConfig {
  // ---- observation dimensions (must match the simulator's EnvConfig) ----
  int64_t M = 24;        // HEX: cells kept per observation
  int64_t K_cell = 64;   // HEX: triangles kept per cell
  int64_t N_max = 256;   // TRIS: triangles kept per observation
  int64_t G = 64;        // RASTER: global map side, pixels
  int64_t P = 48;        // RASTER: local crop side, pixels
  int64_t triangle_features = 12;  // features per triangle (HEX and TRIS)
  int64_t nav_features = 7;        // navigation vector length
  int64_t raster_channels = 4;     // occupancy, SDF, agent, goal
  int64_t action_dim = 2;          // ego-frame action in [-1, 1]^2

  // ---- how the encoders compute (not a size: the results are the same) ----
  bool pack_slots = true;  // per-slot networks on occupied triangle slots and cells only (learn/packing.h);
                           // false: dense over every slot
  int64_t update_token_capacity = 0;  // HEX-PMA, packed: triangle tokens per observation that an update's
                                      // batch pools (ObsBatch::tokens_per_observation); 0 = exactly the
                                      // occupied ones (read on the host). > 0: static shapes, so a CUDA graph
                                      // captures the packed update; overflow is dropped and counted.
                                      // Acting and evaluation always pack exactly.

  // ---- shared widths ----
  int64_t h_width = 256;  // width of the encoder output h (the mixing MLP's width)
  int64_t d_model = 64;   // token width of every attention block (HEX, TRANSFORMER)

  // ---- HEX-PMA and HEX-ATTN ----
  int64_t hex_tri_mlp_width = 256;  // triangle encoder MLP width
  int64_t hex_tri_mlp_layers = 4;   // its layers; then Linear(width -> d_model)
  int64_t hex_center_mlp_layers = 2;  // cell-centre encoding: MLP of this many layers at d_model on (x, y)
  int64_t hex_cell_heads = 16;  // heads of the per-cell PMA (HEX-PMA) / per-cell self-attention (HEX-ATTN)
  int64_t hex_grid_heads = 4;   // heads of the grid PMA (HEX-PMA) / grid self-attention (HEX-ATTN)
  int64_t hex_pma_tri_seeds = 16;   // HEX-PMA: S_tri, seeds of the per-cell PMA
  int64_t hex_pma_grid_seeds = 8;   // HEX-PMA: S_grid, seeds of the grid PMA
  int64_t hex_attn_cell_layers = 2;  // HEX-ATTN: per-cell self-attention layers
  int64_t hex_attn_grid_layers = 2;  // HEX-ATTN: grid-level self-attention layers
  int64_t hex_nav_mlp_width = 256;   // navigation encoder MLP width; then Linear(width -> d_model)
  int64_t hex_nav_mlp_layers = 4;    // its layers
  int64_t hex_cross_heads = 8;       // heads of the nav-query cross-attention
  int64_t hex_mix_layers = 4;        // output mixing: MLP of this many layers at h_width

  // ---- TRANSFORMER ----
  int64_t tf_tri_mlp_width = 128;  // triangle MLP width; then Linear(width -> d_model) ("2 + 1")
  int64_t tf_tri_mlp_layers = 2;   // its layers
  int64_t tf_layers = 4;           // self-attention layers over CLS + N_max triangles
  int64_t tf_heads = 8;            // their heads
  int64_t tf_nav_mlp_width = 256;  // navigation MLP width ("4 + 2")
  int64_t tf_nav_mlp_layers = 4;   // its layers; then Linear(width -> tf_nav_down_width), act,
                                   // Linear(tf_nav_down_width -> d_model)
  int64_t tf_nav_down_width = 128;  // the middle width of the 2 layers down to d_model
  int64_t tf_cross_heads = 8;       // heads of the nav-query cross-attention
  int64_t tf_mix_layers = 4;        // output mixing: MLP of this many layers at h_width

  // ---- IMPALA / IMPOOLA ----
  std::vector<int64_t> cnn_channels = {16, 32, 32};  // output channels of the 3 stages
  int64_t cnn_blocks = 2;          // residual blocks per stage
  int64_t cnn_head_width = 256;    // Linear(-> this) after flatten / pooling, then the activation
  int64_t cnn_dec_layers = 1;      // Dec_loc and Dec_glob: MLP layers at h_width
  int64_t cnn_mix1_layers = 2;     // MLP_mix1 layers at h_width
  int64_t cnn_mix2_layers = 2;     // MLP_mix2 layers at h_width
  int64_t cnn_vec_layers = 4;      // MLP_vec (navigation) layers at h_width

  // ---- SAC heads (the same for every encoder) ----
  int64_t policy_width = 256;         // policy MLP width (on h)
  int64_t policy_layers = 2;          // its layers; then Linear -> mean and Linear -> log-std
  int64_t critic_action_width = 256;  // critic action encoder MLP width (on a)
  int64_t critic_action_layers = 2;   // its layers
  int64_t critic_mix_width = 256;     // critic mixing MLP width (on [h, enc(a)]); then Linear -> Q
  int64_t critic_mix_layers = 2;      // its layers
};

// The configuration of a size: `paper` is the struct's defaults; `small`
// divides every width and head count by 4 (widths at least 16, heads at
// least 1), sets every MLP to 2 layers (Dec keeps its 1) and uses M = 8,
// K_cell = 16, N_max = 64, G = P = 32. Seeds and attention/residual-block
// counts are not widths and stay.
ModelConfig model_config(ModelSize size);

// Throws std::invalid_argument naming the field and the rule it breaks
// (positive sizes, d_model divisible by every head count, 3 CNN stages).
void validate(const ModelConfig& config);

}  // namespace hexnav::learn
