#pragma once
// What simulation needs of a map, prepared once: packed obstacle triangles
// with their areas and centroids, a uniform grid of triangle ids for culling
// and collision, and the free-triangle area table for sampling.
#include <cstdint>
#include <vector>

#include "maps/map.h"
#include "maps/map_view.h"

namespace hexnav {

// Default grid resolution: cells of 1/32, so one step (at most alpha*sqrt(2)
// = 0.042 per axis) touches at most 3 x 3 cells.
constexpr int32_t kDefaultGridCells = 32;

struct PreparedMap {
  // obstacle triangles, [T] each
  std::vector<Triangle> triangles;  // CCW, float32, the order of `hexnav maps triangulate`
  std::vector<float> area;          // triangle_signed_area(a, b, c) > 0
  std::vector<Vec2> centroid;       // triangle_centroid(a, b, c)

  // uniform grid over D: cell (i, j) covers [j/n, (j+1)/n] x [i/n, (i+1)/n];
  // a triangle is listed in every cell its bounding box overlaps
  int32_t grid_cells = kDefaultGridCells;  // n
  std::vector<int32_t> cell_start;         // [n*n + 1] offsets into cell_triangles
  std::vector<int32_t> cell_triangles;     // triangle ids, ascending within a cell
  // the same grid listing each triangle exactly once, in the cell of its
  // centroid (grid_coordinate of the centroid): observation culling
  std::vector<int32_t> centroid_cell_start;      // [n*n + 1]
  std::vector<int32_t> centroid_cell_triangles;  // [T], ascending within a cell

  // free space, its triangles grouped by connected component
  // (maps/components.h), in triangulation order within a component
  std::vector<Triangle> free_triangles;  // CCW
  std::vector<float> free_area_cdf;      // [F] running sum of areas divided by the total, last = 1
  std::vector<int32_t> free_component;   // [F] component of each free triangle, non-decreasing
  std::vector<int32_t> component_first;  // [C + 1] first free triangle of each component, then F
  // [F] the running area sum within each component divided by the
  // component's area (last of each component = 1): the goal's draw from its
  // start's component. With one component it equals free_area_cdf.
  std::vector<float> component_cdf;
  std::vector<double> component_area;    // [C] world units^2
  // its guide table (core/sampling.h): [2^free_guide_bits + 1] indices, so a
  // draw costs one dependent load rather than a binary search's log2(F)
  int32_t free_guide_bits = 0;
  std::vector<int32_t> free_area_guide;
  // Two distinct points of one component at the sampler's clearance (the
  // one prepare_map was given), found by a deterministic search (free
  // triangle centroids, then a fine lattice): the reset sampler's last
  // resort. prepare_map throws, naming the clearance, if none exist.
  Vec2 fallback_start, fallback_goal;
};

// `sampler_clearance`: the reset sampler's (sampler_clearance(task) of the
// environment's task; default: the default task's).
PreparedMap prepare_map(const Map& map, int32_t grid_cells = kDefaultGridCells,
                        float sampler_clearance = float(kDefaultSamplerClearance));

// The one description of how a MapView shows a PreparedMap: f(prepared
// member, view member) for every array, a std::vector in PreparedMap and a
// pointer in MapView, in this order (the device map bank packs them so).
template <class F>
void for_each_map_array(F&& f) {
  f(&PreparedMap::triangles, &MapView::triangles);
  f(&PreparedMap::area, &MapView::area);
  f(&PreparedMap::centroid, &MapView::centroid);
  f(&PreparedMap::cell_start, &MapView::cell_start);
  f(&PreparedMap::cell_triangles, &MapView::cell_triangles);
  f(&PreparedMap::centroid_cell_start, &MapView::centroid_cell_start);
  f(&PreparedMap::centroid_cell_triangles, &MapView::centroid_cell_triangles);
  f(&PreparedMap::free_triangles, &MapView::free_triangles);
  f(&PreparedMap::free_area_cdf, &MapView::free_area_cdf);
  f(&PreparedMap::free_area_guide, &MapView::free_area_guide);
  f(&PreparedMap::free_component, &MapView::free_component);
  f(&PreparedMap::component_first, &MapView::component_first);
  f(&PreparedMap::component_cdf, &MapView::component_cdf);
}

// The view of `p` whose array pointers are pointer_of(array) for each array
// of for_each_map_array, in its order (host pointers: view_of; device
// pointers into a packed copy: the CUDA map bank); the scalars are copied
// and the counts are the arrays' sizes.
template <class PointerOf>
MapView map_view_with(const PreparedMap& p, PointerOf&& pointer_of) {
  MapView v;
  for_each_map_array([&](auto prepared_member, auto view_member) { v.*view_member = pointer_of(p.*prepared_member); });
  v.num_triangles = int32_t(p.triangles.size());
  v.grid_cells = p.grid_cells;
  v.free_guide_bits = p.free_guide_bits;
  v.num_free = int32_t(p.free_triangles.size());
  v.num_components = int32_t(p.component_area.size());
  v.fallback_start = p.fallback_start;
  v.fallback_goal = p.fallback_goal;
  return v;
}

// Host pointers into `prepared`, valid while it lives.
MapView view_of(const PreparedMap& prepared);

}  // namespace hexnav
