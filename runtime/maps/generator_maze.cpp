// maze: a perfect maze on an n x n grid of cells spanning D (n = 7 at the
// complex budget, so (n-1)^2 = 36 interior walls). Every interior wall is
// its own polygon; walls meet at the lattice posts, where the post square is
// cut along its diagonals into four wedges: a wall owns the wedge facing it
// and the wedges of absent walls that follow it counter-clockwise, so the
// walls touch (and stay separate polygons) but never overlap, and the maze is
// sealed. D's border is the maze's outer wall.
#include <algorithm>
#include <cmath>

#include "maps/generator_util.h"

namespace hexnav {
namespace gen {

namespace {

// Directions counter-clockwise from east: E, N, W, S.
const int kDx[4] = {1, 0, -1, 0};
const int kDy[4] = {0, 1, 0, -1};

struct MazeLayout {
  int n = 0;
  // wall_v[y][x]: wall between cell (x, y) and (x+1, y), x in [0, n-1)
  // wall_h[y][x]: wall between cell (x, y) and (x, y+1), y in [0, n-1)
  std::vector<char> wall_v, wall_h;
  bool v(int x, int y) const { return wall_v[size_t(y * (n - 1) + x)] != 0; }
  bool h(int x, int y) const { return wall_h[size_t(y * n + x)] != 0; }
};

// Recursive backtracker (iterative): a uniform random spanning tree it is
// not, but it gives the long winding corridors a maze is known for.
MazeLayout carve_maze(int n, GenRng& rng) {
  MazeLayout m;
  m.n = n;
  m.wall_v.assign(size_t(n * (n - 1)), 1);
  m.wall_h.assign(size_t(n * (n - 1)), 1);
  std::vector<char> seen(static_cast<size_t>(n * n), 0);
  std::vector<int> stack{rng.below(n * n)};
  seen[size_t(stack[0])] = 1;
  while (!stack.empty()) {
    const int c = stack.back(), cx = c % n, cy = c / n;
    int options[4], k = 0;
    for (int d = 0; d < 4; ++d) {
      const int nx = cx + kDx[d], ny = cy + kDy[d];
      if (nx >= 0 && ny >= 0 && nx < n && ny < n && !seen[size_t(ny * n + nx)]) options[k++] = d;
    }
    if (k == 0) {
      stack.pop_back();
      continue;
    }
    const int d = options[rng.below(k)];
    const int nx = cx + kDx[d], ny = cy + kDy[d];
    if (d == 0) m.wall_v[size_t(cy * (n - 1) + cx)] = 0;
    if (d == 2) m.wall_v[size_t(cy * (n - 1) + nx)] = 0;
    if (d == 1) m.wall_h[size_t(cy * n + cx)] = 0;
    if (d == 3) m.wall_h[size_t(ny * n + cx)] = 0;
    seen[size_t(ny * n + nx)] = 1;
    stack.push_back(ny * n + nx);
  }
  return m;
}

// Is there a wall leaving post (a, b) (lattice point, 0..n) in direction d?
// Boundary posts have walls along D's border, which are not polygons but
// still occupy their direction.
bool post_has_wall(const MazeLayout& m, int a, int b, int d) {
  const int n = m.n;
  const int ta = a + kDx[d], tb = b + kDy[d];
  if (ta < 0 || tb < 0 || ta > n || tb > n) return false;
  if (d == 0 || d == 2) {  // horizontal segment from (min(a,ta), b) along y = b
    const int x = std::min(a, ta);
    if (b == 0 || b == n) return true;  // along the border
    return m.h(x, b - 1);
  }
  const int y = std::min(b, tb);
  if (a == 0 || a == n) return true;
  return m.v(a - 1, y);
}

}  // namespace

std::vector<Polygon> generate_maze(GenContext& ctx) {
  const int P = ctx.budget.polygons;
  int n = 2;
  while (n < 7 && n * n <= P) ++n;  // (n-1)^2 interior walls <= P
  const MazeLayout m = carve_maze(n, ctx.rng);
  const double cell = 1.0 / n;
  const double h = f32(0.1 * cell);

  auto post_xy = [&](int a, int b) { return Vec2d{f32(a * cell), f32(b * cell)}; };
  // corner k of the post square (k = 0: angle 45 deg, then counter-clockwise)
  auto corner = [&](int a, int b, int k) {
    const Vec2d p = post_xy(a, b);
    const double sx[4] = {1, -1, -1, 1}, sy[4] = {1, 1, -1, -1};
    return Vec2d{f32(p.x + sx[k & 3] * h), f32(p.y + sy[k & 3] * h)};
  };
  // Where two walls meet at a post they share the joint from the post centre
  // to a corner; the joint is kinked (a mason's joggle) at a point both walls
  // compute alike, drawn once per post corner.
  std::vector<double> joggle(size_t((n + 1) * (n + 1) * 4));
  for (double& j : joggle) j = ctx.rng.coin(0.48) ? (ctx.rng.coin(0.5) ? 1.0 : -1.0) * ctx.rng.uniform(0.25, 0.4) : 0.0;
  auto has_kink = [&](int a, int b, int k) { return joggle[size_t(((b * (n + 1)) + a) * 4 + (k & 3))] != 0.0; };
  auto kink = [&](int a, int b, int k) {
    const Vec2d c = post_xy(a, b), q = corner(a, b, k);
    const Vec2d mid = (c + q) * 0.5, d = q - c;
    const double t = joggle[size_t(((b * (n + 1)) + a) * 4 + (k & 3))];
    return Vec2d{f32(mid.x - d.y * t), f32(mid.y + d.x * t)};
  };
  // A convex corner of a wall end (between two exposed sides of the post) is
  // bevelled: two points a quarter of the half-width from the corner.
  auto bevel = [&](Vec2d prev, Vec2d q, Vec2d next, Ring& out) {
    const double f = 0.25;
    out.push_back({f32(q.x + (prev.x - q.x) * f * h / std::sqrt(norm2(prev - q))),
                   f32(q.y + (prev.y - q.y) * f * h / std::sqrt(norm2(prev - q)))});
    out.push_back({f32(q.x + (next.x - q.x) * f * h / std::sqrt(norm2(next - q))),
                   f32(q.y + (next.y - q.y) * f * h / std::sqrt(norm2(next - q)))});
  };
  // The end of a wall at post (a, b) whose direction from the post is d: the
  // chain of the ring from the wall's left long edge around to its right
  // long edge, counter-clockwise around the wall.
  auto end_chain = [&](int a, int b, int d, Ring& out) {
    const bool boundary = a == 0 || b == 0 || a == n || b == n;
    if (boundary) {
      // the wall meets D's border: flat end on the border line
      const Vec2d p = post_xy(a, b);
      const Vec2d left = {-double(kDy[d]), double(kDx[d])};
      out.push_back({f32(p.x + left.x * h), f32(p.y + left.y * h)});
      out.push_back({f32(p.x - left.x * h), f32(p.y - left.y * h)});
      return;
    }
    // wedges owned: d, then the absent directions following it counter-clockwise
    int m_extra = 0;
    while (m_extra < 3 && !post_has_wall(m, a, b, (d + m_extra + 1) & 3)) ++m_extra;
    // corners from angle d*90+45 to (d+m_extra)*90+45, then the centre,
    // then corner d*90-45 (which starts the right long edge); corner k is
    // convex when directions k and k+1 are both exposed
    for (int k = 0; k <= m_extra; ++k) {
      const int ck = d + k;
      const bool convex = k >= 1 && k + 1 <= m_extra;
      if (convex) {
        bevel(corner(a, b, ck - 1), corner(a, b, ck), corner(a, b, ck + 1), out);
      } else {
        out.push_back(corner(a, b, ck));
      }
    }
    if (m_extra < 3) {
      if (has_kink(a, b, d + m_extra)) out.push_back(kink(a, b, d + m_extra));
      out.push_back(post_xy(a, b));
      if (has_kink(a, b, d + 3)) out.push_back(kink(a, b, d + 3));
      out.push_back(corner(a, b, d + 3));
    }
  };

  std::vector<Polygon> walls;
  auto add_wall = [&](int a0, int b0, int a1, int b1) {
    int d = 0;
    for (int k = 0; k < 4; ++k)
      if (a0 + kDx[k] == a1 && b0 + kDy[k] == b1) d = k;
    Ring ring;
    end_chain(a0, b0, d, ring);
    if (ctx.rng.coin(0.15)) {
      // a pilaster: a small buttress in the middle of the wall's right face
      const Vec2d pa = post_xy(a0, b0), pb = post_xy(a1, b1);
      const Vec2d u = (pb - pa) * double(n), rn{u.y, -u.x};  // |pb - pa| = 1 / n
      const double L = 1.0 / n;
      for (const auto& q : {std::pair<double, double>{0.42, 1.0}, {0.42, 1.7}, {0.58, 1.7}, {0.58, 1.0}})
        ring.push_back(round_f32(pa + u * (q.first * L) + rn * (q.second * h)));
    }
    end_chain(a1, b1, (d + 2) & 3, ring);
    Polygon p;
    p.outer = clean_ring(ring);
    walls.push_back(std::move(p));
  };
  for (int y = 0; y < n; ++y)
    for (int x = 0; x + 1 < n; ++x)
      if (m.v(x, y)) add_wall(x + 1, y, x + 1, y + 1);
  for (int y = 0; y + 1 < n; ++y)
    for (int x = 0; x < n; ++x)
      if (m.h(x, y)) add_wall(x, y + 1, x + 1, y + 1);
  return walls;
}

}  // namespace gen
}  // namespace hexnav
