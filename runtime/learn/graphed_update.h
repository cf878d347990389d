#pragma once
// One SAC update as a captured CUDA graph (DESIGN section 5, issue 18): the
// forward and backward passes of critics, actor and temperature, the three
// DeviceAdam steps and the Polyak update are captured once and replayed,
// one launch instead of some thousands. Its inputs (batch and noise) are
// copied into static tensors the graph reads; its UpdateStats are static
// tensors the graph writes, valid until the next call. A capture reads
// nothing on the host: the agent's encoders must be dense
// (ModelConfig::pack_slots off) or HEX-PMA's packed tokens in a fixed pool
// (ModelConfig::update_token_capacity > 0), and it has no gradient reducer
// (the collectives stay eager).
// Replays compute what SacAgent::update computes eagerly, on the same noise.
#include <memory>

#include "learn/sac.h"

namespace hexnav::learn {

// Whether this build can capture (hexnav_learn built against a CUDA LibTorch).
bool cuda_graphs_built();

class GraphedUpdate {
 public:
  // `agent` on a CUDA device; `warmup_updates` eager updates on the capture
  // stream come before the capture (CUDA graphs' rule), each a real update.
  // Throws c10::Error where this build has no CUDA graphs or the agent is
  // not on CUDA or packs its slots.
  explicit GraphedUpdate(SacAgent& agent, int warmup_updates = 3);
  ~GraphedUpdate();
  GraphedUpdate(const GraphedUpdate&) = delete;
  GraphedUpdate& operator=(const GraphedUpdate&) = delete;

  // One update of the agent on `batch` and `noise` (shapes fixed by the first
  // call; another shape is an error naming it).
  UpdateStats update(const Batch& batch, const UpdateNoise& noise);
  // Whether the graph has been captured (after warmup_updates calls).
  bool captured() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> m_impl;
};

}  // namespace hexnav::learn
