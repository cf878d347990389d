#pragma once
// The uniform grid over D = [0,1]^2 used for culling and collision: n x n
// cells, cell (i, j) covers [j/n, (j+1)/n] x [i/n, (i+1)/n], stored row-major
// (index i * n + j).
#include <cstdint>

#include "core/hd.h"

namespace hexnav {

struct CellRange {
  int32_t i0, i1, j0, j1;  // inclusive
};

// Column (or row) of coordinate v, clamped to [0, n-1]. floorf of a float
// product is identical on every backend.
HEXNAV_HD int32_t grid_coordinate(float v, int32_t n) {
  const float f = floorf(v * float(n));
  if (!(f >= 0.0f)) return 0;  // also catches NaN
  if (f >= float(n - 1)) return n - 1;
  return int32_t(f);
}

// Cells overlapping the box [x0, x1] x [y0, y1]. Boxes touching a cell line
// include both neighbours (conservative), since floor(v n) may round up.
HEXNAV_HD CellRange grid_cells_of_box(float x0, float y0, float x1, float y1, int32_t n) {
  CellRange c;
  c.j0 = grid_coordinate(x0, n);
  c.j1 = grid_coordinate(x1, n);
  c.i0 = grid_coordinate(y0, n);
  c.i1 = grid_coordinate(y1, n);
  // a coordinate exactly on (or rounded onto) a cell line belongs to both cells
  if (c.j0 > 0 && float(c.j0) >= x0 * float(n)) --c.j0;
  if (c.i0 > 0 && float(c.i0) >= y0 * float(n)) --c.i0;
  return c;
}

}  // namespace hexnav
