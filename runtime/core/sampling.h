#pragma once
// Uniform sampling of free space (area-weighted triangle, then a uniform
// barycentric point): one formula for the reset sampler of every backend and
// for the statistics of `hexnav maps stats`.
#include <cstdint>

#include "core/hd.h"
#include "core/vec2.h"

namespace hexnav {

// The first index i in [0, n) with u < cdf[i] (cdf ascending, cdf[n-1] = 1,
// u in [0, 1)); binary search, n >= 1.
HEXNAV_HD int32_t pick_by_cdf(const float* cdf, int32_t n, float u) {
  int32_t lo = 0, hi = n - 1;
  while (lo < hi) {
    const int32_t mid = (lo + hi) / 2;
    if (u < cdf[mid]) {
      hi = mid;
    } else {
      lo = mid + 1;
    }
  }
  return lo;
}

// A uniform point of triangle (a, b, c) from two uniforms in [0, 1): fold
// the unit square onto the unit triangle.
HEXNAV_HD Vec2 point_in_triangle_at(Vec2 a, Vec2 b, Vec2 c, float u, float v) {
  if (u + v > 1.0f) {
    u = 1.0f - u;
    v = 1.0f - v;
  }
  return {a.x + u * (b.x - a.x) + v * (c.x - a.x), a.y + u * (b.y - a.y) + v * (c.y - a.y)};
}

}  // namespace hexnav
