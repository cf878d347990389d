#pragma once
// Private to runtime/geom: exact predicates on double points, implemented in
// process.cpp (the one translation unit that includes CGAL).
#include <cstddef>

#include "core/vec2.h"
#include "geom/polygon.h"

namespace hexnav {

// +1 counter-clockwise, -1 clockwise, 0 collinear; exact for every finite input.
int exact_orientation(Vec2d a, Vec2d b, Vec2d c);

// What a sweep finds wrong with a polygon, in the terms of GEOS's rules.
enum class PolygonFault {
  none,          // valid
  crossing,      // two edges cross (at: near the crossing)
  self_touch,    // a ring meets itself at a vertex or runs along itself (at: there)
  hole_outside,  // ring `ring`, a hole, lies outside the shell (or the shell inside a hole)
  nested_hole,   // ring `ring`, a hole, lies inside another hole
  undecided,     // rings that touch one another, a ring of fewer than 3 distinct vertices: GEOS decides
};
struct PolygonCheck {
  PolygonFault fault = PolygonFault::undecided;
  Vec2d at{0, 0};
  std::size_t ring = 0;  // 0 = outer, 1.. = holes
};

// Checks a polygon against GEOS's validity rules in O(n log n): a polygon
// without holes whose ring CGAL's is_simple_2 (a sweep) finds simple is
// valid; otherwise the rings
// share no vertex, and the CDT of all their edges neither adds a vertex (a
// crossing) nor splits an edge (a vertex on an edge, an overlap), so they
// are disjoint simple curves; then the CDT's nesting levels put the shell
// outermost and every hole directly inside it. GEOS's own check costs
// O(n^2) on rings whose edges have overlapping bounding boxes (a star of
// long spikes), which its monotone-chain index cannot separate.
PolygonCheck check_polygon_by_sweep(const Polygon& polygon);


}  // namespace hexnav
