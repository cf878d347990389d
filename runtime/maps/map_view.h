#pragma once
// A prepared map as step and observation code sees it: plain pointers into
// host memory (CPU backend) or device memory (CUDA backend), so one
// host-device function serves both.
#include <cstdint>

#include "core/grid.h"
#include "core/hd.h"
#include "core/predicates.h"
#include "geom/polygon.h"

namespace hexnav {

struct MapView {
  // obstacle triangles
  const Triangle* triangles = nullptr;  // [T] CCW
  const float* area = nullptr;          // [T] triangle_signed_area
  const Vec2* centroid = nullptr;       // [T] triangle_centroid
  int32_t num_triangles = 0;            // T

  // uniform grid over D (core/grid.h): every cell a triangle's box overlaps
  int32_t grid_cells = 0;                   // n
  const int32_t* cell_start = nullptr;      // [n*n + 1]
  const int32_t* cell_triangles = nullptr;  // triangle ids
  // the same grid listing each triangle once, in the cell of its centroid
  const int32_t* centroid_cell_start = nullptr;      // [n*n + 1]
  const int32_t* centroid_cell_triangles = nullptr;  // [T] triangle ids

  // free space
  const Triangle* free_triangles = nullptr;  // [F]
  const float* free_area_cdf = nullptr;      // [F], last = 1
  const int32_t* free_area_guide = nullptr;  // [2^free_guide_bits + 1] (core/sampling.h)
  int32_t free_guide_bits = 0;
  int32_t num_free = 0;                      // F
  // connected components (PreparedMap): the goal is drawn from the start's
  const int32_t* free_component = nullptr;   // [F] non-decreasing
  const int32_t* component_first = nullptr;  // [C + 1]
  const float* component_cdf = nullptr;      // [F], last of each component = 1
  int32_t num_components = 0;                // C
  // two points at the sampler's clearance, found when the map was prepared:
  // the last resort of the reset sampler, so a reset never loops forever
  Vec2 fallback_start, fallback_goal;
};

// The grid cells a segment's blocked test visits: the rows of the segment's
// bounding box, and within row i only the columns of the segment's x-extent
// in that row, widened by one cell against rounding, so a long segment
// visits O(n) cells, not O(n^2). Candidates never decide: any superset of
// the cells the segment touches gives the same answer.
struct SegmentCells {
  Vec2 p, q;
  float ylo, yhi;
  CellRange box;
  int32_t n;

