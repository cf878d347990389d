#pragma once
// The counter-based RNG: Philox4x32-10 from Random123, so one call gives the
// same numbers on host and device and draws never depend on execution order.
//
// Key and counter layout (DESIGN section 7):
//   key     = { seed bits 0..31, stream }       stream: the environment index
//                                                (or another documented stream id)
//   counter = { purpose, a, b, seed bits 32..63 }
// `purpose` names what a draw is for (RngPurpose); `a` and `b` index it, e.g.
// the episode number and the rejection-sampling try. Each call returns four
// independent 32-bit words.
#include <cstdint>

#include "core/hd.h"

#if defined(__CUDACC__)
#include <Random123/features/compilerfeatures.h>
#endif
#include <Random123/philox.h>

namespace hexnav {

enum class RngPurpose : uint32_t {
  reset_map = 1,         // a: episode, b: 0
  reset_difficulty = 2,  // a: episode, b: 0
  reset_start = 3,       // a: episode, b: try
  reset_goal = 4,        // a: episode, b: try
  reset_constraint = 5,  // a: episode, b: 0 (line-of-sight and periphery coins)
  policy_action = 16,    // a: step, b: 0 (random policies, benchmarks)
  stats_sample = 32,     // a: map seed, b: sample (hexnav maps stats)
  generator = 64,        // map generators: a, b chosen by the generator
  user = 1024,           // first purpose free for callers
};

struct RngWords {
  uint32_t w[4];
};

HEXNAV_HD RngWords philox_4x32_10(uint32_t k0, uint32_t k1, uint32_t c0, uint32_t c1, uint32_t c2,
                              uint32_t c3) {
  r123::Philox4x32 rng;
  const r123::Philox4x32::key_type key = {{k0, k1}};
  const r123::Philox4x32::ctr_type ctr = {{c0, c1, c2, c3}};
  const r123::Philox4x32::ctr_type out = rng(ctr, key);
  return {{out.v[0], out.v[1], out.v[2], out.v[3]}};
}

// One stream of the layout above.
struct RngStream {
  uint64_t seed = 0;
  uint32_t stream = 0;

  HEXNAV_HD RngWords draw(RngPurpose purpose, uint32_t a, uint32_t b) const {
    return philox_4x32_10(uint32_t(seed), stream, uint32_t(purpose), a, b, uint32_t(seed >> 32));
  }
};

// A uniform float in [0, 1) with 24 random bits: exact, the same everywhere.
HEXNAV_HD float uniform01(uint32_t w) { return float(w >> 8) * (1.0f / 16777216.0f); }

// A uniform integer in [0, n) for n >= 1, by 64-bit multiply-shift (Lemire);
// its bias is below n / 2^32.
HEXNAV_HD uint32_t uniform_below(uint32_t w, uint32_t n) {
  return uint32_t((uint64_t(w) * uint64_t(n)) >> 32);
}

}  // namespace hexnav
