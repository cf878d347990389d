#include "maps/prepared.h"

#include <algorithm>
#include <cmath>  // core/grid.h uses floorf
#include <cstdio>
#include <string>

#include "core/error.h"
#include "core/grid.h"
#include "core/predicates.h"
#include "core/sampling.h"
#include "maps/components.h"

namespace hexnav {
namespace {

// The component of the free triangle holding p (closed triangles, so a
// point on an edge between two takes the first: both are of one component).
int32_t component_at(const MapView& view, Vec2 p) {
  for (int32_t f = 0; f < view.num_free; ++f) {
    const Triangle& t = view.free_triangles[f];
    if (orient2d(t.a, t.b, p) >= 0 && orient2d(t.b, t.c, p) >= 0 && orient2d(t.c, t.a, p) >= 0) {
      return view.free_component[f];
    }
  }
  return -1;
}

// The reset sampler's last resort: two distinct points of one component at
// `clearance`, the first such pair among free-triangle centroids (in
// triangle order), then on ever finer lattices of cell centres.
bool find_fallback_pair(const MapView& view, float clearance, Vec2* start, Vec2* goal) {
  std::vector<int32_t> first_of(size_t(view.num_components), -1);
  std::vector<Vec2> candidates;
  auto offer = [&](Vec2 p, int32_t component) {
    if (component < 0 || !has_clearance(view, p, clearance)) return false;
    const int32_t first = first_of[size_t(component)];
    if (first < 0) {
      first_of[size_t(component)] = int32_t(candidates.size());
      candidates.push_back(p);
      return false;
    }
    if (p == candidates[size_t(first)]) return false;
    *start = candidates[size_t(first)];
    *goal = p;
    return true;
  };
  for (int32_t f = 0; f < view.num_free; ++f) {
    const Triangle& t = view.free_triangles[f];
    if (offer(triangle_centroid(t.a, t.b, t.c), view.free_component[f])) return true;
  }
  for (int32_t n : {64, 256, 1024}) {
    for (int32_t i = 0; i < n; ++i) {
      for (int32_t j = 0; j < n; ++j) {
        const Vec2 p{(float(j) + 0.5f) / float(n), (float(i) + 0.5f) / float(n)};
        if (has_clearance(view, p, clearance) && offer(p, component_at(view, p))) return true;
      }
    }
  }
  return false;
}

// Running area sums of triangles [begin, end) divided by their total, the
// last forced to 1 so pick_by_cdf never runs past the end. Returns the total.
double area_cdf(const std::vector<Triangle>& triangles, size_t begin, size_t end, float* cdf) {
  std::vector<double> running(end - begin);
  double total = 0;
  for (size_t f = begin; f < end; ++f) {
    const Triangle& tri = triangles[f];
    total += std::max(0.0, 0.5 * orient2d(tri.a, tri.b, tri.c));
    running[f - begin] = total;
  }
  for (size_t f = begin; f < end; ++f) {
    // a component of degenerate triangles only: uniform over them
    cdf[f - begin] = total > 0 ? float(running[f - begin] / total) : float(f - begin + 1) / float(end - begin);
  }
  if (end > begin) cdf[end - begin - 1] = 1.0f;
  return total;
}

}  // namespace

MapView view_of(const PreparedMap& p) {
  return map_view_with(p, [](const auto& array) { return array.data(); });
}

PreparedMap prepare_map(const Map& map, int32_t grid_cells, float sampler_clearance) {
  // 4096^2 cells of int32 offsets is already 64 MiB per map.
  if (grid_cells < 1 || grid_cells > 4096) {
    throw Error("prepare_map: grid_cells = " + std::to_string(grid_cells) + " is outside [1, 4096]");
  }
  const ProcessedGeometry& g = map.geometry;
  PreparedMap p;
  p.grid_cells = grid_cells;

  p.triangles = g.obstacle_triangles;
  const std::size_t t_count = p.triangles.size();
  p.area.resize(t_count);
  p.centroid.resize(t_count);
  std::vector<CellRange> ranges(t_count);
  for (std::size_t t = 0; t < t_count; ++t) {
    const Triangle& tri = p.triangles[t];
    p.area[t] = triangle_signed_area(tri.a, tri.b, tri.c);
    p.centroid[t] = triangle_centroid(tri.a, tri.b, tri.c);
    ranges[t] = grid_cells_of_box(std::min({tri.a.x, tri.b.x, tri.c.x}), std::min({tri.a.y, tri.b.y, tri.c.y}),
                                  std::max({tri.a.x, tri.b.x, tri.c.x}), std::max({tri.a.y, tri.b.y, tri.c.y}),
                                  grid_cells);
  }

  // Counting sort into cells: filling in triangle order keeps ids ascending
  // within each cell.
  const int32_t n = grid_cells;
  p.cell_start.assign(std::size_t(n) * std::size_t(n) + 1, 0);
  for (const CellRange& r : ranges) {
    for (int32_t i = r.i0; i <= r.i1; ++i) {
      for (int32_t j = r.j0; j <= r.j1; ++j) ++p.cell_start[std::size_t(i) * n + j + 1];
    }
  }
  for (std::size_t c = 1; c < p.cell_start.size(); ++c) p.cell_start[c] += p.cell_start[c - 1];
  p.cell_triangles.resize(std::size_t(p.cell_start.back()));
  std::vector<int32_t> fill(p.cell_start.begin(), p.cell_start.end() - 1);
  for (std::size_t t = 0; t < t_count; ++t) {
    const CellRange& r = ranges[t];
    for (int32_t i = r.i0; i <= r.i1; ++i) {
      for (int32_t j = r.j0; j <= r.j1; ++j) p.cell_triangles[fill[std::size_t(i) * n + j]++] = int32_t(t);
    }
  }

  // Each triangle once, in the cell of its centroid.
  p.centroid_cell_start.assign(std::size_t(n) * std::size_t(n) + 1, 0);
  std::vector<int32_t> centroid_cell(t_count);
  for (std::size_t t = 0; t < t_count; ++t) {
    centroid_cell[t] = grid_coordinate(p.centroid[t].y, n) * n + grid_coordinate(p.centroid[t].x, n);
    ++p.centroid_cell_start[std::size_t(centroid_cell[t]) + 1];
  }
  for (std::size_t c = 1; c < p.centroid_cell_start.size(); ++c) {
    p.centroid_cell_start[c] += p.centroid_cell_start[c - 1];
  }
  p.centroid_cell_triangles.resize(t_count);
  fill.assign(p.centroid_cell_start.begin(), p.centroid_cell_start.end() - 1);
  for (std::size_t t = 0; t < t_count; ++t) p.centroid_cell_triangles[fill[centroid_cell[t]]++] = int32_t(t);

  // Free triangles grouped by component, in triangulation order within one
  // (a stable sort: a map of one component keeps its order).
  const FreeComponents components = label_free_components(g.free_triangles);
  const std::size_t f_count = g.free_triangles.size();
  if (f_count == 0) throw Error("prepare_map: the map has no free space");
  std::vector<int32_t> order(f_count);
  for (std::size_t f = 0; f < f_count; ++f) order[f] = int32_t(f);
  std::stable_sort(order.begin(), order.end(), [&](int32_t a, int32_t b) {
    return components.of_triangle[size_t(a)] < components.of_triangle[size_t(b)];
  });
  p.free_triangles.resize(f_count);
  p.free_component.resize(f_count);
  for (std::size_t f = 0; f < f_count; ++f) {
    p.free_triangles[f] = g.free_triangles[size_t(order[f])];
    p.free_component[f] = components.of_triangle[size_t(order[f])];
  }
  const int32_t C = components.count();
  p.component_area = components.area;
  p.component_first.assign(size_t(C) + 1, int32_t(f_count));
  for (std::size_t f = f_count; f-- > 0;) p.component_first[size_t(p.free_component[f])] = int32_t(f);

  // Area tables: exact-enough double areas summed in order, one division each.
  p.free_area_cdf.resize(f_count);
  p.component_cdf.resize(f_count);
  if (!(area_cdf(p.free_triangles, 0, f_count, p.free_area_cdf.data()) > 0)) {
    throw Error("prepare_map: the free space has zero area");
  }
  for (int32_t c = 0; c < C; ++c) {
    const size_t begin = size_t(p.component_first[size_t(c)]), end = size_t(p.component_first[size_t(c) + 1]);
    area_cdf(p.free_triangles, begin, end, p.component_cdf.data() + begin);
  }
  p.free_guide_bits = guide_bits_for(int32_t(f_count));
  p.free_area_guide.resize((std::size_t(1) << p.free_guide_bits) + 1);
  for (std::size_t k = 0; k < p.free_area_guide.size(); ++k) {
    p.free_area_guide[k] = pick_by_cdf(p.free_area_cdf.data(), int32_t(f_count),
                                       float(k) / float(std::size_t(1) << p.free_guide_bits));
  }

  if (!find_fallback_pair(view_of(p), sampler_clearance, &p.fallback_start, &p.fallback_goal)) {
    char clearance[32];
    std::snprintf(clearance, sizeof clearance, "%g", double(sampler_clearance));
    throw Error(std::string("prepare_map: no two points of one connected component of the free space lie at the "
                            "sampler's clearance ") +
                clearance + " from the obstacles and the border of D");
  }
  return p;
}

}  // namespace hexnav
