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

// Closed segments [p, q] and [a, b] share at least one point, from the signs
// o1 = orient(p, q, a), o2 = orient(p, q, b), o3 = orient(a, b, p) and
// o4 = orient(a, b, q) (touching and collinear overlap included).
HEXNAV_HD bool segments_intersect_by_signs(int o1, int o2, int o3, int o4, Vec2 p, Vec2 q, Vec2 a, Vec2 b) {
  if (o1 * o2 < 0 && o3 * o4 < 0) return true;
  if (o1 == 0 && in_box(a, p, q)) return true;
  if (o2 == 0 && in_box(b, p, q)) return true;
  if (o3 == 0 && in_box(p, a, b)) return true;
  if (o4 == 0 && in_box(q, a, b)) return true;
  return false;
}

HEXNAV_HD bool segments_intersect(Vec2 p, Vec2 q, Vec2 a, Vec2 b) {
  return segments_intersect_by_signs(sign_of(orient2d(p, q, a)), sign_of(orient2d(p, q, b)),
                                     sign_of(orient2d(a, b, p)), sign_of(orient2d(a, b, q)), p, q, a, b);
}

// p lies in the closed triangle (a, b, c) of either orientation, from the
// signs s = orient(a, b, c), sab = orient(a, b, p), sbc = orient(b, c, p)
// and sca = orient(c, a, p). A degenerate (collinear) triangle has no
// interior: the point must lie on one of its edges.
HEXNAV_HD bool point_in_triangle_by_signs(int s, int sab, int sbc, int sca, Vec2 p, Vec2 a, Vec2 b, Vec2 c) {
  if (s == 0) {
    return (sab == 0 && in_box(p, a, b)) || (sbc == 0 && in_box(p, b, c)) || (sca == 0 && in_box(p, c, a));
  }
  return sab * s >= 0 && sbc * s >= 0 && sca * s >= 0;
}

HEXNAV_HD bool point_in_triangle(Vec2 p, Vec2 a, Vec2 b, Vec2 c) {
  return point_in_triangle_by_signs(sign_of(orient2d(a, b, c)), sign_of(orient2d(a, b, p)),
                                    sign_of(orient2d(b, c, p)), sign_of(orient2d(c, a, p)), p, a, b, c);
}

// The axis-aligned bounding box of a triangle.
struct TriangleBox {
  float xlo, xhi, ylo, yhi;
};

HEXNAV_HD float min3(float a, float b, float c) { return a < b ? (a < c ? a : c) : (b < c ? b : c); }
HEXNAV_HD float max3(float a, float b, float c) { return a > b ? (a > c ? a : c) : (b > c ? b : c); }

HEXNAV_HD TriangleBox triangle_box(Vec2 a, Vec2 b, Vec2 c) {
  return {min3(a.x, b.x, c.x), max3(a.x, b.x, c.x), min3(a.y, b.y, c.y), max3(a.y, b.y, c.y)};
}

// The bounding boxes of segment [p, q] and triangle (a, b, c) are disjoint,
// so the two share no point (comparisons only: exact). Compared corner by
// corner rather than through triangle_box: the short-circuit keeps the CUDA
// reset kernel at 92 registers (121 through the box, one block fewer per SM).
HEXNAV_HD bool boxes_apart(Vec2 p, Vec2 q, Vec2 a, Vec2 b, Vec2 c) {
  const float sx0 = p.x < q.x ? p.x : q.x, sx1 = p.x < q.x ? q.x : p.x;
  const float sy0 = p.y < q.y ? p.y : q.y, sy1 = p.y < q.y ? q.y : p.y;
  return (sx1 < a.x && sx1 < b.x && sx1 < c.x) || (sx0 > a.x && sx0 > b.x && sx0 > c.x) ||
         (sy1 < a.y && sy1 < b.y && sy1 < c.y) || (sy0 > a.y && sy0 > b.y && sy0 > c.y);
}

// The closed segment [p, q] meets the closed triangle (a, b, c): its interior
// or its boundary. This is the blocked test of DESIGN section 2: p in the
// triangle, or [p, q] meets one of its edges. Two exact shortcuts decide
// the common cases first: disjoint bounding boxes, and all three corners
// strictly on one side of the line pq (then neither p, a point of that
// line, lies in the triangle, nor does the segment meet an edge). The rest
// evaluates each orientation once: 10, not the 16 of the separate tests,
// with the same arguments in the same order, so the same values.
HEXNAV_HD bool segment_meets_triangle(Vec2 p, Vec2 q, Vec2 a, Vec2 b, Vec2 c) {
  if (boxes_apart(p, q, a, b, c)) return false;
  const int pqa = sign_of(orient2d(p, q, a)), pqb = sign_of(orient2d(p, q, b)), pqc = sign_of(orient2d(p, q, c));
  if (pqa != 0 && pqa == pqb && pqb == pqc) return false;
  const int abp = sign_of(orient2d(a, b, p)), bcp = sign_of(orient2d(b, c, p)), cap = sign_of(orient2d(c, a, p));
  if (point_in_triangle_by_signs(sign_of(orient2d(a, b, c)), abp, bcp, cap, p, a, b, c)) return true;
  const int abq = sign_of(orient2d(a, b, q)), bcq = sign_of(orient2d(b, c, q)), caq = sign_of(orient2d(c, a, q));
  return segments_intersect_by_signs(pqa, pqb, abp, abq, p, q, a, b) ||
         segments_intersect_by_signs(pqb, pqc, bcp, bcq, p, q, b, c) ||
         segments_intersect_by_signs(pqc, pqa, cap, caq, p, q, c, a);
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
