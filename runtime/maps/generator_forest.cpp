// forest: irregular convex and star-shaped trees of mixed (log-uniform) size,
// scattered around one to three clearings; trees do not overlap one another,
// and those near the edge of D are clipped by it.
// hex-forest: trees on a jittered hexagonal lattice of random orientation and
// offset, some sites left empty.
#include <algorithm>
#include <cmath>

#include "maps/generator_util.h"

namespace hexnav {
namespace gen {

namespace {

struct Disc {
  double x, y, r;
};

// Convex hull (Andrew's monotone chain), counter-clockwise, no collinear points.
Ring convex_hull(Ring pts) {
  std::sort(pts.begin(), pts.end(), [](Vec2d a, Vec2d b) { return a.x < b.x || (a.x == b.x && a.y < b.y); });
  pts.erase(std::unique(pts.begin(), pts.end()), pts.end());
  if (pts.size() < 3) return pts;
  Ring hull(2 * pts.size());
  size_t k = 0;
  for (size_t i = 0; i < pts.size(); ++i) {
    while (k >= 2 && cross(hull[k - 1] - hull[k - 2], pts[i] - hull[k - 2]) <= 0) --k;
    hull[k++] = pts[i];
  }
  for (size_t i = pts.size() - 1, t = k + 1; i-- > 0;) {
    while (k >= t && cross(hull[k - 1] - hull[k - 2], pts[i] - hull[k - 2]) <= 0) --k;
    hull[k++] = pts[i];
  }
  hull.resize(k - 1);
  return hull;
}

// Evenly spread angles with jitter, starting at a random phase.
std::vector<double> jittered_angles(int k, GenRng& rng, double jitter) {
  const double phase = rng.uniform(0, 2 * kPi);
  std::vector<double> a(static_cast<size_t>(k));
  for (int i = 0; i < k; ++i) a[size_t(i)] = phase + (i + jitter * rng.uniform(-0.5, 0.5)) * 2 * kPi / k;
  return a;
}

// An irregular convex tree of about `k` vertices.
Ring convex_tree(double cx, double cy, double r, int k, GenRng& rng) {
  std::vector<double> ang = jittered_angles(k, rng, 0.7), rad(static_cast<size_t>(k));
  const double squash = rng.uniform(0.75, 1.0);
  for (int i = 0; i < k; ++i) rad[size_t(i)] = r * rng.uniform(0.82, 1.0);
  Ring ring = radial_ring(cx, cy, ang, rad);
  // a slight squash along a random axis makes the crowns irregular
  double s, c;
  det_sincos(rng.uniform(0, kPi), s, c);
  for (Vec2d& p : ring) {
    const Vec2d d = p - Vec2d{cx, cy};
    const double u = c * d.x + s * d.y, v = -s * d.x + c * d.y;
    p = {cx + c * u - s * v * squash, cy + s * u + c * v * squash};
  }
  for (Vec2d& p : ring) p = round_f32(p);
  return convex_hull(ring);
}

// A star-shaped tree with `spikes` points.
Ring star_tree(double cx, double cy, double r, int spikes, GenRng& rng) {
  const int k = 2 * spikes;
  std::vector<double> ang = jittered_angles(k, rng, 0.35), rad(static_cast<size_t>(k));
  const double inner = rng.uniform(0.45, 0.65);
  for (int i = 0; i < k; ++i)
    rad[size_t(i)] = r * (i % 2 == 0 ? rng.uniform(0.85, 1.0) : inner * rng.uniform(0.85, 1.1));
  return radial_ring(cx, cy, ang, rad);
}

}  // namespace

std::vector<Polygon> generate_forest(GenContext& ctx) {
  GenRng& rng = ctx.rng;
  const int P = ctx.budget.polygons, T = ctx.budget.triangles_per_polygon;
  const int max_vertices = std::max(3, std::min(T + 2, 20));
  const int trees = std::min(P, rng.range(5, 13));

  std::vector<Disc> clearings;
  const int n_clear = rng.range(1, 3);
  for (int i = 0; i < n_clear; ++i) clearings.push_back({rng.uniform(0.2, 0.8), rng.uniform(0.2, 0.8), rng.uniform(0.1, 0.18)});

  std::vector<Disc> placed;
  std::vector<Polygon> out;
  for (int t = 0, tries = 0; t < trees && tries < 400; ++tries) {
    // mixed sizes: log-uniform radius
    const double r = 0.028 * det_exp(rng.uniform(0, 1) * 1.55);  // 0.028 .. 0.132
    const double x = rng.uniform(-0.01, 1.01), y = rng.uniform(-0.01, 1.01);
    bool ok = true;
    for (const Disc& c : clearings)
      if (std::sqrt((x - c.x) * (x - c.x) + (y - c.y) * (y - c.y)) < c.r + 0.5 * r) ok = false;
    for (const Disc& d : placed)
      if (std::sqrt((x - d.x) * (x - d.x) + (y - d.y) * (y - d.y)) < d.r + r + 0.025) ok = false;
    if (!ok) continue;
    Polygon p;
    if (rng.coin(0.55)) {
      const int k = std::min(max_vertices, rng.range(11, 19));
      p.outer = clean_ring(convex_tree(x, y, r, k, rng));
    } else {
      const int spikes = std::max(3, std::min(max_vertices / 2, rng.range(6, 9)));
      p.outer = clean_ring(star_tree(x, y, r, spikes, rng));
    }
    if (p.outer.size() < 3) continue;
    out.push_back(std::move(p));
    placed.push_back({x, y, r});
    ++t;
  }
  return out;
}

std::vector<Polygon> generate_hex_forest(GenContext& ctx) {
  GenRng& rng = ctx.rng;
  const int P = ctx.budget.polygons, T = ctx.budget.triangles_per_polygon;
  const int max_vertices = std::max(3, std::min(T + 2, 9));
  const double a = rng.uniform(0.27, 0.32);  // lattice spacing
  double s, c;
  det_sincos(rng.uniform(0, kPi / 3), s, c);
  const Vec2d origin{rng.uniform(0, a), rng.uniform(0, a)};
  const double occupancy = rng.uniform(0.65, 0.9);
  // lattice vectors e1 = a (1, 0), e2 = a (1/2, sqrt(3)/2), rotated
  const Vec2d e1{a * c, a * s};
  const Vec2d e2{a * (0.5 * c - 0.8660254037844386 * s), a * (0.5 * s + 0.8660254037844386 * c)};
  std::vector<Polygon> out;
  for (int i = -6; i <= 6; ++i) {
    for (int j = -6; j <= 6; ++j) {
      const Vec2d site = origin + e1 * double(i) + e2 * double(j);
      if (site.x < 0.04 || site.x > 0.96 || site.y < 0.04 || site.y > 0.96) continue;
      if (!rng.coin(occupancy)) continue;
      const Vec2d p = site + Vec2d{rng.uniform(-0.12, 0.12) * a, rng.uniform(-0.12, 0.12) * a};
      const double r = rng.uniform(0.045, 0.075);
      const int k = std::min(max_vertices, rng.range(6, 8));
      std::vector<double> ang = jittered_angles(k, rng, 0.4), rad(static_cast<size_t>(k));
      for (int q = 0; q < k; ++q) rad[size_t(q)] = r * rng.uniform(0.85, 1.0);
      Polygon poly;
      poly.outer = clean_ring(radial_ring(p.x, p.y, ang, rad));
      if (poly.outer.size() >= 3) out.push_back(std::move(poly));
    }
  }
  if (int(out.size()) > P) {
    rng.shuffle(out);
    out.resize(size_t(P));
  }
  return out;
}

}  // namespace gen
}  // namespace hexnav
