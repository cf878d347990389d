// ruins: the outlines of collapsed buildings (rectangles at a random tilt,
// some with an inner wall) whose walls survive as broken fragments: narrow
// gaps and wider collapsed stretches cut the outline, the fragment ends are
// jagged and the wall faces crumble; rubble lies around.
#include <algorithm>
#include <cmath>

#include "maps/generator_util.h"

namespace hexnav {
namespace gen {

namespace {

// A closed polyline in arc length: the vertices (the first repeated at the
// end) and their cumulative lengths.
struct Path {
  std::vector<Vec2d> pts;
  std::vector<double> at;  // at[i] = arc length of pts[i]

  double length() const { return at.back(); }
  Vec2d point(double s) const {
    size_t i = 1;
    while (i + 1 < at.size() && at[i] < s) ++i;
    const double t = (s - at[i - 1]) / (at[i] - at[i - 1]);
    return pts[i - 1] + (pts[i] - pts[i - 1]) * t;
  }
};

Path closed_path(const std::vector<Vec2d>& pts) {
  Path p;
  p.pts = pts;
  p.pts.push_back(pts.front());
  p.at.push_back(0);
  for (size_t i = 1; i < p.pts.size(); ++i) p.at.push_back(p.at.back() + std::sqrt(norm2(p.pts[i] - p.pts[i - 1])));
  return p;
}

// A wall fragment along `line` (no corner closer than ~2 hw to an end), hw
// its half-width: the left and right faces crumble (their offset varies
// between segments of about `grain`), both ends are broken.
Ring broken_wall(const std::vector<Vec2d>& line, double hw, double grain, GenRng& rng) {
  // subdivide the straight runs so that the faces can crumble
  std::vector<Vec2d> pts{line.front()};
  std::vector<char> corner{0};
  for (size_t i = 1; i < line.size(); ++i) {
    const Vec2d a = line[i - 1], b = line[i];
    const double len = std::sqrt(norm2(b - a));
    const int pieces = std::max(1, int(len / grain));
    for (int k = 1; k < pieces; ++k) {
      pts.push_back(a + (b - a) * (double(k) / pieces));
      corner.push_back(0);
    }
    pts.push_back(b);
    corner.push_back(i + 1 < line.size() ? 1 : 0);
  }
  const size_t n = pts.size();
  const std::vector<Vec2d> normal = segment_normals(pts);
  std::vector<double> wl(n, hw), wr(n, hw);
  for (size_t i = 0; i < n; ++i) {
    if (corner[i]) continue;
    wl[i] = hw * rng.uniform(0.55, 1.15);
    wr[i] = hw * rng.uniform(0.55, 1.15);
  }
  std::vector<Vec2d> left(n), right(n);
  for (size_t i = 0; i < n; ++i) {
    Vec2d m;
    if (i == 0) {
      m = normal[0];
    } else if (i + 1 == n) {
      m = normal[n - 2];
    } else {
      m = (normal[i - 1] + normal[i]) / (1.0 + dot(normal[i - 1], normal[i]));
    }
    left[i] = pts[i] + m * wl[i];
    right[i] = pts[i] - m * wr[i];
  }
  // broken ends: the two faces end at different lengths, with a jag between
  auto dir = [&](size_t i, size_t j) {
    const Vec2d d = pts[j] - pts[i];
    return d / std::sqrt(norm2(d));
  };
  const Vec2d u0 = dir(0, 1), u1 = dir(n - 1, n - 2);
  const double seg0 = std::sqrt(norm2(pts[1] - pts[0])), seg1 = std::sqrt(norm2(pts[n - 1] - pts[n - 2]));
  left[0] = left[0] + u0 * (std::min(seg0 * 0.4, hw * rng.uniform(0, 1.5)));
  right[0] = right[0] + u0 * (std::min(seg0 * 0.4, hw * rng.uniform(0, 1.5)));
  left[n - 1] = left[n - 1] + u1 * (std::min(seg1 * 0.4, hw * rng.uniform(0, 1.5)));
  right[n - 1] = right[n - 1] + u1 * (std::min(seg1 * 0.4, hw * rng.uniform(0, 1.5)));
  const Vec2d jag0 = pts[0] + normal[0] * (hw * rng.uniform(-0.5, 0.5)) + u0 * (hw * rng.uniform(-0.6, 0.3));
  const Vec2d jag1 = pts[n - 1] + normal[n - 2] * (hw * rng.uniform(-0.5, 0.5)) + u1 * (hw * rng.uniform(-0.6, 0.3));
  Ring ring;
  ring.push_back(jag0);
  for (size_t i = 0; i < n; ++i) ring.push_back(right[i]);
  ring.push_back(jag1);
  for (size_t i = n; i-- > 0;) ring.push_back(left[i]);
  return ring;
}

// A small irregular convex-ish stone.
Ring rubble_stone(Vec2d c, double r, int k, GenRng& rng) {
  std::vector<double> ang(static_cast<size_t>(k)), rad(static_cast<size_t>(k));
  const double phase = rng.uniform(0, 2 * kPi);
  for (int i = 0; i < k; ++i) {
    ang[size_t(i)] = phase + (i + rng.uniform(-0.3, 0.3)) * 2 * kPi / k;
    rad[size_t(i)] = r * rng.uniform(0.6, 1.0);
  }
  return radial_ring(c.x, c.y, ang, rad);
}

struct Box {
  double x0, y0, x1, y1;
};

}  // namespace

std::vector<Polygon> generate_ruins(GenContext& ctx) {
  GenRng& rng = ctx.rng;
  const int P = ctx.budget.polygons, T = ctx.budget.triangles_per_polygon;
  // detail: the crumbling grain and the number of buildings follow the budget
  const bool rich = T >= 40;
  const double grain = rich ? 0.024 : 10.0;
  const int buildings = P >= 12 ? rng.range(3, 5) : 1;

  std::vector<Polygon> out;
  std::vector<Box> taken;
  for (int b = 0, tries = 0; b < buildings && tries < 200; ++tries) {
    const double w = rng.uniform(0.18, 0.36), h = rng.uniform(0.15, 0.3);
    const double cx = rng.uniform(0.12 + w / 2, 0.88 - w / 2 + 0.1), cy = rng.uniform(0.12 + h / 2, 0.88 - h / 2 + 0.1);
    const double ext = 0.5 * std::sqrt(w * w + h * h) + 0.02;
    bool ok = true;
    for (const Box& t : taken)
      if (cx - ext < t.x1 && t.x0 < cx + ext && cy - ext < t.y1 && t.y0 < cy + ext) ok = false;
    if (!ok) continue;
    taken.push_back({cx - ext, cy - ext, cx + ext, cy + ext});
    ++b;
    double sa, ca;
    det_sincos(rng.uniform(-0.45, 0.45), sa, ca);
    const Vec2d c{cx, cy};
    std::vector<Vec2d> corners = {{cx - w / 2, cy - h / 2}, {cx + w / 2, cy - h / 2}, {cx + w / 2, cy + h / 2}, {cx - w / 2, cy + h / 2}};
    for (Vec2d& p : corners) p = rotate_about(p, c, ca, sa);
    const double hw = rng.uniform(0.006, 0.01);
    const Path outline = closed_path(corners);
    const double L = outline.length();
    // cut the closed outline: narrow gaps and collapsed stretches
    const int cuts = rng.range(3, 5);
    std::vector<double> cut_at;
    for (int k = 0; k < cuts; ++k) cut_at.push_back(rng.uniform(0, L));
    std::sort(cut_at.begin(), cut_at.end());
    std::vector<double> gap(static_cast<size_t>(cuts));
    for (int k = 0; k < cuts; ++k) gap[size_t(k)] = rng.coin(0.65) ? rng.uniform(0.025, 0.05) : rng.uniform(0.07, 0.16);
    for (int k = 0; k < cuts; ++k) {
      double s0 = cut_at[size_t(k)] + gap[size_t(k)] / 2;
      double s1 = cut_at[size_t((k + 1) % cuts)] - gap[size_t((k + 1) % cuts)] / 2;
      if (k + 1 == cuts) s1 += L;
      if (s1 - s0 < 0.03) continue;
      // keep fragment ends away from corners, so the broken ends stay straight
      std::vector<Vec2d> line;
      auto at = [&](double s) { return outline.point(std::fmod(s, L)); };
      line.push_back(at(s0));
      for (int lap = 0; lap < 2; ++lap)
        for (size_t i = 1; i < outline.at.size(); ++i) {
          const double s = outline.at[i] + lap * L;
          if (s > s0 + 3 * hw && s < s1 - 3 * hw) line.push_back(outline.pts[i]);
        }
      line.push_back(at(s1));
      // drop points too close to their predecessor
      std::vector<Vec2d> clean{line.front()};
      for (size_t i = 1; i < line.size(); ++i)
        if (std::sqrt(norm2(line[i] - clean.back())) > 2.5 * hw) clean.push_back(line[i]);
      if (clean.size() < 2) continue;
      Polygon p;
      p.outer = clean_ring(broken_wall(clean, hw, grain, rng));
      if (p.outer.size() >= 3 && ring_area(p.outer) > 0 && ring_is_simple(p.outer)) out.push_back(std::move(p));
    }
    // an inner dividing wall, itself broken in two, sometimes
    if (rich && rng.coin(0.5)) {
      const double t = rng.uniform(0.35, 0.65);
      const bool vertical = w > h;
      Vec2d a = vertical ? Vec2d{cx - w / 2 + t * w, cy - h / 2 + 2 * hw} : Vec2d{cx - w / 2 + 2 * hw, cy - h / 2 + t * h};
      Vec2d e = vertical ? Vec2d{cx - w / 2 + t * w, cy + h / 2 - 2 * hw} : Vec2d{cx + w / 2 - 2 * hw, cy - h / 2 + t * h};
      // leave a small gap at each end so that the divider never touches the outline
      a = rotate_about(a, c, ca, sa);
      e = rotate_about(e, c, ca, sa);
      const Vec2d d = e - a;
      const double len = std::sqrt(norm2(d));
      const double g0 = rng.uniform(0.02, 0.04), g1 = rng.uniform(0.3, 0.6) * len, gw = rng.uniform(0.03, 0.05);
      const Vec2d u = d / len;
      const double pieces[2][2] = {{g0, g1 - gw / 2}, {g1 + gw / 2, len - g0}};
      for (const auto& pc : pieces) {
        if (pc[1] - pc[0] < 0.03) continue;
        Polygon p;
        p.outer = clean_ring(broken_wall({a + u * pc[0], a + u * pc[1]}, hw * 0.8, grain, rng));
        if (p.outer.size() >= 3 && ring_area(p.outer) > 0 && ring_is_simple(p.outer)) out.push_back(std::move(p));
      }
    }
    // rubble near the collapsed stretches
    if (rich) {
      const int stones = rng.range(0, 2);
      for (int k = 0; k < stones; ++k) {
        const double s = cut_at[size_t(rng.below(cuts))];
        const Vec2d base = outline.point(std::fmod(s, L));
        const Vec2d pos = base + Vec2d{rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05)};
        Polygon p;
        p.outer = clean_ring(rubble_stone(pos, rng.uniform(0.008, 0.018), rng.range(4, 6), rng));
        if (p.outer.size() >= 3) out.push_back(std::move(p));
      }
    }
  }
  if (int(out.size()) > P) out.resize(size_t(P));
  return out;
}

}  // namespace gen
}  // namespace hexnav
