#pragma once
// Geometric predicates shared by every backend. Inputs are float32 (as the
// simulator stores them); orientations are evaluated in double, whose
// products of float differences are exact for the coordinates hexnav allows
// in all but pathological cases, and identical on host and device.
#include "core/hd.h"
#include "core/vec2.h"

namespace hexnav {

// Twice the signed area of (a, b, c): > 0 counter-clockwise, < 0 clockwise, 0 collinear.
HEXNAV_HD double orient2d(Vec2 a, Vec2 b, Vec2 c) {
  const double abx = double(b.x) - double(a.x), aby = double(b.y) - double(a.y);
  const double acx = double(c.x) - double(a.x), acy = double(c.y) - double(a.y);
  return abx * acy - aby * acx;
}

HEXNAV_HD int sign_of(double v) { return (v > 0) - (v < 0); }

// p lies in the axis-aligned box spanned by a and b (closed).
HEXNAV_HD bool in_box(Vec2 p, Vec2 a, Vec2 b) {
  const float lox = a.x < b.x ? a.x : b.x, hix = a.x < b.x ? b.x : a.x;
  const float loy = a.y < b.y ? a.y : b.y, hiy = a.y < b.y ? b.y : a.y;
  return p.x >= lox && p.x <= hix && p.y >= loy && p.y <= hiy;
}

// Closed segments [p, q] and [a, b] share at least one point (touching and
// collinear overlap included).
HEXNAV_HD bool segments_intersect(Vec2 p, Vec2 q, Vec2 a, Vec2 b) {
  const int o1 = sign_of(orient2d(p, q, a));
  const int o2 = sign_of(orient2d(p, q, b));
  const int o3 = sign_of(orient2d(a, b, p));
  const int o4 = sign_of(orient2d(a, b, q));
  if (o1 * o2 < 0 && o3 * o4 < 0) return true;
  if (o1 == 0 && in_box(a, p, q)) return true;
  if (o2 == 0 && in_box(b, p, q)) return true;
  if (o3 == 0 && in_box(p, a, b)) return true;
  if (o4 == 0 && in_box(q, a, b)) return true;
  return false;
}

// p lies in the closed triangle (a, b, c) of either orientation. A degenerate
// (collinear) triangle has no interior: the point must lie on one of its edges.
HEXNAV_HD bool point_in_triangle(Vec2 p, Vec2 a, Vec2 b, Vec2 c) {
  const int s = sign_of(orient2d(a, b, c));
  if (s == 0) {
    return (sign_of(orient2d(a, b, p)) == 0 && in_box(p, a, b)) ||
           (sign_of(orient2d(b, c, p)) == 0 && in_box(p, b, c)) ||
           (sign_of(orient2d(c, a, p)) == 0 && in_box(p, c, a));
  }
  return sign_of(orient2d(a, b, p)) * s >= 0 && sign_of(orient2d(b, c, p)) * s >= 0 &&
         sign_of(orient2d(c, a, p)) * s >= 0;
}

// The closed segment [p, q] meets the closed triangle (a, b, c): its interior
// or its boundary. This is the blocked test of DESIGN section 2.
HEXNAV_HD bool segment_meets_triangle(Vec2 p, Vec2 q, Vec2 a, Vec2 b, Vec2 c) {
  return point_in_triangle(p, a, b, c) || segments_intersect(p, q, a, b) ||
         segments_intersect(p, q, b, c) || segments_intersect(p, q, c, a);
}

// The closed segment [p, q] stays inside the closed domain D = [0,1]^2. D is
// convex, so both endpoints inside suffice; touching the border is allowed.
HEXNAV_HD bool point_inside_domain(Vec2 p) {
  return p.x >= 0.0f && p.x <= 1.0f && p.y >= 0.0f && p.y <= 1.0f;
}
HEXNAV_HD bool segment_inside_domain(Vec2 p, Vec2 q) {
  return point_inside_domain(p) && point_inside_domain(q);
}

// Signed area in float32 (positive for counter-clockwise), the value that the
// observation features and the per-cell ranking use.
HEXNAV_HD float triangle_signed_area(Vec2 a, Vec2 b, Vec2 c) {
  return 0.5f * ((b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x));
}

// Centroid ((a + b) + c) / 3 in float32, in this order of operations.
HEXNAV_HD Vec2 triangle_centroid(Vec2 a, Vec2 b, Vec2 c) {
  return {((a.x + b.x) + c.x) / 3.0f, ((a.y + b.y) + c.y) / 3.0f};
}

}  // namespace hexnav
