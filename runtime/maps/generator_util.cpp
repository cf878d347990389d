#include "maps/generator_util.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <unordered_map>

namespace hexnav {
namespace gen {

uint32_t GenRng::next_u32() {
  if (m_used == 4) {
    m_words = m_stream.draw(RngPurpose::generator, m_attempt, m_block++);
    m_used = 0;
  }
  return m_words.w[m_used++];
}

double GenRng::uniform() {
  const uint64_t hi = next_u32() >> 5, lo = next_u32() >> 6;  // 27 + 26 bits
  return double((hi << 26) | lo) * (1.0 / 9007199254740992.0);
}

double GenRng::uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }

int GenRng::below(int n) { return n <= 1 ? 0 : int(uniform_below(next_u32(), uint32_t(n))); }

int GenRng::range(int lo, int hi) { return hi <= lo ? lo : lo + below(hi - lo + 1); }

bool GenRng::coin(double p) { return uniform() < p; }

double GenRng::normal() {
  double s = 0;
  for (int i = 0; i < 12; ++i) s += uniform();
  return s - 6.0;
}

void det_sincos(double t, double& s, double& c) {
  // Reduce to [-pi, pi], evaluate at t / 8 (|t / 8| <= 0.4) by Taylor series,
  // then three double-angle steps: only correctly rounded operations.
  const double two_pi = 2.0 * kPi;
  t = t - two_pi * std::floor(t / two_pi + 0.5);
  const double u = t / 8.0, u2 = u * u;
  double sn = 0, cs = 0, term_s = u, term_c = 1;
  for (int k = 0; k < 12; ++k) {
    sn += term_s;
    cs += term_c;
    term_s = -term_s * u2 / double((2 * k + 2) * (2 * k + 3));
    term_c = -term_c * u2 / double((2 * k + 1) * (2 * k + 2));
  }
  for (int k = 0; k < 3; ++k) {
    const double s2 = 2.0 * sn * cs, c2 = cs * cs - sn * sn;
    sn = s2;
    cs = c2;
  }
  s = sn;
  c = cs;
}

double det_exp(double x) {
  const double u = x / 8.0;
  double sum = 0, term = 1;
  for (int k = 1; k <= 20; ++k) {
    sum += term;
    term = term * u / double(k);
  }
  for (int k = 0; k < 3; ++k) sum = sum * sum;
  return sum;
}

Vec2d round_f32(Vec2d p) { return {f32(p.x), f32(p.y)}; }

Ring rect_ring(double x0, double y0, double x1, double y1) {
  return {{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}};
}

Polygon rect_polygon(double x0, double y0, double x1, double y1) {
  Polygon p;
  p.outer = rect_ring(x0, y0, x1, y1);
  return p;
}

Ring radial_ring(double cx, double cy, const std::vector<double>& angles,
                 const std::vector<double>& radii) {
  Ring r;
  r.reserve(angles.size());
  for (size_t i = 0; i < angles.size(); ++i) {
    double s, c;
    det_sincos(angles[i], s, c);
    r.push_back({cx + radii[i] * c, cy + radii[i] * s});
  }
  return r;
}

std::vector<Vec2d> segment_normals(const std::vector<Vec2d>& pts) {
  std::vector<Vec2d> normal(pts.size() - 1);
  for (size_t i = 0; i + 1 < pts.size(); ++i) {
    const Vec2d d = pts[i + 1] - pts[i];
    const double len = std::sqrt(norm2(d));
    normal[i] = {-d.y / len, d.x / len};
  }
  return normal;
}

Ring thick_polyline(const std::vector<Vec2d>& pts, double hw) {
  const size_t n = pts.size();
  const std::vector<Vec2d> normal = segment_normals(pts);
  std::vector<Vec2d> off(n);
  for (size_t i = 0; i < n; ++i) {
    if (i == 0) {
      off[i] = normal[0] * hw;
    } else if (i + 1 == n) {
      off[i] = normal[n - 2] * hw;
    } else {
      const Vec2d m = normal[i - 1] + normal[i];
      const double k = 1.0 + dot(normal[i - 1], normal[i]);
      off[i] = m * (hw / k);
    }
  }
  Ring r;
  for (size_t i = 0; i < n; ++i) r.push_back(pts[i] - off[i]);  // right side, forward
  for (size_t i = n; i-- > 0;) r.push_back(pts[i] + off[i]);    // left side, backward
  return r;
}

Vec2d rotate_about(Vec2d p, Vec2d c, double ca, double sa) {
  const Vec2d d = p - c;
  return {c.x + ca * d.x - sa * d.y, c.y + sa * d.x + ca * d.y};
}

double ring_area(const Ring& ring) {
  double a = 0;
  const size_t n = ring.size();
  for (size_t i = 0; i < n; ++i) a += cross(ring[i], ring[(i + 1) % n]);
  return 0.5 * a;
}

Ring clean_ring(const Ring& ring) {
  Ring r;
  for (const Vec2d& p : ring) {
    const Vec2d q = round_f32(p);
    if (r.empty() || q != r.back()) r.push_back(q);
  }
  while (r.size() > 1 && r.front() == r.back()) r.pop_back();
  bool changed = true;
  while (changed && r.size() >= 3) {
    changed = false;
    for (size_t i = 0; i < r.size() && r.size() >= 3; ++i) {
      const Vec2d a = r[(i + r.size() - 1) % r.size()], b = r[i], c = r[(i + 1) % r.size()];
      if (cross(b - a, c - b) == 0.0 || a == c) {
        r.erase(r.begin() + long(i));
        changed = true;
        break;
      }
    }
  }
  return r;
}

namespace {
int orient_sign(Vec2d a, Vec2d b, Vec2d c) {
  const double v = cross(b - a, c - a);
  return (v > 0) - (v < 0);
}
bool on_segment(Vec2d p, Vec2d a, Vec2d b) {
  return std::min(a.x, b.x) <= p.x && p.x <= std::max(a.x, b.x) && std::min(a.y, b.y) <= p.y &&
         p.y <= std::max(a.y, b.y);
}
bool closed_segments_meet(Vec2d p, Vec2d q, Vec2d a, Vec2d b) {
  const int o1 = orient_sign(p, q, a), o2 = orient_sign(p, q, b);
  const int o3 = orient_sign(a, b, p), o4 = orient_sign(a, b, q);
  if (o1 * o2 < 0 && o3 * o4 < 0) return true;
  if (o1 == 0 && on_segment(a, p, q)) return true;
  if (o2 == 0 && on_segment(b, p, q)) return true;
  if (o3 == 0 && on_segment(p, a, b)) return true;
  if (o4 == 0 && on_segment(q, a, b)) return true;
  return false;
}
}  // namespace

bool ring_is_simple(const Ring& ring) {
  const size_t n = ring.size();
  if (n < 3) return false;
  for (size_t i = 0; i < n; ++i) {
    const Vec2d a = ring[i], b = ring[(i + 1) % n];
    for (size_t j = i + 1; j < n; ++j) {
      const size_t jn = (j + 1) % n;
      if (j == i + 1 || jn == i) {
        // adjacent edges share one vertex; they must not fold back onto each other
        const Vec2d shared = (j == i + 1) ? b : a;
        const Vec2d other1 = (j == i + 1) ? a : b;
        const Vec2d other2 = (j == i + 1) ? ring[jn] : ring[j];
        if (orient_sign(other1, shared, other2) == 0 && dot(other1 - shared, other2 - shared) > 0)
          return false;
        continue;
      }
      if (closed_segments_meet(a, b, ring[j], ring[jn])) return false;
    }
  }
  return true;
}

bool point_in_ring(const Ring& ring, Vec2d p) {
  bool in = false;
  const size_t n = ring.size();
  for (size_t i = 0, j = n - 1; i < n; j = i++) {
    const Vec2d a = ring[i], b = ring[j];
    if (orient_sign(a, b, p) == 0 && on_segment(p, a, b)) return false;
    if ((a.y > p.y) != (b.y > p.y)) {
      const double x = a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y);
      if (p.x < x) in = !in;
    }
  }
  return in;
}

