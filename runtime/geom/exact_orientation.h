#pragma once
// Private to runtime/geom: the exact orientation of three double points,
// implemented in process.cpp (the one translation unit that includes CGAL).
#include "core/vec2.h"

namespace hexnav {

// +1 counter-clockwise, -1 clockwise, 0 collinear; exact for every finite input.
int exact_orientation(Vec2d a, Vec2d b, Vec2d c);

}  // namespace hexnav
