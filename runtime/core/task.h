#pragma once
// The task's constants (DESIGN section 2), read by the map check (the
// sampler's clearance), the observations (the goal marker) and the step.
#include <cstdint>

namespace hexnav {

struct TaskConfig {
  float alpha = 0.03f;    // step length per unit action, world units
  float epsilon = 0.03f;  // goal radius, world units
  int32_t t_max = 256;    // steps before truncation
};

// The clearance in world units that the reset sampler keeps from obstacles
// and from the border of D: alpha / 4 (DESIGN section 2).
inline float sampler_clearance(const TaskConfig& task) { return task.alpha / 4.0f; }

// The default task's sampler clearance, as the map check (make_map) and
// prepare_map take it unless given another.
constexpr double kDefaultSamplerClearance = 0.0075;
static_assert(float(kDefaultSamplerClearance) == TaskConfig{}.alpha / 4.0f,
              "kDefaultSamplerClearance is the default alpha / 4");

}  // namespace hexnav
