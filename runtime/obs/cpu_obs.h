#pragma once
// CPU observation builders (DESIGN section 3), one environment per call,
// writing into caller-provided rows of the batch buffers. The CUDA twins in
// kernels/ compute the same bits: every float comes from obs/features.h and
// runtime/core, and every selection is defined by the exact keys there.
//
// Every builder writes every element of its output rows (padding is written
// as zero on every call), so buffers can be reused between observations.
// A builder asked for the observation of an agent at its goal (|g - x| = 0,
// no ego frame) throws hexnav::Error.
//
// Builders are reentrant: concurrent calls need their own scratch (one per
// thread); MapView and RasterStatics are only read.
#include <cstdint>
#include <vector>

#include "core/hex.h"
#include "core/task.h"
#include "core/vec2.h"
#include "maps/map_view.h"
#include "obs/obs_config.h"
#include "obs/obs_layout.h"

namespace hexnav {

// Inputs of triangle_features for a batch of triangles, structure of
// arrays, and the feature rows it gives: the builders gather the kept
// triangles here so that one vectorised loop computes all their features.
struct FeatureBatch {
  std::vector<float> ax, ay, bx, by, cx, cy;  // [n] world vertices
  std::vector<float> area;                    // [n] stored signed area
  std::vector<float> ego_x, ego_y;            // [n] ego-frame centroid
  std::vector<float> origin_x, origin_y;      // [n] ego-frame feature origin
  std::vector<float> rows;                    // [n][12] triangle_features
};

// ------------------------------------------------------------------ HEX

// A candidate triangle in its hex cell: the per-cell order's key and where
// its ego centroid is.
struct HexCellEntry {
  float area;    // m.area[id]
  int32_t id;    // triangle index
  int32_t slot;  // candidate slot (HexScratch::ego_x / ego_y)
};

// Working memory of build_hex_observation, reused across calls so that the
// steady state allocates nothing. Contents are private to the builder; a
// default-constructed scratch is ready to use with any HexConfig.
struct HexScratch {
  // cell layout of the ring radius it was built for (-1: none yet)
  int32_t layout_R = -1;
  std::vector<int32_t> box_of_rank;  // [hex_cell_count(R)] box index of the i-th nearest cell (hex_nearer)
  std::vector<Axial> cell_of_box;    // [(2R+1)^2] box index (r+R)(2R+1) + (q+R) -> cell

  // candidates, structure of arrays [C]
  std::vector<int32_t> id;       // triangle index
  std::vector<float> world_x;    // world centroid
  std::vector<float> world_y;
  std::vector<float> ego_x;      // to_ego(frame, centroid)
  std::vector<float> ego_y;
  std::vector<int32_t> box;      // box index of hex_cell_of(ego centroid), -1 outside the ring

  // candidates bucketed by box index
  std::vector<int32_t> box_start;       // [(2R+1)^2 + 1]
  std::vector<HexCellEntry> box_items;  // [C]