void LabelGrid::fill(int i0, int j0, int i1, int j1, int32_t value) {
  i0 = std::max(i0, 0);
  j0 = std::max(j0, 0);
  i1 = std::min(i1, h);
  j1 = std::min(j1, w);
  for (int i = i0; i < i1; ++i)
    for (int j = j0; j < j1; ++j) at(i, j) = value;
}

void fill_diagonal_pinches(LabelGrid& g) {
  for (int pass = 0; pass < 16; ++pass) {
    bool changed = false;
    for (int i = 0; i + 1 < g.h; ++i) {
      for (int j = 0; j + 1 < g.w; ++j) {
        const int32_t a = g.at(i, j), b = g.at(i, j + 1), c = g.at(i + 1, j), d = g.at(i + 1, j + 1);
        if (a != 0 && d != 0 && b == 0 && c == 0) {
          g.at(i, j + 1) = a;
          changed = true;
        } else if (b != 0 && c != 0 && a == 0 && d == 0) {
          g.at(i, j) = b;
          changed = true;
        }
      }
    }
    if (!changed) break;
  }
}

std::vector<Polygon> trace_label_grid(const LabelGrid& g, int min_cells) {
  std::vector<Polygon> out;
  std::vector<int32_t> comp(g.label.size(), -1);
  int32_t ncomp = 0;
  std::vector<int> stack;
  const int W1 = g.w + 1;
  for (int i0 = 0; i0 < g.h; ++i0) {
    for (int j0 = 0; j0 < g.w; ++j0) {
      const int32_t lab = g.at(i0, j0);
      if (lab == 0 || comp[size_t(i0) * size_t(g.w) + size_t(j0)] >= 0) continue;
      // flood fill one 4-connected component
      const int32_t id = ncomp++;
      std::vector<int> cells;
      stack.assign(1, i0 * g.w + j0);
      comp[size_t(i0 * g.w + j0)] = id;
      while (!stack.empty()) {
        const int c = stack.back();
        stack.pop_back();
        cells.push_back(c);
        const int ci = c / g.w, cj = c % g.w;
        const int ni[4] = {ci - 1, ci + 1, ci, ci}, nj[4] = {cj, cj, cj - 1, cj + 1};
        for (int k = 0; k < 4; ++k) {
          if (!g.inside(ni[k], nj[k])) continue;
          const int n = ni[k] * g.w + nj[k];
          if (g.label[size_t(n)] == lab && comp[size_t(n)] < 0) {
            comp[size_t(n)] = id;
            stack.push_back(n);
          }
        }
      }
      if (int(cells.size()) < min_cells) continue;
      auto in_comp = [&](int i, int j) {
        return g.inside(i, j) && comp[size_t(i) * size_t(g.w) + size_t(j)] == id;
      };
      // directed boundary edges, region on the left, in lattice coordinates
      struct Edge {
        int x0, y0, x1, y1;
      };
      std::vector<Edge> edges;
      for (int c : cells) {
        const int i = c / g.w, j = c % g.w;
        if (!in_comp(i - 1, j)) edges.push_back({j, i, j + 1, i});
        if (!in_comp(i, j + 1)) edges.push_back({j + 1, i, j + 1, i + 1});
        if (!in_comp(i + 1, j)) edges.push_back({j + 1, i + 1, j, i + 1});
        if (!in_comp(i, j - 1)) edges.push_back({j, i + 1, j, i});
      }
      // a total order, so that tracing does not depend on the sort's implementation
      std::sort(edges.begin(), edges.end(), [](const Edge& a, const Edge& b) {
        if (a.y0 != b.y0) return a.y0 < b.y0;
        if (a.x0 != b.x0) return a.x0 < b.x0;
        if (a.x1 != b.x1) return a.x1 < b.x1;
        return a.y1 < b.y1;
      });
      std::unordered_map<int, std::vector<int>> out_edges;
      for (size_t e = 0; e < edges.size(); ++e) out_edges[edges[e].y0 * W1 + edges[e].x0].push_back(int(e));
      std::vector<char> used(edges.size(), 0);
      struct LatticeRing {
        std::vector<std::pair<int, int>> pts;
        long long area2 = 0;
      };
      std::vector<LatticeRing> rings;
      for (size_t e0 = 0; e0 < edges.size(); ++e0) {
        if (used[e0]) continue;
        LatticeRing ring;
        int e = int(e0);
        while (!used[size_t(e)]) {
          used[size_t(e)] = 1;
          const Edge& cur = edges[size_t(e)];
          ring.pts.push_back({cur.x0, cur.y0});
          const std::vector<int>& cand = out_edges[cur.y1 * W1 + cur.x1];
          int next = -1;
          const int dx = cur.x1 - cur.x0, dy = cur.y1 - cur.y0;
          for (int c : cand) {
            if (used[size_t(c)]) continue;
            const int ox = edges[size_t(c)].x1 - edges[size_t(c)].x0, oy = edges[size_t(c)].y1 - edges[size_t(c)].y0;
            // at a pinch vertex take the left turn: rings touch, never cross themselves
            if (next < 0 || dx * oy - dy * ox > 0) next = c;
          }
          if (next < 0) break;
          e = next;
        }
        // drop collinear lattice points
        std::vector<std::pair<int, int>> pts;
        const size_t n = ring.pts.size();
        for (size_t k = 0; k < n; ++k) {
          const auto& a = ring.pts[(k + n - 1) % n];
          const auto& b = ring.pts[k];
          const auto& c = ring.pts[(k + 1) % n];
          const long long cr = (long long)(b.first - a.first) * (c.second - b.second) -
                               (long long)(b.second - a.second) * (c.first - b.first);
          if (cr != 0) pts.push_back(b);
        }
        ring.pts = pts;
        for (size_t k = 0; k < pts.size(); ++k) {
          const auto& a = pts[k];
          const auto& b = pts[(k + 1) % pts.size()];
          ring.area2 += (long long)a.first * b.second - (long long)a.second * b.first;
        }
        if (ring.pts.size() >= 4) rings.push_back(ring);
      }
      auto to_ring = [&](const LatticeRing& lr) {
        Ring r;
        for (const auto& p : lr.pts) r.push_back({f32(g.x0 + p.first * g.cell), f32(g.y0 + p.second * g.cell)});
        return r;
      };
      // the outer ring is the one of largest positive area; with the left-turn
      // rule all others are holes (clockwise)
      int outer = -1;
      for (size_t r = 0; r < rings.size(); ++r)
        if (rings[r].area2 > 0 && (outer < 0 || rings[r].area2 > rings[size_t(outer)].area2)) outer = int(r);
      if (outer < 0) continue;
      Polygon poly;
      poly.outer = to_ring(rings[size_t(outer)]);
      for (size_t r = 0; r < rings.size(); ++r) {
        if (int(r) == outer) continue;
        if (rings[r].area2 < 0) poly.holes.push_back(to_ring(rings[r]));
      }
      out.push_back(std::move(poly));
    }
  }
  return out;
}

}  // namespace gen
}  // namespace hexnav
