#pragma once
// Connected components of a map's free space (DESIGN section 2): free
// triangles are connected through shared edges, so a pinch point, where two
// obstacles touch at a single point, separates the free space on its two
// sides. The reset sampler draws a task's goal from its start's component,
// and the oracle reports no path between components.
#include <cstdint>
#include <vector>

#include "geom/polygon.h"

namespace hexnav {

struct FreeComponents {
  // [F] component of each free triangle. Components are numbered in the
  // order of their lowest free triangle, so component 0 holds triangle 0.
  std::vector<int32_t> of_triangle;
  std::vector<double> area;  // [C] summed free-triangle area of each component, world units^2
  int32_t count() const { return int32_t(area.size()); }
};

// Labels the components of a free-space triangulation. Two triangles are
// neighbours when they share an edge, i.e. both of its endpoints, compared
// exactly (the triangulation's vertices are shared, not recomputed).
FreeComponents label_free_components(const std::vector<Triangle>& free_triangles);

}  // namespace hexnav
