// dungeon: rooms and corridors carved out of solid rock on a 64 x 64 grid.
// Rooms are joined by a spanning tree of corridors plus a few extra ones, so
// loops leave rock islands; a few sealed vaults stay as holes in the rock,
// and fault lines split rock strata off the corners. The result is a few
// large obstacles, the main one holed by the whole room network.
#include <algorithm>
#include <cmath>

#include "maps/generator_util.h"

namespace hexnav {
namespace gen {

namespace {

constexpr int kGrid = 64;
constexpr int kRock = 1;

struct Room {
  int x0, y0, x1, y1;  // cells [x0, x1) x [y0, y1)
  int cx() const { return (x0 + x1) / 2; }
  int cy() const { return (y0 + y1) / 2; }
};

bool rooms_apart(const Room& a, const Room& b, int gap) {
  return a.x1 + gap <= b.x0 || b.x1 + gap <= a.x0 || a.y1 + gap <= b.y0 || b.y1 + gap <= a.y0;
}

void carve(LabelGrid& g, int x0, int y0, int x1, int y1) { g.fill(y0, x0, y1, x1, 0); }

// An L-shaped corridor of width `wc` from the centre of a to the centre of b.
void carve_corridor(LabelGrid& g, const Room& a, const Room& b, int wc, bool horizontal_first) {
  const int ax = a.cx(), ay = a.cy(), bx = b.cx(), by = b.cy();
  if (horizontal_first) {
    carve(g, std::min(ax, bx), ay, std::max(ax, bx) + wc, ay + wc);
    carve(g, bx, std::min(ay, by), bx + wc, std::max(ay, by) + wc);
  } else {
    carve(g, ax, std::min(ay, by), ax + wc, std::max(ay, by) + wc);
    carve(g, std::min(ax, bx), by, std::max(ax, bx) + wc, by + wc);
  }
}

}  // namespace

std::vector<Polygon> generate_dungeon(GenContext& ctx) {
  GenRng& rng = ctx.rng;
  const int P = ctx.budget.polygons, T = ctx.budget.triangles_per_polygon;
  // each room with its corridor adds about 10 vertices to the rock's hole
  const int max_rooms = std::max(1, std::min(8, (T - 4) / 12));
  const int n_rooms = std::min(max_rooms, rng.range(6, 8));
  const bool rich = T >= 120 && P >= 4;

  LabelGrid g(kGrid, kGrid, 0.0, 0.0, 1.0 / kGrid);
  g.fill(0, 0, kGrid, kGrid, kRock);

  std::vector<Room> rooms;
  for (int tries = 0; int(rooms.size()) < n_rooms && tries < 400; ++tries) {
    // few rooms (small budgets) are large ones
    const int lo = n_rooms <= 2 ? 16 : 6, hi = n_rooms <= 2 ? 26 : 13;
    const int w = rng.range(lo, hi), h = rng.range(lo, hi);
    const int x0 = rng.range(3, kGrid - 3 - w), y0 = rng.range(3, kGrid - 3 - h);
    const Room r{x0, y0, x0 + w, y0 + h};
    bool ok = true;
    for (const Room& o : rooms) ok = ok && rooms_apart(r, o, 4);
    if (ok) rooms.push_back(r);
  }
  for (const Room& r : rooms) carve(g, r.x0, r.y0, r.x1, r.y1);
  if (rooms.size() == 1 && T >= 10) {
    // the smallest budgets: one room and a corridor flush with its side (an L, 6 vertices)
    const Room& r = rooms[0];
    const int len = rng.range(8, 16);
    if (r.x1 + len < kGrid - 3) {
      carve(g, r.x1, r.y0, r.x1 + len, r.y0 + 2);
    } else {
      carve(g, r.x0 - len, r.y0, r.x0, r.y0 + 2);
    }
  }

  // corridors: Prim's spanning tree on centre distances, then extra links
  const int wc = 2;
  const size_t n = rooms.size();
  auto dist = [&](size_t i, size_t j) {
    return std::abs(rooms[i].cx() - rooms[j].cx()) + std::abs(rooms[i].cy() - rooms[j].cy());
  };
  std::vector<char> in_tree(n, 0);
  std::vector<std::pair<size_t, size_t>> links;
  if (n > 0) in_tree[0] = 1;
  for (size_t added = 1; added < n; ++added) {
    size_t bi = 0, bj = 0;
    int best = 1 << 30;
    for (size_t i = 0; i < n; ++i)
      for (size_t j = 0; j < n; ++j)
        if (in_tree[i] && !in_tree[j] && dist(i, j) < best) best = dist(i, j), bi = i, bj = j;
    in_tree[bj] = 1;
    links.push_back({bi, bj});
  }
  if (rich && n >= 4) {
    const int extra = rng.range(1, 3);
    for (int e = 0; e < extra; ++e) {
      const size_t i = size_t(rng.below(int(n))), j = size_t(rng.below(int(n)));
      if (i != j) links.push_back({i, j});
    }
  }
  for (const auto& l : links) carve_corridor(g, rooms[l.first], rooms[l.second], wc, rng.coin(0.5));

  if (rich) {
    // sealed vaults: small chambers well inside the rock
    const int vaults = rng.range(2, 4);
    for (int v = 0, tries = 0; v < vaults && tries < 200; ++tries) {
      const int w = rng.range(3, 5), h = rng.range(3, 5);
      const int x0 = rng.range(3, kGrid - 3 - w), y0 = rng.range(3, kGrid - 3 - h);
      bool ok = true;
      for (int i = y0 - 3; i < y0 + h + 3 && ok; ++i)
        for (int j = x0 - 3; j < x0 + w + 3 && ok; ++j)
          if (!g.inside(i, j) || g.at(i, j) != kRock) ok = false;
      if (!ok) continue;
      carve(g, x0, y0, x0 + w, y0 + h);
      ++v;
    }
    // fault lines: a jagged staircase cutting a rock stratum off a corner,
    // kept three cells away from any carved cell
    const int faults = rng.range(1, 3);
    for (int f = 0, tries = 0; f < faults && tries < 12; ++tries) {
      const int corner = rng.below(4);
      const int label = 2 + f;  // strata touch the main rock: separate polygons
      // work in the corner's frame: (i, j) -> grid cell
      auto cell = [&](int i, int j) -> std::pair<int, int> {
        const int gi = (corner & 1) ? kGrid - 1 - i : i;
        const int gj = (corner & 2) ? kGrid - 1 - j : j;
        return {gi, gj};
      };
      auto rock_near = [&](int i, int j) {
        for (int di = -3; di <= 3; ++di)
          for (int dj = -3; dj <= 3; ++dj) {
            const auto c = cell(i + di, j + dj);
            if (g.inside(c.first, c.second) && g.at(c.first, c.second) != kRock) return false;
          }
        return true;
      };
      // staircase: row i of the stratum holds columns [0, width(i))
      int width = rng.range(8, 20);
      const int height = rng.range(8, 20);
      std::vector<int> widths;
      for (int i = 0; i < height && width > 0; ++i) {
        if (rng.coin(0.6)) width -= rng.range(1, 3);
        widths.push_back(std::max(0, width));
      }
      bool ok = true;
      for (size_t i = 0; i < widths.size() && ok; ++i)
        for (int j = 0; j < widths[i] && ok; ++j)
          if (!rock_near(int(i), j)) ok = false;
      if (!ok || widths.empty()) continue;
      bool overlaps = false;
      for (size_t i = 0; i < widths.size(); ++i)
        for (int j = 0; j < widths[i]; ++j) {
          const auto c = cell(int(i), j);
          if (g.at(c.first, c.second) != kRock) overlaps = true;
        }
      if (overlaps) continue;  // that corner has its stratum already
      for (size_t i = 0; i < widths.size(); ++i)
        for (int j = 0; j < widths[i]; ++j) {
          const auto c = cell(int(i), j);
          g.at(c.first, c.second) = label;
        }
      ++f;
    }
  }
  fill_diagonal_pinches(g);
  return trace_label_grid(g, 2);
}

}  // namespace gen
}  // namespace hexnav
