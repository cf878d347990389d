// The one translation unit of runtime/eval that includes CGAL: the exact
// fallbacks of exact.h. Rationals are CGAL's Exact_rational (GMP's mpq).
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Exact_rational.h>
#include <CGAL/Interval_nt.h>

#include <algorithm>

#include "eval/exact.h"

namespace hexnav::eval {
namespace {

using Epick = CGAL::Exact_predicates_inexact_constructions_kernel;
using Q = CGAL::Exact_rational;
using Interval = CGAL::Interval_nt<false>;  // needs the rounding mode upward: CGAL::Protect_FPU_rounding

int sign_of(const Q& v) { return CGAL::sign(v) == CGAL::POSITIVE ? 1 : (CGAL::sign(v) == CGAL::NEGATIVE ? -1 : 0); }

Q orient_exact(Vec2d a, Vec2d b, Vec2d c) {
  const Q abx = Q(b.x) - Q(a.x), aby = Q(b.y) - Q(a.y);
  const Q acx = Q(c.x) - Q(a.x), acy = Q(c.y) - Q(a.y);
  return abx * acy - aby * acx;
}

Interval orient_interval(Vec2d a, Vec2d b, Vec2d c) {
  const Interval abx = Interval(b.x) - Interval(a.x), aby = Interval(b.y) - Interval(a.y);
  const Interval acx = Interval(c.x) - Interval(a.x), acy = Interval(c.y) - Interval(a.y);
  return abx * acy - aby * acx;
}

// Sign of A + B sqrt(w), w >= 0, exactly.
int sign_with_root(const Q& A, const Q& B, const Q& w) {
  const int sa = sign_of(A);
  const int sb = CGAL::is_zero(w) ? 0 : sign_of(B);
  if (sb == 0) return sa;
  if (sa == 0) return sb;
  if (sa == sb) return sa;
  // opposite signs: compare A^2 with B^2 w
  const int c = sign_of(A * A - B * B * w);
  return c > 0 ? sa : (c < 0 ? sb : 0);
}

Q squared_distance(Vec2d a, Vec2d b) {
  const Q dx = Q(a.x) - Q(b.x), dy = Q(a.y) - Q(b.y);
  return dx * dx + dy * dy;
}

}  // namespace

int exact_orientation_sign(Vec2d a, Vec2d b, Vec2d c) {
  const CGAL::Orientation o =
      CGAL::orientation(Epick::Point_2(a.x, a.y), Epick::Point_2(b.x, b.y), Epick::Point_2(c.x, c.y));
  return o == CGAL::LEFT_TURN ? 1 : (o == CGAL::RIGHT_TURN ? -1 : 0);
}

int compare_distance(Vec2d a, Vec2d b, double r) {
  {
    // each difference and square is correctly rounded, so the double value
    // of |a - b|^2 - r^2 is off by less than 8 ulp of (|a - b|^2 + r^2)
    const double dx = a.x - b.x, dy = a.y - b.y;
    const double d2 = dx * dx + dy * dy, r2 = r * r;
    const double bound = 1e-15 * (d2 + r2);
    if (d2 + r2 > 1e-280) {  // no underflow in the squares
      if (d2 - r2 > bound) return 1;
      if (d2 - r2 < -bound) return -1;
    }
  }
  return sign_of(squared_distance(a, b) - Q(r) * Q(r));
}

int compare_segment_distance(Vec2d p, Vec2d a, Vec2d b, double r) {
  const Q r2 = Q(r) * Q(r);
  const Q dx = Q(b.x) - Q(a.x), dy = Q(b.y) - Q(a.y);
  const Q px = Q(p.x) - Q(a.x), py = Q(p.y) - Q(a.y);
  const Q len2 = dx * dx + dy * dy;
  const Q t = dx * px + dy * py;  // projection parameter times len2
  Q d2;
  if (CGAL::is_zero(len2) || t <= 0) {
    d2 = px * px + py * py;
  } else if (t >= len2) {
    d2 = squared_distance(p, b);
  } else {
    const Q c = dx * py - dy * px;  // twice the area: distance = |c| / |d|
    d2 = c * c / len2;
  }
  return sign_of(d2 - r2);
}

int dot_sign(Vec2d a0, Vec2d a1, Vec2d b0, Vec2d b1) {
  return sign_of((Q(a1.x) - Q(a0.x)) * (Q(b1.x) - Q(b0.x)) + (Q(a1.y) - Q(a0.y)) * (Q(b1.y) - Q(b0.y)));
}

struct QuadraticPoint::Impl {
  Vec2d p0, p1;
  Interval s_interval;  // encloses s, 0 < s < 1
  // s = u + v sqrt(w), exact, computed when the interval cannot decide a
  // sign (a QuadraticPoint belongs to one query, so no two threads share it)
  mutable bool exact_ready = false;
  mutable Q u, v, w;
  // how to compute them: radial (from p0 towards p1, radius r) or the
  // crossing `root` (0: smaller parameter) of [p0, p1] with the circle
  bool radial = true;
  Vec2d centre;
  double r = 0;
  int root = 0;
};

namespace {

Interval to_interval_q(const Q& q) {
  const std::pair<double, double> i = CGAL::to_interval(q);
  return Interval(i.first, i.second);
}

}  // namespace

namespace {

void make_exact(const QuadraticPoint::Impl& m) {
  if (m.exact_ready) return;
  if (m.radial) {
    m.w = squared_distance(m.p0, m.p1);
    m.u = Q(1);
    m.v = -Q(m.r) / m.w;
  } else {
    const Q dx = Q(m.p1.x) - Q(m.p0.x), dy = Q(m.p1.y) - Q(m.p0.y);
    const Q fx = Q(m.p0.x) - Q(m.centre.x), fy = Q(m.p0.y) - Q(m.centre.y);
    const Q alpha = dx * dx + dy * dy;
    const Q beta = dx * fx + dy * fy;
    const Q gamma = fx * fx + fy * fy - Q(m.r) * Q(m.r);
    m.w = beta * beta - alpha * gamma;
    m.u = -beta / alpha;
    m.v = (m.root == 0 ? Q(-1) : Q(1)) / alpha;
  }
  m.exact_ready = true;
}

}  // namespace

int QuadraticPoint::side(Vec2d p, Vec2d q) const {
  const Impl& m = *m_impl;
  // orient(p, q, X) = (1 - s) orient(p, q, p0) + s orient(p, q, p1) with
  // 0 < s < 1: unless the two signs are opposite, they decide.
  const int s0 = orientation_sign(p, q, m.p0), s1 = orientation_sign(p, q, m.p1);
  if (s0 == 0 || s1 == 0 || s0 == s1) return s0 != 0 ? s0 : s1;
  {
    CGAL::Protect_FPU_rounding<true> upward;
    const Interval o0 = orient_interval(p, q, m.p0), o1 = orient_interval(p, q, m.p1);
    const Interval value = o0 + m.s_interval * (o1 - o0);
    if (value.inf() > 0) return 1;
    if (value.sup() < 0) return -1;
  }
  make_exact(m);
  const Q o0 = orient_exact(p, q, m.p0), o1 = orient_exact(p, q, m.p1);
  const Q d = o1 - o0;
  return sign_with_root(o0 + m.u * d, m.v * d, m.w);
}

namespace {

Vec2d approx_point(const QuadraticPoint::Impl& m) {
  const double s = CGAL::to_double(m.s_interval);
  return {m.p0.x + s * (m.p1.x - m.p0.x), m.p0.y + s * (m.p1.y - m.p0.y)};
}

}  // namespace

QuadraticPoint QuadraticPoint::radial(Vec2d from, Vec2d centre, double r) {
  auto m = std::make_shared<Impl>();
  m->p0 = from, m->p1 = centre, m->radial = true, m->centre = centre, m->r = r;
  {
    CGAL::Protect_FPU_rounding<true> upward;
    const Interval dx = Interval(centre.x) - Interval(from.x), dy = Interval(centre.y) - Interval(from.y);
    m->s_interval = Interval(1) - Interval(r) / CGAL::sqrt(dx * dx + dy * dy);
  }
  QuadraticPoint x;
  x.m_impl = std::move(m);
  x.m_approx = approx_point(*x.m_impl);
  return x;
}

std::vector<QuadraticPoint> QuadraticPoint::circle_crossings(Vec2d e0, Vec2d e1, Vec2d centre, double r) {
  std::vector<QuadraticPoint> out;
  {
    // A crossing needs the segment's nearest point within r of the centre
    // and a farthest point (an endpoint) beyond r; in double, with a margin
    // far above the rounding of these few operations (coordinates in D:
    // each difference is off by at most 1.2e-16, so a squared distance d^2
    // by less than 1e-15 d + 1e-30).
    const double dx = e1.x - e0.x, dy = e1.y - e0.y, fx = e0.x - centre.x, fy = e0.y - centre.y;
    const double len2 = dx * dx + dy * dy;
    const double t = len2 > 0 ? std::min(1.0, std::max(0.0, -(dx * fx + dy * fy) / len2)) : 0.0;
    const double nx = fx + t * dx, ny = fy + t * dy;
    const double near2 = nx * nx + ny * ny;
    const double far2 = std::max(fx * fx + fy * fy, (fx + dx) * (fx + dx) + (fy + dy) * (fy + dy));
    const double r2 = r * r, margin = 1e-9 * (r2 + far2) + 1e-14 * std::sqrt(far2) + 1e-28;
    if (near2 > r2 + margin || far2 < r2 - margin) return out;
  }
  const Q dx = Q(e1.x) - Q(e0.x), dy = Q(e1.y) - Q(e0.y);
  const Q fx = Q(e0.x) - Q(centre.x), fy = Q(e0.y) - Q(centre.y);
  const Q alpha = dx * dx + dy * dy;
  const Q beta = dx * fx + dy * fy;
  const Q gamma = fx * fx + fy * fy - Q(r) * Q(r);
  const Q disc = beta * beta - alpha * gamma;
  if (sign_of(disc) <= 0 || CGAL::is_zero(alpha)) return out;  // no crossing, or a tangent point
  const Q u = -beta / alpha;
  for (int root = 0; root < 2; ++root) {
    const Q v = (root == 0 ? Q(-1) : Q(1)) / alpha;  // the smaller parameter first
    // strictly inside the segment: 0 < u + v sqrt(disc) < 1
    if (sign_with_root(u, v, disc) <= 0 || sign_with_root(u - Q(1), v, disc) >= 0) continue;
    auto m = std::make_shared<Impl>();
    m->p0 = e0, m->p1 = e1, m->radial = false, m->centre = centre, m->r = r, m->root = root;
    m->u = u, m->v = v, m->w = disc, m->exact_ready = true;
    {
      CGAL::Protect_FPU_rounding<true> upward;
      m->s_interval = to_interval_q(u) + to_interval_q(v) * CGAL::sqrt(to_interval_q(disc));
    }
    QuadraticPoint x;
    x.m_impl = std::move(m);
    x.m_approx = approx_point(*x.m_impl);
    out.push_back(std::move(x));
  }
  return out;
}

}  // namespace hexnav::eval
