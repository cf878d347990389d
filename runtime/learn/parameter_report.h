#pragma once
// Parameter counts of an agent's networks, module by module (the paper's
// footnote 7 compares them across encoders). Builds the networks on the CPU.
#include <cstdint>
#include <string>
#include <vector>

#include "learn/model_config.h"

namespace hexnav::learn {

// Parameters of one sub-module, e.g. "actor.encoder.triangle_encoder".
struct ParameterCount {
  std::string module;
  int64_t count = 0;
};

struct ParameterReport {
  EncoderKind kind = EncoderKind::hex_pma;
  std::vector<ParameterCount> modules;  // the encoders' children and the heads, in registration order
  int64_t actor_encoder = 0;   // the actor's encoder
  int64_t actor_total = 0;     // actor: encoder + policy head
  int64_t critic_encoder = 0;  // the twin critics' shared encoder
  int64_t critic_total = 0;    // critic: shared encoder + both Q heads (the target copy not counted)
};

// The counts of the SacAgent networks of `kind` at `config`.
ParameterReport parameter_report(EncoderKind kind, const ModelConfig& config);

// A table, one line per module, then the totals.
std::string format_parameter_report(const ParameterReport& report);

}  // namespace hexnav::learn
