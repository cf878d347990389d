#pragma once
// The "base model" interface (DESIGN section 5): an observation batch of one
// kind -> h [N, h_width]. One file per encoder (hex_pma_encoder.cpp,
// hex_attn_encoder.cpp, transformer_encoder.cpp, cnn_encoder.cpp), built by
// make_encoder.
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <torch/nn/module.h>
#include <torch/types.h>

#include "learn/model_config.h"

namespace hexnav::learn {

// The tensors of one observation batch, named as in the simulator's
// observation_layout ("obs/E" -> E, ...). Only the fields of the encoder's
// kind are read; the others stay undefined. Masks may be uint8 (0/1, as the
// simulator writes them) or bool. All on one device.
struct ObsBatch {
  // HEX
  torch::Tensor E;          // [N, M, K_cell, 12] float32, triangle features
  torch::Tensor tri_mask;   // [N, M, K_cell] uint8, 1 = triangle present
  torch::Tensor centers;    // [N, M, 2] float32, ego-frame cell centres / s
  torch::Tensor cell_mask;  // [N, M] uint8, 1 = cell present
  // TRIS
  torch::Tensor T;          // [N, N_max, 12] float32, triangle features
  torch::Tensor mask;       // [N, N_max] uint8, 1 = triangle present
  // RASTER
  torch::Tensor global;     // [N, 4, G, G] float32, world-aligned map
  torch::Tensor local;      // [N, 4, P, P] float32, ego crop
  // every kind
  torch::Tensor nav;        // [N, 7] float32, navigation vector
  // How HEX-PMA's packed triangle tokens are pooled (learn/packing.h): 0 =
  // exactly the occupied slots (a count read on the host: eager only); > 0 =
  // a fixed pool of N x this many tokens (static shapes, capturable; where
  // the batch holds more, the lowest-ranked triangles are dropped).
  int64_t tokens_per_observation = 0;
  // That pool packed once for all of an update's passes over the batch
  // (learn/packing.h's pack_tokens of E and tri_mask; SacAgent::update sets
  // them); undefined: each pass packs. No other function of an ObsBatch
  // carries them over: they are E's and tri_mask's as they are now.
  torch::Tensor packed_features, packed_offsets;

  int64_t batch_size() const { return nav.size(0); }
  // Every observation field with its name ("E", "tri_mask", ..., "nav"),
  // defined or not, in one fixed order.
  std::vector<std::pair<const char*, torch::Tensor*>> fields();
  // Every defined field moved to `device` (a copy only where it is elsewhere).
  ObsBatch to(torch::Device device) const;
  // Rows `index` ([n] int64) of every defined field.
  ObsBatch index_select(const torch::Tensor& index) const;
};

// The observation tensors of `tensors` (as_tensors(env): "obs/E", "obs/nav",
// ...) in an ObsBatch, aliasing them; other names are ignored.
ObsBatch obs_batch_from(const std::map<std::string, torch::Tensor>& tensors);

// `obs` with all its geometry zeroed, only the navigation vector kept: what
// a control run's networks see. Masks and cell centres go too: HEX's cell
// occupancy alone tells where the obstacles are (tests/learn/
// test_learn_probe.cpp: line of sight from it at 0.86 accuracy).
ObsBatch zero_geometry(ObsBatch obs);

// Checks that `obs` holds the fields of `kind`'s observation with the shapes
// of `config`; throws c10::Error naming the field and its actual shape.
void check_obs_batch(const ObsBatch& obs, EncoderKind kind, const ModelConfig& config);

// An observation encoder. forward reads the ObsBatch fields of its kind.
class Encoder : public torch::nn::Module {
 public:
  // obs -> h [N, output_width()].
  virtual torch::Tensor forward(const ObsBatch& obs) = 0;
  virtual int64_t output_width() const = 0;
};

// The encoder `kind` at the sizes of `config`, with hidden activation `act`
// (SiLU; ReLU for the TRANSFORMER critic). Validates `config`.
std::shared_ptr<Encoder> make_encoder(EncoderKind kind, const ModelConfig& config, Activation act);

// One constructor per encoder file.
std::shared_ptr<Encoder> make_hex_pma_encoder(const ModelConfig& config, Activation act);
std::shared_ptr<Encoder> make_hex_attn_encoder(const ModelConfig& config, Activation act);
std::shared_ptr<Encoder> make_transformer_encoder(const ModelConfig& config, Activation act);
// pooling_flatten: true = IMPALA (flatten), false = IMPOOLA (global average pooling).
std::shared_ptr<Encoder> make_cnn_encoder(const ModelConfig& config, Activation act, bool pooling_flatten);

}  // namespace hexnav::learn
