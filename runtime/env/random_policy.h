#pragma once
// Scripted policies for tests, benchmarks and `hexnav rollout`, the same on
// host and device: a uniform random action from each environment's Philox
// stream, or straight toward the goal.
#include <cstdint>

#include "core/hd.h"
#include "core/rng.h"
#include "core/vec2.h"

namespace hexnav {

// Uniform in [-1, 1)^2, ego frame; stream = environment index, counter = step.
HEXNAV_HD Vec2 random_action(uint64_t seed, uint32_t env, uint32_t step) {
  const RngWords w = RngStream{seed, env}.draw(RngPurpose::policy_action, step, 0);
  return {2.0f * uniform01(w.w[0]) - 1.0f, 2.0f * uniform01(w.w[1]) - 1.0f};
}

// Full speed toward the goal (the ego frame's +x).
HEXNAV_HD Vec2 straight_action() { return {1.0f, 0.0f}; }

}  // namespace hexnav
