// RASTER: per-map static grids (exact occupancy and SDF at sample points)
// and the per-environment builder.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>

#include "core/error.h"
#include "core/grid.h"
#include "core/predicates.h"
#include "obs/builder_util.h"
#include "obs/cpu_obs.h"
#include "obs/features.h"

namespace hexnav {

namespace {

// raster_sdf_value clips at |d| = 0.1: any float(d) >= 0.105 gives +-1, so
// only triangles within 0.105 of a sample change its value. Searching
// boxes 0.11 wider than the samples keeps a margin far above float rounding
// of the box corners, so the local search returns the same value as
// raster_sdf_at's brute force.
constexpr float kSdfSearch = 0.11f;

// Triangle ids by bounding-box grid cells, as MapView's obstacle grid.
struct TriangleGrid {
  int32_t n = 0;
  std::vector<int32_t> start;  // [n*n + 1]
  std::vector<int32_t> items;
};

CellRange cells_of_triangle(const Triangle& t, int32_t n) {
  return grid_cells_of_box(std::min({t.a.x, t.b.x, t.c.x}), std::min({t.a.y, t.b.y, t.c.y}),
                           std::max({t.a.x, t.b.x, t.c.x}), std::max({t.a.y, t.b.y, t.c.y}), n);
}

TriangleGrid grid_of(const Triangle* tris, int32_t count, int32_t n) {
  TriangleGrid g;
  g.n = n;
  g.start.assign(std::size_t(n) * n + 1, 0);
  for (int32_t t = 0; t < count; ++t) {
    const CellRange r = cells_of_triangle(tris[t], n);
    for (int32_t i = r.i0; i <= r.i1; ++i) {
      for (int32_t j = r.j0; j <= r.j1; ++j) ++g.start[std::size_t(i) * n + j + 1];
    }
  }
  for (std::size_t c = 1; c < g.start.size(); ++c) g.start[c] += g.start[c - 1];
  g.items.resize(std::size_t(g.start.back()));
  std::vector<int32_t> fill(g.start.begin(), g.start.end() - 1);
  for (int32_t t = 0; t < count; ++t) {
    const CellRange r = cells_of_triangle(tris[t], n);
    for (int32_t i = r.i0; i <= r.i1; ++i) {
      for (int32_t j = r.j0; j <= r.j1; ++j) g.items[fill[std::size_t(i) * n + j]++] = t;
    }
  }
  return g;
}

// Ids of the triangles listed in the cells of `r`, each once (stamp marks
// the ids already taken for this query).
void gather(const int32_t* start, const int32_t* items, int32_t n, const CellRange& r, uint32_t query,
            std::vector<uint32_t>& stamp, std::vector<int32_t>& out) {
  out.clear();
  for (int32_t i = r.i0; i <= r.i1; ++i) {
    for (int32_t k = start[i * n + r.j0]; k < start[i * n + r.j1 + 1]; ++k) {
      const int32_t t = items[k];
      if (stamp[t] != query) {
        stamp[t] = query;
        out.push_back(t);
      }
    }
  }
}

// Smallest squared distance (double) from p to an edge of the triangles; +inf for none.
double min_edge_distance2(Vec2 p, const Triangle* tris, int32_t count) {
  double best = std::numeric_limits<double>::infinity();
  for (int32_t k = 0; k < count; ++k) {
    const Triangle& t = tris[k];
    const double d = std::min({point_segment_distance2(p, t.a, t.b), point_segment_distance2(p, t.b, t.c),
                               point_segment_distance2(p, t.c, t.a)});
    best = d < best ? d : best;
  }
  return best;
}

bool in_any_triangle(Vec2 p, const Triangle* tris, int32_t count) {
  for (int32_t k = 0; k < count; ++k) {
    if (point_in_triangle(p, tris[k].a, tris[k].b, tris[k].c)) return true;
  }
  return false;
}

double border_distance(Vec2 p) {
  const double x = double(p.x), y = double(p.y);
  return std::min({x, 1.0 - x, y, 1.0 - y});
}

// The definition of the static channels at p in D, by brute force over all
// triangles (fill_static_grid computes the same bits faster). Free space:
// the distance to the nearest obstacle triangle (outside every closed one,
// that to its nearest edge) or to the border. Inside the obstacle region,
// minus the distance to free space, whose closure the free triangles tile;
// on the region's boundary p lies in a closed free triangle: exactly 0,
// which the projection onto an edge would only approximate.
void occupancy_and_sdf(Vec2 p, const MapView& m, float* occupancy, float* sdf) {
  const bool occupied = in_any_triangle(p, m.triangles, m.num_triangles);
  double signed_distance;
  if (occupied) {
    signed_distance = in_any_triangle(p, m.free_triangles, m.num_free)
                          ? 0.0
                          : -std::sqrt(min_edge_distance2(p, m.free_triangles, m.num_free));
  } else {
    signed_distance = std::min(std::sqrt(min_edge_distance2(p, m.triangles, m.num_triangles)), border_distance(p));
  }
  signed_distance += 0.0;  // -0 becomes +0 (x + 0.0 is not folded without -fno-signed-zeros)
  *occupancy = occupied ? 1.0f : 0.0f;
  *sdf = raster_sdf_value(float(signed_distance));
}

// Edges of the candidate triangles of a tile, structure of arrays.
struct EdgeList {
  std::vector<float> ax, ay, bx, by;
  std::vector<double> distance2;  // per-sample scratch
  void clear() { ax.clear(), ay.clear(), bx.clear(), by.clear(); }
  void add(Vec2 a, Vec2 b) { ax.push_back(a.x), ay.push_back(a.y), bx.push_back(b.x), by.push_back(b.y); }
  void add_triangles(const Triangle* tris, const std::vector<int32_t>& ids) {
    clear();
    for (const int32_t t : ids) add(tris[t].a, tris[t].b), add(tris[t].b, tris[t].c), add(tris[t].c, tris[t].a);
    distance2.resize(ax.size());
  }
};

// The hot loop of the static grids: squared distances from p to every edge.
HEXNAV_SIMD_CLONES
void edge_distances2(Vec2 p, const float* __restrict ax, const float* __restrict ay, const float* __restrict bx,
                     const float* __restrict by, int32_t count, double* __restrict out) {
  for (int32_t k = 0; k < count; ++k) out[k] = point_segment_distance2(p, Vec2{ax[k], ay[k]}, Vec2{bx[k], by[k]});
}

double min_distance2(Vec2 p, EdgeList& e) {
  const int32_t count = int32_t(e.ax.size());
  edge_distances2(p, e.ax.data(), e.ay.data(), e.bx.data(), e.by.data(), count, e.distance2.data());
  double best = std::numeric_limits<double>::infinity();
  for (int32_t k = 0; k < count; ++k) best = e.distance2[k] < best ? e.distance2[k] : best;
  return best;
}

// p lies in a closed triangle listed in the grid cells around p.
bool in_listed_triangle(Vec2 p, const Triangle* tris, const int32_t* start, const int32_t* items, int32_t n) {
  const CellRange r = grid_cells_of_box(p.x, p.y, p.x, p.y, n);
  for (int32_t i = r.i0; i <= r.i1; ++i) {
    for (int32_t k = start[i * n + r.j0]; k < start[i * n + r.j1 + 1]; ++k) {
      const Triangle& t = tris[items[k]];
      if (point_in_triangle(p, t.a, t.b, t.c)) return true;
    }
  }
  return false;
}

// One static grid of N x N samples at raster_global_point(i, j, N), tile by
// tile: the edges within reach of a tile's samples are gathered once, and
// each sample's distance is a vectorised pass over them. The same values as
// occupancy_and_sdf over all triangles: a triangle containing p is listed in
// p's grid cell, and the minimum over the edges within reach is the minimum.
void fill_static_grid(const MapView& m, const TriangleGrid& free_grid, int32_t N, float* occupancy, float* sdf) {
  std::vector<uint32_t> obstacle_stamp(std::size_t(m.num_triangles), 0), free_stamp(std::size_t(m.num_free), 0);
  std::vector<int32_t> ids;
  EdgeList obstacle_edges, free_edges;
  uint32_t query = 0;
  const int32_t n = m.grid_cells;
  const int32_t tile = std::max(1, N / 32);  // about one grid cell of 1/32
  for (int32_t ti = 0; ti < N; ti += tile) {
    for (int32_t tj = 0; tj < N; tj += tile) {
      const int32_t i1 = std::min(N, ti + tile) - 1, j1 = std::min(N, tj + tile) - 1;
      const Vec2 lo = raster_global_point(ti, tj, N), hi = raster_global_point(i1, j1, N);
      const CellRange r =
          grid_cells_of_box(lo.x - kSdfSearch, lo.y - kSdfSearch, hi.x + kSdfSearch, hi.y + kSdfSearch, n);
      ++query;
      gather(m.cell_start, m.cell_triangles, n, r, query, obstacle_stamp, ids);
      obstacle_edges.add_triangles(m.triangles, ids);
      bool free_edges_ready = false;
      for (int32_t i = ti; i <= i1; ++i) {
        for (int32_t j = tj; j <= j1; ++j) {
          const Vec2 p = raster_global_point(i, j, N);
          const bool occupied = in_listed_triangle(p, m.triangles, m.cell_start, m.cell_triangles, n);
          double signed_distance;
          if (occupied) {
            if (in_listed_triangle(p, m.free_triangles, free_grid.start.data(), free_grid.items.data(), n)) {
              signed_distance = 0.0;
            } else {
              if (!free_edges_ready) {
                gather(free_grid.start.data(), free_grid.items.data(), n, r, query, free_stamp, ids);
                free_edges.add_triangles(m.free_triangles, ids);
                free_edges_ready = true;
              }
              signed_distance = -std::sqrt(min_distance2(p, free_edges));
            }
          } else {
            signed_distance = std::min(std::sqrt(min_distance2(p, obstacle_edges)), border_distance(p));
          }
          signed_distance += 0.0;  // as in occupancy_and_sdf
          occupancy[std::size_t(i) * N + j] = occupied ? 1.0f : 0.0f;
          sdf[std::size_t(i) * N + j] = raster_sdf_value(float(signed_distance));
        }
      }
    }
  }
}

// Agent and goal channels of an N x N map over world pixels.
HEXNAV_SIMD_CLONES
void global_markers(int32_t G, Vec2 agent, Vec2 goal, float radius, float* __restrict agent_channel,
                    float* __restrict goal_channel) {
  for (int32_t i = 0; i < G; ++i) {
    for (int32_t j = 0; j < G; ++j) {
      const Vec2 p = raster_global_point(i, j, G);
      agent_channel[i * G + j] = raster_marker(p, agent, radius);
      goal_channel[i * G + j] = raster_marker(p, goal, radius);
    }
  }
}

// The sample points and marker channels of one run of a local crop row
// (vectorised); the bilinear reads follow in a scalar loop, since their
// early return for points outside D keeps GCC from if-converting the loads.
HEXNAV_SIMD_CLONES
void local_row_points(const EgoFrame frame, int32_t i, int32_t j0, int32_t count, int32_t P, float rho,
                      Vec2 goal_ego, float radius, float* __restrict world_x, float* __restrict world_y,
                      float* __restrict agent_channel, float* __restrict goal_channel) {
  for (int32_t k = 0; k < count; ++k) {
    const Vec2 e = raster_local_point(i, j0 + k, P, rho);
    const Vec2 w = frame.origin + rotate_from_ego(frame, e);
    world_x[k] = w.x;
    world_y[k] = w.y;
    agent_channel[k] = raster_marker(e, Vec2{0.0f, 0.0f}, radius);
    goal_channel[k] = raster_marker(e, goal_ego, radius);
  }
}

// The four channels of the local crop (cloned too: AVX2's roundss makes
// floorf one instruction).
HEXNAV_SIMD_CLONES
void local_crop(const EgoFrame frame, const float* occupancy, const float* sdf, int32_t n, int32_t P, float rho,
                Vec2 goal_ego, float radius, float* out) {
  constexpr int32_t kRun = 64;
  float world_x[kRun], world_y[kRun];
  const std::size_t PP = std::size_t(P) * P;
  for (int32_t i = 0; i < P; ++i) {
    for (int32_t j0 = 0; j0 < P; j0 += kRun) {
      const int32_t count = std::min(kRun, P - j0);
      const std::size_t k0 = std::size_t(i) * P + j0;
      local_row_points(frame, i, j0, count, P, rho, goal_ego, radius, world_x, world_y, out + 2 * PP + k0,
                       out + 3 * PP + k0);
      for (int32_t k = 0; k < count; ++k) {
        const Vec2 w{world_x[k], world_y[k]};
        out[k0 + k] = bilinear_centre_grid(occupancy, n, w, 1.0f);
        out[PP + k0 + k] = bilinear_centre_grid(sdf, n, w, -1.0f);
      }
    }
  }
}

}  // namespace

float raster_occupancy_at(const MapView& m, Vec2 p) {
  if (!point_inside_domain(p)) return 1.0f;
  return in_any_triangle(p, m.triangles, m.num_triangles) ? 1.0f : 0.0f;
}

float raster_sdf_at(const MapView& m, Vec2 p) {
  if (!point_inside_domain(p)) return -1.0f;
  float occupancy, sdf;
  occupancy_and_sdf(p, m, &occupancy, &sdf);
  return sdf;
}

RasterStatics compute_raster_statics(const MapView& m, const RasterConfig& c) {
  if (c.G < 1) throw Error("compute_raster_statics: RasterConfig G = " + std::to_string(c.G) + " must be >= 1");
  if (c.static_resolution < 1) {
    throw Error("compute_raster_statics: RasterConfig static_resolution = " + std::to_string(c.static_resolution) +
                " must be >= 1");
  }
  if (m.grid_cells < 1 || !m.cell_start) throw Error("compute_raster_statics: the map view has no triangle grid");
  const TriangleGrid free_grid = grid_of(m.free_triangles, m.num_free, m.grid_cells);
  RasterStatics r;
  r.G = c.G;
  r.global_occupancy.resize(std::size_t(c.G) * c.G);
  r.global_sdf.resize(std::size_t(c.G) * c.G);
  fill_static_grid(m, free_grid, c.G, r.global_occupancy.data(), r.global_sdf.data());
  r.n = c.static_resolution;
  r.occupancy.resize(std::size_t(r.n) * r.n);
  r.sdf.resize(std::size_t(r.n) * r.n);
  fill_static_grid(m, free_grid, r.n, r.occupancy.data(), r.sdf.data());
  return r;
}

void build_raster_observation(const MapView& /*m*/, const RasterStatics& statics, Vec2 pos, Vec2 goal,
                              const RasterConfig& c, const TaskConfig& task, float* global, float* local,
                              float* nav) {
  if (statics.G != c.G || statics.n != c.static_resolution ||
      statics.global_occupancy.size() != std::size_t(c.G) * c.G ||
      statics.occupancy.size() != std::size_t(statics.n) * statics.n) {
    throw Error("build_raster_observation: statics of G = " + std::to_string(statics.G) +
                ", static_resolution = " + std::to_string(statics.n) + " do not match the RasterConfig (G = " +
                std::to_string(c.G) + ", static_resolution = " + std::to_string(c.static_resolution) + ")");
  }
  if (c.P < 1) throw Error("build_raster_observation: RasterConfig P = " + std::to_string(c.P) + " must be >= 1");
  if (!(c.rho > 0.0f)) {
    throw Error("build_raster_observation: RasterConfig rho = " + std::to_string(c.rho) + " must be > 0");
  }
  float L = 0;
  const EgoFrame frame = obs_detail::ego_frame_or_throw(pos, goal, "build_raster_observation", &L);

  const int32_t G = c.G;
  const std::size_t GG = std::size_t(G) * G;
  std::memcpy(global, statics.global_occupancy.data(), GG * sizeof(float));
  std::memcpy(global + GG, statics.global_sdf.data(), GG * sizeof(float));
  const float global_pixel = 1.0f / float(G);
  global_markers(G, pos, goal, std::max(task.epsilon, global_pixel), global + 2 * GG, global + 3 * GG);

  const float local_pixel = 2.0f * c.rho / float(c.P);
  local_crop(frame, statics.occupancy.data(), statics.sdf.data(), statics.n, c.P, c.rho, to_ego(frame, goal),
             std::max(task.epsilon, local_pixel), local);

  // the crop's circumradius sqrt(2) rho; sqrtf is correctly rounded on every backend
  nav_features(frame, goal, L, sqrtf(2.0f) * c.rho, nav);
}

}  // namespace hexnav