  // the kept cells: box index, first feature row, kept triangles
  std::vector<int32_t> row_box, row_first, row_kept;  // [<= M]
  int32_t rows = 0;  // occupied cells the last build kept
  FeatureBatch features;
};

// HEX observation of one environment. Throws hexnav::Error unless
// c.M, c.K_cell >= 1, c.R >= 0 and c.s > 0. The outputs are rows of the
// batch buffers obs/E, obs/tri_mask, obs/centers, obs/cell_mask, obs/nav.
void build_hex_observation(const MapView& m, Vec2 pos, Vec2 goal, const HexConfig& c, HexScratch& scratch,
                           // outputs
                           float* E,           // [M][K_cell][12] triangle features, cell-centre relative, / s
                           uint8_t* tri_mask,  // [M][K_cell] 1 where E holds a triangle
                           float* centers,     // [M][2] ego-frame cell centres / s
                           uint8_t* cell_mask, // [M] 1 where the cell row is occupied
                           float* nav);        // [7] nav_features(..., s)

// What the last build_hex_observation with `scratch` kept: the map triangle
// index of every row ([M][K_cell] for c.M, c.K_cell; -1 where tri_mask is 0)
// and the hex cell of every occupied row ([M]; {0, 0} past them). Read from
// the builder's own selection (saliency pictures, `hexnav explain`).
void hex_kept_triangle_ids(const HexScratch& scratch, const HexConfig& c, int32_t* triangle, Axial* cell);

// ----------------------------------------------------------------- TRIS

// A triangle with its TRIS key.
struct TrisEntry {
  float distance2;  // tris_distance2(centroid, agent)
  int32_t id;       // triangle index
};

struct TrisScratch {
  std::vector<TrisEntry> order;  // [T] nearest first after selection
  FeatureBatch features;
};

// TRIS observation of one environment: the n_max obstacle triangles nearest
// the agent (tris_keep_before), in that order, relative to the agent.
// Throws hexnav::Error unless c.n_max >= 1 and c.s > 0.
void build_tris_observation(const MapView& m, Vec2 pos, Vec2 goal, const TrisConfig& c, TrisScratch& scratch,
                            // outputs
                            float* T,       // [n_max][12] triangle features, agent relative, / s
                            uint8_t* mask,  // [n_max] 1 where T holds a triangle
                            float* nav);    // [7] nav_features(..., s)

// What the last build_tris_observation with `scratch` on a map of
// `num_triangles` kept: the map triangle of every row ([c.n_max], nearest
// first; -1 where mask is 0).
void tris_kept_triangle_ids(const TrisScratch& scratch, const TrisConfig& c, int32_t num_triangles,
                            int32_t* triangle);

// --------------------------------------------------------------- RASTER

// Static channels of one map, computed once per map (host memory).
struct RasterStatics {
  int32_t G = 0;                         // global resolution (RasterConfig::G)
  std::vector<float> global_occupancy;   // [G][G] 1 inside a closed obstacle triangle, else 0
  std::vector<float> global_sdf;         // [G][G] raster_sdf_value(signed distance), exact at pixel centres
  int32_t n = 0;                         // static grid resolution (RasterConfig::static_resolution)
  std::vector<float> occupancy;          // [n][n] at centre samples ((j+0.5)/n, (i+0.5)/n)
  std::vector<float> sdf;                // [n][n] likewise
};

// The definition of the static channels, by brute force over all triangles
// (compute_raster_statics computes the same bits with a local search).
// Occupancy at world point p: 1 if p lies in a closed obstacle triangle.
// Outside D: 1.
float raster_occupancy_at(const MapView& m, Vec2 p);
// SDF channel value at world point p: the signed distance, in double and
// rounded once to float, then raster_sdf_value (/ 0.1, clipped to [-1, 1]).
// In free space: the smaller of the distances to the nearest obstacle
// triangle and to the border of D (> 0). Inside the closed obstacle region:
// minus the distance to free space, i.e. to the nearest free triangle
// (m.free_triangles); exactly 0 (+0) on the region's boundary. Outside D: -1.
float raster_sdf_at(const MapView& m, Vec2 p);

// The static grids of a map: G x G at raster_global_point(i, j, G) and
// n x n at raster_global_point(i, j, n), by a local grid search. Uses
// m.triangles, the obstacle grid (cell_start / cell_triangles) and
// m.free_triangles. Throws hexnav::Error for G, static_resolution < 1.
RasterStatics compute_raster_statics(const MapView& m, const RasterConfig& c);

// RASTER observation of one environment. `statics` must come from
// compute_raster_statics of this map with the same G and static_resolution
// (checked: hexnav::Error otherwise); `m` is not read today, the statics
// carry all the map data the observation needs. Agent and goal markers use
// the radius max(task.epsilon, pixel size): 1/G globally, 2 rho/P locally.
void build_raster_observation(const MapView& m, const RasterStatics& statics, Vec2 pos, Vec2 goal,
                              const RasterConfig& c, const TaskConfig& task,
                              // outputs
                              float* global,  // [4][G][G] occupancy, sdf, agent, goal
                              float* local,   // [4][P][P] the same channels over the ego crop
                              float* nav);    // [7] nav_features(..., sqrt(2) rho)

// ------------------------------------------------------------- any kind

// Working memory of every builder: one per thread, reused across calls.
struct ObsScratch {
  HexScratch hex;
  TrisScratch tris;
};

// Which map triangles an observation kept (build_observation's optional
// output, read from the builder's own selection).
struct KeptTriangles {
  // HEX [M][K_cell], TRIS [n_max]: the map triangle index of every row, in
  // the order of `hexnav maps triangulate`; -1 where the mask is 0.
  // RASTER: empty.
  std::vector<int32_t> triangle;
  // HEX [M]: the hex cell of every occupied row, {0, 0} past them; else empty.
  std::vector<Axial> cell;
};

// The observation of s.kind (the one dispatch over the kinds for the CPU
// builders): an agent at `pos` with goal `goal` on map `m`, into row `row`
// of `out` (buffers laid out by observation_layout(s, rows)). `raster`:
// the map's static grids, read by RASTER only (null for the other kinds).
// `kept`, where given, receives the kept triangles; unasked, nothing is
// computed for it. ObsKind::none writes nothing.
void build_observation(const ObsSettings& s, const ObservationOutputs& out, int64_t row, const MapView& m,
                       const RasterStatics* raster, Vec2 pos, Vec2 goal, ObsScratch& scratch,
                       KeptTriangles* kept = nullptr);

}  // namespace hexnav
