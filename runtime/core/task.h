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

}  // namespace hexnav