  HEXNAV_HD SegmentCells(Vec2 p_, Vec2 q_, int32_t n_) : p(p_), q(q_), n(n_) {
    const float xlo = p.x < q.x ? p.x : q.x, xhi = p.x < q.x ? q.x : p.x;
    ylo = p.y < q.y ? p.y : q.y;
    yhi = p.y < q.y ? q.y : p.y;
    box = grid_cells_of_box(xlo, ylo, xhi, yhi, n);
  }
  HEXNAV_HD int32_t rows() const { return box.i1 - box.i0 + 1; }
  // The columns [*j0, *j1] visited in row i (box.i0 <= i <= box.i1).
  HEXNAV_HD void columns(int32_t i, int32_t* j0, int32_t* j1) const {
    *j0 = box.j0;
    *j1 = box.j1;
    if (p.y == q.y) return;
    const float band_lo = float(i) / float(n), band_hi = float(i + 1) / float(n);
    const float y0 = band_lo > ylo ? band_lo : ylo, y1 = band_hi < yhi ? band_hi : yhi;
    const float xa = p.x + (q.x - p.x) * ((y0 - p.y) / (q.y - p.y));
    const float xb = p.x + (q.x - p.x) * ((y1 - p.y) / (q.y - p.y));
    const int32_t ja = grid_coordinate(xa < xb ? xa : xb, n) - 1;
    const int32_t jb = grid_coordinate(xa < xb ? xb : xa, n) + 1;
    if (ja > *j0) *j0 = ja;
    if (jb < *j1) *j1 = jb;
  }
};

// The closed segment [p, q] meets an obstacle triangle listed in row i of
// its cells (SegmentCells), decided by the shared predicate.
HEXNAV_HD bool segment_meets_row(const MapView& m, const SegmentCells& cells, int32_t i) {
  int32_t j0, j1;
  cells.columns(i, &j0, &j1);
  for (int32_t j = j0; j <= j1; ++j) {
    const int32_t cell = i * m.grid_cells + j;
    for (int32_t k = m.cell_start[cell]; k < m.cell_start[cell + 1]; ++k) {
      const Triangle& t = m.triangles[m.cell_triangles[k]];
      if (segment_meets_triangle(cells.p, cells.q, t.a, t.b, t.c)) return true;
    }
  }
  return false;
}

// The closed segment [p, q] leaves D or meets an obstacle triangle, decided
// by the shared predicate over the triangles listed in the grid cells the
// segment passes through (the CUDA path; the CPU path finds candidates with
// Embree and decides with the same predicate; the CUDA reset sampler splits
// the rows over the threads of a reset's group of warps).
HEXNAV_HD bool segment_blocked_grid(const MapView& m, Vec2 p, Vec2 q) {
  if (!segment_inside_domain(p, q)) return true;
  const SegmentCells cells(p, q, m.grid_cells);
  for (int32_t i = cells.box.i0; i <= cells.box.i1; ++i) {
    if (segment_meets_row(m, cells, i)) return true;
  }
  return false;
}

// Squared distance from p to the closed segment [a, b], in double.
HEXNAV_HD double point_segment_distance2(Vec2 p, Vec2 a, Vec2 b) {
  const double abx = double(b.x) - double(a.x), aby = double(b.y) - double(a.y);
  const double apx = double(p.x) - double(a.x), apy = double(p.y) - double(a.y);
  const double len2 = abx * abx + aby * aby;
  double t = len2 > 0 ? (apx * abx + apy * aby) / len2 : 0.0;
  t = t < 0 ? 0 : (t > 1 ? 1 : t);
  const double dx = apx - t * abx, dy = apy - t * aby;
  return dx * dx + dy * dy;
}

// A lower bound on the distance from p to triangle t: how far p lies outside
// the triangle's bounding box along x or y (<= 0 inside the box).
HEXNAV_HD double box_gap(Vec2 p, const Triangle& t) {
  const TriangleBox b = triangle_box(t.a, t.b, t.c);
  const double gx = double(b.xlo) - p.x > double(p.x) - b.xhi ? double(b.xlo) - p.x : double(p.x) - b.xhi;
  const double gy = double(b.ylo) - p.y > double(p.y) - b.yhi ? double(b.ylo) - p.y : double(p.y) - b.yhi;
  return gx > gy ? gx : gy;
}

// p is at distance >= clearance from the border of D.
HEXNAV_HD bool inside_clearance_of_border(Vec2 p, float clearance) {
  return p.x >= clearance && p.x <= 1.0f - clearance && p.y >= clearance && p.y <= 1.0f - clearance;
}

// Obstacle triangle t holds p or comes closer than the clearance. A triangle
// whose bounding box lies more than the clearance away is passed over: it
// can neither hold p nor come that close, and the 0.1 % margin is far above
// the rounding of the distances in double, so this never changes the answer.
HEXNAV_HD bool triangle_violates_clearance(Vec2 p, const Triangle& t, float clearance) {
  if (box_gap(p, t) > 1.001 * double(clearance)) return false;
  if (point_in_triangle(p, t.a, t.b, t.c)) return true;
  const double c2 = double(clearance) * double(clearance);
  return point_segment_distance2(p, t.a, t.b) < c2 || point_segment_distance2(p, t.b, t.c) < c2 ||
         point_segment_distance2(p, t.c, t.a) < c2;
}

HEXNAV_HD CellRange clearance_cells(Vec2 p, float clearance, int32_t n) {
  return grid_cells_of_box(p.x - clearance, p.y - clearance, p.x + clearance, p.y + clearance, n);
}

// The walk over the triangles listed in the grid cells of p's clearance box,
// a triangle or a cell at a time, until one violates the clearance (clear =
// false) or all have been seen (clear = true).
struct ClearanceWalk {
  Vec2 p;
  CellRange r;
  int32_t i, j, k, end;
  bool done, clear;

  HEXNAV_HD ClearanceWalk(const MapView& m, Vec2 p_, float clearance) : p(p_) {
    done = !inside_clearance_of_border(p, clearance);
    clear = !done;
    r = clearance_cells(p, clearance, m.grid_cells);
    i = r.i0;
    j = r.j0;
    k = end = 0;
    if (!done) open_cell(m);
  }
  HEXNAV_HD void open_cell(const MapView& m) {
    const int32_t cell = i * m.grid_cells + j;
    k = m.cell_start[cell];
    end = m.cell_start[cell + 1];
  }
  HEXNAV_HD void advance(const MapView& m, float clearance) {
    if (k < end) {
      if (triangle_violates_clearance(p, m.triangles[m.cell_triangles[k]], clearance)) {
        done = true;
        clear = false;
      }
      ++k;
      return;
    }
    if (++j > r.j1) {
      j = r.j0;
      if (++i > r.i1) {
        done = true;  // every cell walked, nothing too close
        return;
      }
    }
    open_cell(m);
  }
};

// p is at distance >= clearance from the border of D and from every obstacle
// triangle (and inside none).
HEXNAV_HD bool has_clearance(const MapView& m, Vec2 p, float clearance) {
  ClearanceWalk w(m, p, clearance);
  while (!w.done) w.advance(m, clearance);
  return w.clear;
}

// has_clearance(m, p, c) && has_clearance(m, q, c), the two walks advanced
// together: on the GPU their dependent loads overlap, so a try's clearance
// costs the longer walk rather than the sum of both.
HEXNAV_HD bool both_have_clearance(const MapView& m, Vec2 p, Vec2 q, float clearance) {
  ClearanceWalk a(m, p, clearance), b(m, q, clearance);
  while (!(a.done && b.done)) {
    if (!a.done) a.advance(m, clearance);
    if (!b.done) b.advance(m, clearance);
    if ((a.done && !a.clear) || (b.done && !b.clear)) return false;
  }
  return a.clear && b.clear;
}

}  // namespace hexnav
