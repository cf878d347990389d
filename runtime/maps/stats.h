#pragma once
// Generator statistics behind `hexnav maps stats` (the paper's Table 3):
// geometry counts over seeds 0..count-1 and the per-cell primitive density
// that HEX sees before its K_cell truncation.
#include <cstdint>
#include <string>

#include "maps/generators.h"

namespace hexnav {

// The HEX lattice under which the per-cell density is measured (DESIGN
// section 3 defaults).
struct HexDensitySettings {
  float cell_radius = 0.15f;  // s, circumradius of a cell, world units; default 0.15
  int32_t rings = 3;          // R, cells with hex distance <= R exist; default 3
  int32_t cell_capacity = 64; // K_cell, triangles kept per cell; default 64
  int32_t samples_per_map = 10;  // agent/goal pairs drawn per map; default 10
};

// Mean and population standard deviation (divide by n) of one quantity.
struct MeanStd {
  double mean = 0;
  double std = 0;
};

// Obstacle triangles per occupied cell, pooled over all occupied cells of all
// samples of all maps (counted before truncation to K_cell).
struct CellDensity {
  int64_t p50 = 0, p90 = 0, p95 = 0, p99 = 0;  // nearest-rank percentiles
  int64_t max = 0;
  double over_k_share = 0;      // share of occupied cells with count > K_cell, in [0, 1]
  double max_overflow_pct = 0;  // 100 (max - K_cell) / K_cell; <= 0 when max <= K_cell
  int64_t occupied_cells = 0;   // number of occupied cells pooled
  int64_t samples = 0;          // number of agent/goal pairs measured
};

struct GeneratorStats {
  std::string generator;
  Budget budget;
  int count = 0;                 // maps, seeds 0..count-1
  MeanStd obstacle_triangles;    // Map.geometry.obstacle_triangles.size()
  MeanStd free_triangles;        // Map.geometry.free_triangles.size()
  MeanStd obstacle_polygons;     // Map.geometry.obstacles.size()
  CellDensity cell_density;
};

// Generates seeds 0..count-1 of `generator` at `budget` (count >= 1) and
// measures them. Per map, `hex.samples_per_map` agent positions are drawn
// uniformly from free space (area-weighted free triangle by pick_by_cdf, then
// point_in_triangle_at), each with a uniform free-space goal, from
// RngStream{map seed, 0} with RngPurpose::stats_sample, a = map seed bits
// 0..31, b = 2 k for sample k's agent and 2 k + 1 for its goal (words 0, 1, 2:
// triangle, u, v); a pair whose goal equals the agent is skipped. In the ego
// frame (cos, sin) = (g - x) / |g - x| each obstacle triangle goes to the cell
// of its centroid; cells with hex distance <= R count. Throws hexnav::Error
// for an unknown generator or count < 1.
GeneratorStats compute_generator_stats(const std::string& generator, int count,
                                       const Budget& budget,
                                       const HexDensitySettings& hex = {});

// The statistics as one JSON object:
// {"generator","budget","count","obstacle_triangles":{"mean","std"},
//  "free_triangles":{...},"obstacle_polygons":{...},
//  "cell_density":{"p50","p90","p95","p99","max","over_k_share","max_overflow_pct"}}
std::string generator_stats_to_json(const GeneratorStats& stats);

}  // namespace hexnav
