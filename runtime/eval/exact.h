#pragma once
// Private to runtime/eval: exact predicates over double points for the oracle
// planner. orientation_sign is a floating-point filter (Shewchuk's first
// error bound) with an exact fallback in exact_cgal.cpp; everything else there
// is exact rational arithmetic (CGAL's Gmpq), called only for the goal disc.
#include <cmath>
#include <memory>
#include <vector>

#include "core/vec2.h"

namespace hexnav::eval {

// Exact sign of orient(a, b, c) = (b - a) x (c - a), computed by CGAL; for
// the filter below when it cannot decide.
int exact_orientation_sign(Vec2d a, Vec2d b, Vec2d c);

// +1 counter-clockwise, -1 clockwise, 0 collinear; exact for every finite
// input. The double determinant decides whenever its magnitude exceeds the
// bound of Shewchuk's orient2d stage A (which assumes no underflow, hence
// the floor on the bound: below it the fallback decides).
inline int orientation_sign(Vec2d a, Vec2d b, Vec2d c) {
  const double detleft = (a.x - c.x) * (b.y - c.y);
  const double detright = (a.y - c.y) * (b.x - c.x);
  const double det = detleft - detright;
  const double detsum = std::fabs(detleft) + std::fabs(detright);
  constexpr double kErrBound = 3.3306690738754716e-16;  // (3 + 16 eps) eps, eps = 2^-53
  if (detsum > 1e-280) {
    const double bound = kErrBound * detsum;
    if (det > bound) return 1;
    if (det < -bound) return -1;
  } else if (detleft == 0 && detright == 0) {
    // Axis-parallel collinear triples land here often (maze and city
    // walls). A product of two differences is truly zero iff a factor is,
    // and a double difference x - y is zero iff x == y (gradual underflow).
    if ((a.x == c.x || b.y == c.y) && (a.y == c.y || b.x == c.x)) return 0;
  }
  return exact_orientation_sign(a, b, c);
}

// Sign of |a - b|^2 - r^2, exactly (r >= 0).
int compare_distance(Vec2d a, Vec2d b, double r);

// Sign of dist(p, [a, b])^2 - r^2, exactly (r >= 0).
int compare_segment_distance(Vec2d p, Vec2d a, Vec2d b, double r);

// Sign of (a1 - a0) . (b1 - b0), exactly.
int dot_sign(Vec2d a0, Vec2d a1, Vec2d b0, Vec2d b1);

// A point X = p0 + s (p1 - p0), strictly between p0 and p1, whose parameter
// s = u + v sqrt(w) has rational u, v, w (w >= 0): where a segment meets a
// circle. Its predicates are exact: the signs at p0 and p1 where they agree,
// an interval filter next, then rational arithmetic.
class QuadraticPoint {
 public:
  // The point where the segment from `from` to `centre` enters the closed
  // disc of radius r: s = 1 - r / |centre - from|. Requires |centre - from| > r.
  static QuadraticPoint radial(Vec2d from, Vec2d centre, double r);

  // The transversal crossings of the segment [e0, e1] with the circle
  // |X - centre| = r that lie strictly between e0 and e1 (0, 1 or 2 of
  // them; a tangent point is no crossing; crossings at e0 or e1 are left to
  // the caller, who knows the vertex there).
  static std::vector<QuadraticPoint> circle_crossings(Vec2d e0, Vec2d e1, Vec2d centre, double r);

  // Sign of orient(p, q, X), exact.
  int side(Vec2d p, Vec2d q) const;
  // X rounded to double (for lengths and pictures).
  Vec2d approx() const { return m_approx; }

  struct Impl;

 private:
  std::shared_ptr<const Impl> m_impl;
  Vec2d m_approx;
};

}  // namespace hexnav::eval
