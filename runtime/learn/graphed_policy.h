#pragma once
// The actor's deterministic action as a captured CUDA graph: deployment at a
// fixed batch (issue 31's latency target). The eager forward launches some
// hundreds of kernels from the host, each a few microseconds of host time at
// batch 1; a replay is one launch. Its input is copied into static tensors
// the graph reads; its output is a static tensor the graph writes, valid
// until the next call. The graph reads the agent's parameters where they
// live (DeviceAdam's flat buffers), so after the agent's updates it acts
// with the new weights; build it after loading a checkpoint.
// HEX-PMA's triangle tokens are pooled at a fixed capacity (static shapes):
// by default every slot of the observation (M x K_cell), so nothing is ever
// dropped and the action is the eager act()'s.
#include <memory>

#include "learn/sac.h"

namespace hexnav::learn {

class GraphedPolicy {
 public:
  // `agent` on a CUDA device; `tokens_per_observation` HEX-PMA's pool (0:
  // M x K_cell, every slot; otherwise 1 .. M x K_cell, the lowest-ranked
  // triangles dropped beyond it); `warmup_calls` eager calls on the capture
  // stream come before the capture (CUDA graphs' rule), each a real act.
  // Throws c10::Error where this build has no CUDA graphs, the agent is not
  // on CUDA, or its encoder packs slots with counts read on the host.
  explicit GraphedPolicy(SacAgent& agent, int64_t tokens_per_observation = 0, int warmup_calls = 2);
  ~GraphedPolicy();
  GraphedPolicy(const GraphedPolicy&) = delete;
  GraphedPolicy& operator=(const GraphedPolicy&) = delete;

  // tanh of the actor's mean for `obs` [N, action_dim] (the batch size and
  // shapes fixed by the first call; another is an error naming it).
  torch::Tensor act(const ObsBatch& obs);
  // Whether the graph has been captured (after warmup_calls calls).
  bool captured() const;
  // Whether `agent`'s forward can be captured: every encoder but HEX-ATTN
  // and TRANSFORMER packing their slots with counts read on the host
  // (ModelConfig::pack_slots; their dense path is capturable).
  static bool captures(const SacAgent& agent);

 private:
  struct Impl;
  std::unique_ptr<Impl> m_impl;
};

}  // namespace hexnav::learn
