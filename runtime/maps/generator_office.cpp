// office: a floor plan on a 256 x 256 grid. One or two corridors cross the
// floor; the wings beside them are split recursively (binary space
// partition) into rooms. Walls are two cells thin; every partition wall has a
// door, and every room along a corridor opens onto it, so all rooms are
// reachable. Door jambs and pilasters give the walls their detail. Walls
// joined without a door between them form one polygon.
#include <algorithm>
#include <cmath>

#include "maps/generator_util.h"

namespace hexnav {
namespace gen {

namespace {

constexpr int kGrid = 256;
constexpr int kWall = 2;
constexpr int kWallLabel = 1;

struct Rect {
  int x0, y0, x1, y1;  // cells [x0, x1) x [y0, y1)
  int w() const { return x1 - x0; }
  int h() const { return y1 - y0; }
};

// A door: cells [lo, hi) along a wall at `pos` (x for a vertical wall, y for
// a horizontal one), thickness kWall.
struct Door {
  bool vertical;
  int pos, lo, hi;
};

struct OfficePlan {
  LabelGrid grid{kGrid, kGrid, 0.0, 0.0, 1.0 / kGrid};
  std::vector<Door> doors;
  std::vector<Rect> rooms;
  std::vector<Door> walls;  // every wall: vertical or not, pos, span [lo, hi)
  int door_width = 10;
  int min_room = 36;
  int max_room = 96;
  double optional_door = 0.2;
};

void wall_h(OfficePlan& p, int y, int x0, int x1) {
  p.grid.fill(y, x0, y + kWall, x1, kWallLabel);
  p.walls.push_back({false, y, x0, x1});
}
void wall_v(OfficePlan& p, int x, int y0, int y1) {
  p.grid.fill(y0, x, y1, x + kWall, kWallLabel);
  p.walls.push_back({true, x, y0, y1});
}

// Pilasters: short buttresses on one face of a wall, every `spacing` cells,
// kept clear of the wall's ends and of its doors.
void add_pilasters(OfficePlan& p, int spacing, GenRng& rng) {
  for (const Door& w : p.walls) {
    for (int at = w.lo + rng.range(spacing / 3, spacing); at + 12 < w.hi; at += spacing + rng.range(-6, 6)) {
      if (at < w.lo + 8) continue;
      bool clear = true;
      for (const Door& d : p.doors)
        if (d.vertical == w.vertical && d.pos == w.pos && at + 3 + 5 > d.lo && at - 5 < d.hi) clear = false;
      if (!clear) continue;
      const int side = rng.coin(0.5) ? kWall : -2;
      if (w.vertical) {
        p.grid.fill(at, w.pos + side, at + 3, w.pos + side + 2, kWallLabel);
      } else {
        p.grid.fill(w.pos + side, at, w.pos + side + 2, at + 3, kWallLabel);
      }
    }
  }
}

// Is coordinate `c` (a split position along a wall at `pos`) clear of the
// doors of walls that the new wall will meet?
bool clear_of_doors(const OfficePlan& p, bool vertical_split, int c, const Rect& r) {
  for (const Door& d : p.doors) {
    // a vertical split at x = c meets horizontal walls at y = r.y0 - kWall, r.y1
    if (vertical_split && !d.vertical && (d.pos == r.y0 - kWall || d.pos == r.y1) && c + kWall + 3 > d.lo &&
        c - 3 < d.hi)
      return false;
    if (!vertical_split && d.vertical && (d.pos == r.x0 - kWall || d.pos == r.x1) && c + kWall + 3 > d.lo &&
        c - 3 < d.hi)
      return false;
  }
  return true;
}

// Sides of a room that face a corridor (bits).
enum : int { kCorrX0 = 1, kCorrX1 = 2, kCorrY0 = 4, kCorrY1 = 8 };

// Splits room `r` recursively; walls go inside r. `corr` says which sides of
// r face a corridor: a wall between two rooms that both open onto a corridor
// needs no door of its own, and gets one only sometimes.
void split_rooms(OfficePlan& p, const Rect& r, int corr, GenRng& rng, int depth) {
  const bool can_v = r.w() >= 2 * p.min_room + kWall, can_h = r.h() >= 2 * p.min_room + kWall;
  const bool want = (r.w() > p.max_room || r.h() > p.max_room) && depth < 8;
  if (!want || (!can_v && !can_h)) {
    p.rooms.push_back(r);
    return;
  }
  bool vertical = r.w() >= r.h();
  if (vertical && !can_v) vertical = false;
  if (!vertical && !can_h) vertical = true;
  const int len = vertical ? r.w() : r.h();
  int c = -1;
  for (int tries = 0; tries < 20 && c < 0; ++tries) {
    const int cand = (vertical ? r.x0 : r.y0) + rng.range(p.min_room, len - p.min_room - kWall);
    if (clear_of_doors(p, vertical, cand, r)) c = cand;
  }
  if (c < 0) {
    p.rooms.push_back(r);
    return;
  }
  const int span0 = vertical ? r.y0 : r.x0, span1 = vertical ? r.y1 : r.x1;
  if (vertical) {
    wall_v(p, c, r.y0, r.y1);
  } else {
    wall_h(p, c, r.x0, r.x1);
  }
  // one door in the new wall, away from its ends
  const bool both_on_corridor = vertical ? (corr & (kCorrY0 | kCorrY1)) != 0 : (corr & (kCorrX0 | kCorrX1)) != 0;
  if (!both_on_corridor || rng.coin(p.optional_door)) {
    const int lo = span0 + rng.range(4, std::max(4, span1 - span0 - p.door_width - 4));
    p.doors.push_back({vertical, c, lo, lo + p.door_width});
  }
  const Rect a = vertical ? Rect{r.x0, r.y0, c, r.y1} : Rect{r.x0, r.y0, r.x1, c};
  const Rect b = vertical ? Rect{c + kWall, r.y0, r.x1, r.y1} : Rect{r.x0, c + kWall, r.x1, r.y1};
  split_rooms(p, a, vertical ? corr & ~kCorrX1 : corr & ~kCorrY1, rng, depth + 1);
  split_rooms(p, b, vertical ? corr & ~kCorrX0 : corr & ~kCorrY0, rng, depth + 1);
}

void cut_door(OfficePlan& p, const Door& d) {
  if (d.vertical) {
    p.grid.fill(d.lo, d.pos, d.hi, d.pos + kWall, 0);
  } else {
    p.grid.fill(d.pos, d.lo, d.pos + kWall, d.hi, 0);
  }
}

// Door jambs: the wall thickens by one cell on both faces beside a door.
void add_jambs(OfficePlan& p, const Door& d, int len) {
  if (d.vertical) {
    p.grid.fill(d.lo - len, d.pos - 1, d.lo, d.pos + kWall + 1, kWallLabel);
    p.grid.fill(d.hi, d.pos - 1, d.hi + len, d.pos + kWall + 1, kWallLabel);
  } else {
    p.grid.fill(d.pos - 1, d.lo - len, d.pos + kWall + 1, d.lo, kWallLabel);
    p.grid.fill(d.pos - 1, d.hi, d.pos + kWall + 1, d.hi + len, kWallLabel);
  }
}

}  // namespace

std::vector<Polygon> generate_office(GenContext& ctx) {
  GenRng& rng = ctx.rng;
  const int P = ctx.budget.polygons, T = ctx.budget.triangles_per_polygon;
  OfficePlan p;
  const bool rich = T >= 100 && P >= 12;
  if (!rich) {
    p.max_room = P >= 6 ? 130 : 256;
    p.min_room = 60;
  }
  const int wc = rng.range(14, 18);
  const int yc = rng.range(96, 160 - wc);
  const bool cross_corridor = rich && rng.coin(0.5);
  const int xc = rng.range(88, 168 - wc);

  // wings: the corridor walls run along the corridor's edges, inside the wings
  std::vector<Rect> wings;
  auto add_wing = [&](int x0, int y0, int x1, int y1) { wings.push_back({x0, y0, x1, y1}); };
  if (cross_corridor) {
    add_wing(0, 0, xc, yc);
    add_wing(xc + wc, 0, kGrid, yc);
    add_wing(0, yc + wc, xc, kGrid);
    add_wing(xc + wc, yc + wc, kGrid, kGrid);
  } else {
    add_wing(0, 0, kGrid, yc);
    add_wing(0, yc + wc, kGrid, kGrid);
  }
  std::vector<Rect> interiors;
  std::vector<int> interior_corr;
  for (const Rect& w : wings) {
    Rect in = w;
    int corr = 0;
    // the corridor sides of the wing carry a wall
    if (w.y1 == yc) {
      wall_h(p, yc - kWall, w.x0, w.x1);
      in.y1 -= kWall;
      corr |= kCorrY1;
    }
    if (w.y0 == yc + wc) {
      wall_h(p, yc + wc, w.x0, w.x1);
      in.y0 += kWall;
      corr |= kCorrY0;
    }
    if (cross_corridor && w.x1 == xc) {
      wall_v(p, xc - kWall, w.y0, w.y1);
      in.x1 -= kWall;
      corr |= kCorrX1;
    }
    if (cross_corridor && w.x0 == xc + wc) {
      wall_v(p, xc + wc, w.y0, w.y1);
      in.x0 += kWall;
      corr |= kCorrX0;
    }
    interiors.push_back(in);
    interior_corr.push_back(corr);
  }
  for (size_t i = 0; i < interiors.size(); ++i) split_rooms(p, interiors[i], interior_corr[i], rng, 0);

  // every room along a corridor gets a door onto it
  for (const Rect& r : p.rooms) {
    auto corridor_door = [&](bool vertical, int pos, int span0, int span1) {
      if (span1 - span0 < p.door_width + 8) return;
      const int lo = span0 + rng.range(4, span1 - span0 - p.door_width - 4);
      p.doors.push_back({vertical, pos, lo, lo + p.door_width});
    };
    if (r.y1 == yc - kWall) corridor_door(false, yc - kWall, r.x0, r.x1);
    if (r.y0 == yc + wc + kWall) corridor_door(false, yc + wc, r.x0, r.x1);
    if (cross_corridor && r.x1 == xc - kWall) corridor_door(true, xc - kWall, r.y0, r.y1);
    if (cross_corridor && r.x0 == xc + wc + kWall) corridor_door(true, xc + wc, r.y0, r.y1);
  }
  if (rich) {
    for (const Door& d : p.doors) add_jambs(p, d, 2);
    add_pilasters(p, 44, rng);
  }
  for (const Door& d : p.doors) cut_door(p, d);
  fill_diagonal_pinches(p.grid);
  return trace_label_grid(p.grid, 4);
}

}  // namespace gen
}  // namespace hexnav
