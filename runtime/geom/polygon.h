#pragma once
#include <cstdint>
#include <vector>

#include "core/vec2.h"

namespace hexnav {

// A closed ring of vertices without the repeated closing vertex.
using Ring = std::vector<Vec2d>;

// An obstacle polygon with optional holes. After processing (process.h) the
// outer ring is counter-clockwise, holes clockwise, no repeated or collinear
// vertices, and every coordinate is exactly representable in float32.
struct Polygon {
  Ring outer;
  std::vector<Ring> holes;
};

// A triangle as the simulator stores it: float32, counter-clockwise.
struct Triangle {
  Vec2 a, b, c;
};

}  // namespace hexnav
