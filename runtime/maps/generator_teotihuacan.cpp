// teotihuacan: stepped pyramids and platforms along an avenue, on a 256 x 256
// grid. A free avenue runs the length of the map and ends at the plaza of the
// Pyramid of the Moon; the Pyramid of the Sun, the Ciudadela (an enclosure
// with a temple in its courtyard) and rows of smaller stepped platforms line
// the avenue, their stairs facing it. Every tier of a pyramid is its own
// polygon (a ring around the tier above it, which it touches), so the map is
// dense in small triangles. A random symmetry of the square orients it.
#include <algorithm>
#include <cmath>

#include "maps/generator_util.h"

namespace hexnav {
namespace gen {

namespace {

constexpr int kGrid = 256;

struct Builder {
  LabelGrid grid{kGrid, kGrid, 0.0, 0.0, 1.0 / kGrid};
  int next_label = 1;
  bool notched = true;
  int max_tiers = 5;
  int recess_every = 0;  // cells between talud recesses on a base (0: none)
};

// One stepped structure: base cells [x0, x1) x [y0, y1); `tiers` tiers, each
// inset by `step` cells; `face` is the side its stair faces (0 = -x, 1 = +x,
// 2 = -y, 3 = +y); a stairway polygon climbs the face when `stairway`.
void stepped_pyramid(Builder& b, int x0, int y0, int x1, int y1, int tiers, int step, int face,
                     bool stairway, GenRng& rng) {
  tiers = std::min(tiers, b.max_tiers);
  LabelGrid& g = b.grid;
  int below = 0;  // label under the current tier (0 = ground)
  // stair protrusion of the base toward the face
  const int w = x1 - x0, h = y1 - y0;
  const int along = (face < 2) ? h : w;
  const int sw = std::max(4, along * rng.range(22, 34) / 100);
  const int s0 = ((face < 2) ? y0 : x0) + (along - sw) / 2;
  const int depth = rng.range(3, 5);
  for (int t = 0; t < tiers; ++t) {
    const int in = t * step;
    const int tx0 = x0 + in, ty0 = y0 + in, tx1 = x1 - in, ty1 = y1 - in;
    if (tx1 - tx0 < 6 || ty1 - ty0 < 6) break;
    const int label = b.next_label++;
    g.fill(ty0, tx0, ty1, tx1, label);
    if (b.notched && (t == 0 || t + 1 == tiers)) {
      // recessed corners (tablero) at the base and the top
      const int n = std::max(1, std::min(3, step / 2));
      g.fill(ty0, tx0, ty0 + n, tx0 + n, below);
      g.fill(ty0, tx1 - n, ty0 + n, tx1, below);
      g.fill(ty1 - n, tx0, ty1, tx0 + n, below);
      g.fill(ty1 - n, tx1 - n, ty1, tx1, below);
    }
    if (t == 0 && b.notched && b.recess_every > 0) {
      // talud panels: shallow recesses along the base, clear of corners and stair
      const int e = b.recess_every;
      for (int side = 0; side < 4; ++side) {
        const bool along_x = side >= 2;
        const int lo = along_x ? tx0 : ty0, hi = along_x ? tx1 : ty1;
        for (int q = lo + 4 + rng.range(0, e / 2); q + 3 + 4 <= hi; q += e + rng.range(-1, 1)) {
          if (side == face && q + 3 + 2 > s0 && q - 2 < s0 + sw) continue;
          if (side == 0) g.fill(q, tx0, q + 3, tx0 + 1, below);
          if (side == 1) g.fill(q, tx1 - 1, q + 3, tx1, below);
          if (side == 2) g.fill(ty0, q, ty0 + 1, q + 3, below);
          if (side == 3) g.fill(ty1 - 1, q, ty1, q + 3, below);
        }
      }
    }
    if (t == 0) {
      if (face == 0) g.fill(s0, tx0 - depth, s0 + sw, tx0, label);
      if (face == 1) g.fill(s0, tx1, s0 + sw, tx1 + depth, label);
      if (face == 2) g.fill(ty0 - depth, s0, ty0, s0 + sw, label);
      if (face == 3) g.fill(ty1, s0, ty1 + depth, s0 + sw, label);
    }
    below = label;
  }
  if (stairway && tiers >= 3) {
    // the stairway climbs from the protrusion to the second-highest tier
    const int label = b.next_label++;
    const int reach = (tiers - 1) * step;
    const int ws = std::max(3, sw / 2), o = s0 + (sw - ws) / 2;
    if (face == 0) g.fill(o, x0 - depth, o + ws, x0 + reach, label);
    if (face == 1) g.fill(o, x1 - reach, o + ws, x1 + depth, label);
    if (face == 2) g.fill(y0 - depth, o, y0 + reach, o + ws, label);
    if (face == 3) g.fill(y1 - reach, o, y1 + depth, o + ws, label);
  }
}

// The Ciudadela: a square platform ring around a courtyard, open toward the
// avenue, with a stepped temple inside.
void ciudadela(Builder& b, int x0, int y0, int size, int face, GenRng& rng) {
  LabelGrid& g = b.grid;
  const int ring = rng.range(7, 10);
  const int label = b.next_label++;
  g.fill(y0, x0, y0 + size, x0 + size, label);
  g.fill(y0 + ring, x0 + ring, y0 + size - ring, x0 + size - ring, 0);
  // the gate
  const int gw = rng.range(10, 14), go = x0 + (size - gw) / 2, gy = y0 + (size - gw) / 2;
  if (face == 0) g.fill(gy, x0, gy + gw, x0 + ring, 0);
  if (face == 1) g.fill(gy, x0 + size - ring, gy + gw, x0 + size, 0);
  if (face == 2) g.fill(y0, go, y0 + ring, go + gw, 0);
  if (face == 3) g.fill(y0 + size - ring, go, y0 + size, go + gw, 0);
  // small platforms on the ring (the four mounds of each side)
  if (b.notched) {
    for (int k = 0; k < 4; ++k) {
      const int m = 4;
      const int off = ring / 2 - m / 2;
      const int pos = x0 + ring + k * (size - 2 * ring) / 4 + 2;
      const int mlabel = b.next_label++;
      g.fill(y0 + off, pos, y0 + off + m, pos + m, mlabel);
    }
  }
  const int inner = size - 2 * ring;
  const int ts = inner * rng.range(40, 55) / 100;
  const int tx = x0 + ring + (inner - ts) / 2, ty = y0 + ring + (inner - ts) / 2;
  stepped_pyramid(b, tx, ty, tx + ts, ty + ts, rng.range(2, 3), std::max(2, ts / 8), face, false, rng);
}

void apply_symmetry(LabelGrid& g, int sym) {
  LabelGrid out = g;
  for (int i = 0; i < g.h; ++i)
    for (int j = 0; j < g.w; ++j) {
      int a = i, b = j;
      if (sym & 1) std::swap(a, b);
      if (sym & 2) a = g.h - 1 - a;
      if (sym & 4) b = g.w - 1 - b;
      out.at(a, b) = g.at(i, j);
    }
  g = out;
}

}  // namespace

std::vector<Polygon> generate_teotihuacan(GenContext& ctx) {
  GenRng& rng = ctx.rng;
  const int P = ctx.budget.polygons, T = ctx.budget.triangles_per_polygon;
  Builder b;
  const bool rich = T >= 64 && P >= 24;
  b.notched = T >= 24;
  b.max_tiers = rich ? 5 : (P >= 6 ? 2 : 1);
  b.recess_every = rich ? 13 : 0;

  // the avenue: x in [ax0, ax1), from the south edge to the Moon's plaza
  const int aw = rng.range(14, 20);
  const int ax0 = rng.range(108, 132), ax1 = ax0 + aw;
  const int axis = (ax0 + ax1) / 2;

  // Pyramid of the Moon at the north end, stair facing south
  const int moon = rng.range(40, 50);
  const int moon_y0 = kGrid - 6 - moon;
  stepped_pyramid(b, axis - moon / 2, moon_y0, axis + moon / 2 + (moon & 1), moon_y0 + moon, rng.range(4, 5),
                  rng.range(4, 5), 2, rich, rng);
  if (!rich) {
    // simple budgets: the Moon, the Sun and a platform or two
    const int sun = rng.range(50, 64);
    const int sy0 = rng.range(70, 120);
    stepped_pyramid(b, ax1 + 12, sy0, ax1 + 12 + sun, sy0 + sun, 2, 6, 0, false, rng);
    const int ps = rng.range(24, 36);
    const int py0 = rng.range(30, 150);
    stepped_pyramid(b, ax0 - 12 - ps, py0, ax0 - 12, py0 + ps, 2, 5, 1, false, rng);
  } else {
    // Pyramid of the Sun on the east side, stair facing the avenue
    const int sun = rng.range(58, 70);
    const int sun_x0 = ax1 + rng.range(12, 20);
    const int sun_y0 = rng.range(96, 124);
    stepped_pyramid(b, sun_x0, sun_y0, sun_x0 + sun, sun_y0 + sun, 5, rng.range(5, 6), 0, true, rng);
    // the Ciudadela to the south-east
    const int cs = rng.range(62, 72);
    const int cx0 = ax1 + rng.range(10, 16);
    const int cy0 = rng.range(6, sun_y0 - cs - 6);
    const bool has_ciudadela = cy0 >= 6 && cx0 + cs < kGrid - 4;
    if (has_ciudadela) ciudadela(b, cx0, cy0, cs, 0, rng);
    // rows of platforms along both sides of the avenue
    for (int side = 0; side < 2; ++side) {
      int y = rng.range(6, 14);
      while (y < moon_y0 - 14) {
        const int depth = rng.range(18, 30), len = rng.range(16, 28);
        if (y + len > moon_y0 - 8) break;
        const int gap = rng.range(3, 6);
        int x0 = side == 0 ? ax0 - gap - depth : ax1 + gap;
        const int x1 = x0 + depth;
        bool blocked = false;
        if (side == 1) {
          // skip the Sun and the Ciudadela
          if (y < sun_y0 + sun + 4 && y + len + 4 > sun_y0) blocked = true;
          if (has_ciudadela && y < cy0 + cs + 4 && y + len + 4 > cy0) blocked = true;
        }
        if (!blocked && x0 >= 4 && x1 <= kGrid - 4) {
          const int tiers = rng.range(1, 3);
          stepped_pyramid(b, x0, y, x1, y + len, tiers, rng.range(3, 4), side == 0 ? 1 : 0, false, rng);
          // a second row behind, sometimes
          if (rng.coin(0.45)) {
            const int d2 = rng.range(16, 26);
            const int bx0 = side == 0 ? x0 - rng.range(6, 12) - d2 : x1 + rng.range(6, 12);
            if (bx0 >= 4 && bx0 + d2 <= kGrid - 4)
              stepped_pyramid(b, bx0, y + 2, bx0 + d2, y + len - 2, rng.range(1, 2), 3, side == 0 ? 1 : 0, false, rng);
          }
        }
        y += len + rng.range(6, 12);
      }
    }
    // small altars on the Moon plaza, either side of the avenue's end
    const int altars = rng.range(3, 6);
    for (int k = 0, tries = 0; k < altars && tries < 40; ++tries) {
      const int a = rng.range(6, 9);
      const int ay0 = rng.range(moon_y0 - 30, moon_y0 - 6 - a);
      const int side = rng.below(2);
      const int x0 = side == 0 ? ax0 - 4 - a - rng.range(0, 30) : ax1 + 4 + rng.range(0, 30);
      bool free = x0 >= 4 && x0 + a <= kGrid - 4;
      for (int i = ay0 - 2; free && i < ay0 + a + 2; ++i)
        for (int j = x0 - 2; free && j < x0 + a + 2; ++j)
          if (!b.grid.inside(i, j) || b.grid.at(i, j) != 0) free = false;
      if (!free) continue;
      stepped_pyramid(b, x0, ay0, x0 + a, ay0 + a, 1, 2, side == 0 ? 1 : 0, false, rng);
      ++k;
    }
  }
  apply_symmetry(b.grid, rng.below(8));
  fill_diagonal_pinches(b.grid);
  std::vector<Polygon> out = trace_label_grid(b.grid, 2);
  if (int(out.size()) > P) out.resize(size_t(P));
  return out;
}

}  // namespace gen
}  // namespace hexnav
