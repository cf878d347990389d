#pragma once
// Pointy-top hexagonal lattice of circumradius s (DESIGN section 3), axial
// coordinates (q, r), cube coordinate s = -q - r.
#include <cstdint>

#include "core/hd.h"
#include "core/vec2.h"

namespace hexnav {

struct Axial {
  int32_t q = 0, r = 0;
};
HEXNAV_HD bool operator==(Axial a, Axial b) { return a.q == b.q && a.r == b.r; }

// sqrt(3) rounded to float32 once, so host and device use the same constant.
constexpr float kSqrt3 = 1.7320508075688772f;

// Cell centre c = [sqrt(3) s (q + r/2), 1.5 s r].
HEXNAV_HD Vec2 hex_center(Axial h, float s) {
  return {kSqrt3 * s * (float(h.q) + 0.5f * float(h.r)), 1.5f * s * float(h.r)};
}

// Cube rounding of fractional axial coordinates; ties resolved by the strict
// comparisons below, identically on every backend (rintf rounds half to even).
HEXNAV_HD Axial hex_round(float qf, float rf) {
  const float sf = -qf - rf;
  float q = rintf(qf), r = rintf(rf), s = rintf(sf);
  const float dq = fabsf(q - qf), dr = fabsf(r - rf), ds = fabsf(s - sf);
  if (dq > dr && dq > ds) {
    q = -r - s;
  } else if (dr > ds) {
    r = -q - s;
  }
  return {int32_t(q), int32_t(r)};
}

// The cell containing p (ego-frame units): fractional axial coordinates
// q = (x / sqrt(3) - y / 3) / s, r = (2 y / 3) / s, then cube rounding.
HEXNAV_HD Axial hex_cell_of(Vec2 p, float s) {
  const float qf = (p.x / kSqrt3 - p.y / 3.0f) / s;
  const float rf = (2.0f * p.y / 3.0f) / s;
  return hex_round(qf, rf);
}

// Hex distance from the origin, (|q| + |r| + |q + r|) / 2.
HEXNAV_HD int32_t hex_distance(Axial h) {
  const int32_t a = h.q < 0 ? -h.q : h.q, b = h.r < 0 ? -h.r : h.r;
  const int32_t c = h.q + h.r < 0 ? -(h.q + h.r) : h.q + h.r;
  return (a + b + c) / 2;
}

// The exact integer distance key q^2 + q r + r^2 = |c|^2 / (3 s^2).
HEXNAV_HD int32_t hex_distance_key(Axial h) { return h.q * h.q + h.q * h.r + h.r * h.r; }

// Number of cells with hex distance <= R: 1 + 3 R (R + 1).
HEXNAV_HD int32_t hex_cell_count(int32_t R) { return 1 + 3 * R * (R + 1); }

// Dense index in [0, hex_cell_count(R)) of a cell with hex_distance <= R:
// rows r = -R..R, within a row q ascending.
HEXNAV_HD int32_t hex_cell_index(Axial h, int32_t R) {
  int32_t offset = 0;
  for (int32_t r = -R; r < h.r; ++r) offset += 2 * R + 1 - (r < 0 ? -r : r);
  const int32_t q_min = -R > -h.r - R ? -R : -h.r - R;
  return offset + (h.q - q_min);
}

// Inverse of hex_cell_index.
HEXNAV_HD Axial hex_cell_at(int32_t index, int32_t R) {
  int32_t r = -R;
  for (;;) {
    const int32_t len = 2 * R + 1 - (r < 0 ? -r : r);
    if (index < len) break;
    index -= len;
    ++r;
  }
  const int32_t q_min = -R > -r - R ? -R : -r - R;
  return {q_min + index, r};
}

// The i-th cell (0 <= i < 6k) of the ring at hex distance k >= 1: start k
// steps along direction 4 (-1, +1), then walk the six sides in direction order.
HEXNAV_HD Axial hex_ring_cell(int32_t k, int32_t i) {
  // Axial directions, counter-clockwise starting east.
  const int32_t dq[6] = {1, 1, 0, -1, -1, 0};
  const int32_t dr[6] = {0, -1, -1, 0, 1, 1};
  Axial h{dq[4] * k, dr[4] * k};  // start k steps toward direction 4
  const int32_t side = i / k, step = i % k;
  for (int32_t d = 0; d < side; ++d) {
    h.q += dq[d] * k;
    h.r += dr[d] * k;
  }
  h.q += dq[side] * step;
  h.r += dr[side] * step;
  return h;
}

// Order of "nearer" cells for HEX's M nearest occupied cells: by the integer
// key, ties lower r, then lower q.
HEXNAV_HD bool hex_nearer(Axial a, Axial b) {
  const int32_t ka = hex_distance_key(a), kb = hex_distance_key(b);
  if (ka != kb) return ka < kb;
  if (a.r != b.r) return a.r < b.r;
  return a.q < b.q;
}

}  // namespace hexnav
