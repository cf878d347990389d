#pragma once
// Observation formulas of DESIGN section 3, written once for every backend.
// Selection (which triangles and cells are kept) is defined by exact keys,
// so backends may select with different algorithms; every float that lands
// in an observation comes from the functions below.
#include <cstdint>

#include "core/hd.h"
#include "core/hex.h"
#include "core/vec2.h"
#include "geom/polygon.h"

namespace hexnav {

constexpr int32_t kTriangleFeatures = 12;
constexpr int32_t kNavFeatures = 7;

// ------------------------------------------------------------ ordering keys

// HEX per-cell order: larger area first, ties lower triangle index first.
HEXNAV_HD bool hex_keep_before(float area_a, int32_t index_a, float area_b, int32_t index_b) {
  return area_a > area_b || (area_a == area_b && index_a < index_b);
}

// TRIS order: squared world-frame centroid distance to the agent, ties lower index.
HEXNAV_HD float tris_distance2(Vec2 centroid, Vec2 agent) {
  const float dx = centroid.x - agent.x, dy = centroid.y - agent.y;
  return dx * dx + dy * dy;
}
HEXNAV_HD bool tris_keep_before(float d2_a, int32_t index_a, float d2_b, int32_t index_b) {
  return d2_a < d2_b || (d2_a == d2_b && index_a < index_b);
}

// ---------------------------------------------------------------- features

HEXNAV_HD float edge_length(Vec2 a, Vec2 b) {
  const float dx = b.x - a.x, dy = b.y - a.y;
  return sqrtf(dx * dx + dy * dy);
}

// The 12 features of one triangle: vertices a, b, c and the centroid
// relative to `origin` (ego frame), the edge lengths |b-a|, |c-b|, |a-c| of
// the ego-frame triangle, each divided by s, and the signed area (the map's
// stored world-frame area, which rotation preserves) divided by s^2.
// HEX uses the cell centre as origin; TRIS the agent (origin 0).
HEXNAV_HD void triangle_features(const EgoFrame& frame, const Triangle& t, float area, Vec2 ego_centroid,
                                 Vec2 origin, float s, float* out) {
  const Vec2 a = to_ego(frame, t.a), b = to_ego(frame, t.b), c = to_ego(frame, t.c);
  out[0] = (a.x - origin.x) / s;
  out[1] = (a.y - origin.y) / s;
  out[2] = (b.x - origin.x) / s;
  out[3] = (b.y - origin.y) / s;
  out[4] = (c.x - origin.x) / s;
  out[5] = (c.y - origin.y) / s;
  out[6] = (ego_centroid.x - origin.x) / s;
  out[7] = (ego_centroid.y - origin.y) / s;
  out[8] = edge_length(a, b) / s;
  out[9] = edge_length(b, c) / s;
  out[10] = edge_length(c, a) / s;
  out[11] = area / (s * s);
}

// nav = [cos theta, sin theta, x, y, g_ego_x / scale, g_ego_y / scale, |g - x| / scale]:
// scale = s for HEX and TRIS, sqrt(2) rho for RASTER.
HEXNAV_HD void nav_features(const EgoFrame& frame, Vec2 goal, float length, float scale, float* out) {
  const Vec2 g = to_ego(frame, goal);
  out[0] = frame.cos_theta;
  out[1] = frame.sin_theta;
  out[2] = frame.origin.x;
  out[3] = frame.origin.y;
  out[4] = g.x / scale;
  out[5] = g.y / scale;
  out[6] = length / scale;
}

// HEX cell centre in the output (ego frame, divided by s).
HEXNAV_HD Vec2 hex_center_feature(Axial h, float s) {
  const Vec2 c = hex_center(h, s);
  return {c.x / s, c.y / s};
}

// ------------------------------------------------------------------ raster

// World point sampled by global pixel (i, j) of a G x G map.
HEXNAV_HD Vec2 raster_global_point(int32_t i, int32_t j, int32_t G) {
  return {(float(j) + 0.5f) / float(G), (float(i) + 0.5f) / float(G)};
}

// Ego point sampled by local pixel (i, j) of a P x P crop of half-width rho.
HEXNAV_HD Vec2 raster_local_point(int32_t i, int32_t j, int32_t P, float rho) {
  const float step = 2.0f * rho / float(P);
  return {-rho + (float(j) + 0.5f) * step, -rho + (float(i) + 0.5f) * step};
}

// Agent and goal channels: 1 where the pixel centre lies within `radius`
// (= max(epsilon, pixel size)) of the point.
HEXNAV_HD float raster_marker(Vec2 pixel, Vec2 point, float radius) {
  const float dx = pixel.x - point.x, dy = pixel.y - point.y;
  return dx * dx + dy * dy <= radius * radius ? 1.0f : 0.0f;
}

// SDF channel value: signed distance / 0.1, clipped to [-1, 1].
HEXNAV_HD float raster_sdf_value(float signed_distance) {
  const float v = signed_distance / 0.1f;
  return v < -1.0f ? -1.0f : (v > 1.0f ? 1.0f : v);
}

// Bilinear read of an n x n grid of centre samples over D at world point p
// (sample (i, j) sits at ((j + 0.5)/n, (i + 0.5)/n)). Outside D the value is
// `outside`; inside, indices clamp to the grid's edge.
HEXNAV_HD float bilinear_centre_grid(const float* grid, int32_t n, Vec2 p, float outside) {
  if (!(p.x >= 0.0f && p.x <= 1.0f && p.y >= 0.0f && p.y <= 1.0f)) return outside;
  const float u = p.x * float(n) - 0.5f, v = p.y * float(n) - 0.5f;
  const float fu = floorf(u), fv = floorf(v);
  const float tu = u - fu, tv = v - fv;
  int32_t j0 = int32_t(fu), i0 = int32_t(fv);
  int32_t j1 = j0 + 1, i1 = i0 + 1;
  j0 = j0 < 0 ? 0 : (j0 > n - 1 ? n - 1 : j0);
  j1 = j1 < 0 ? 0 : (j1 > n - 1 ? n - 1 : j1);
  i0 = i0 < 0 ? 0 : (i0 > n - 1 ? n - 1 : i0);
  i1 = i1 < 0 ? 0 : (i1 > n - 1 ? n - 1 : i1);
  const float top = grid[i0 * n + j0] + tu * (grid[i0 * n + j1] - grid[i0 * n + j0]);
  const float bottom = grid[i1 * n + j0] + tu * (grid[i1 * n + j1] - grid[i1 * n + j0]);
  return top + tv * (bottom - top);
}

}  // namespace hexnav
