#pragma once
// Polygon processing (DESIGN section 2): GEOS validates and explains, CGAL
// clips to D, unites overlapping polygons and triangulates exactly.
#include <cstddef>
#include <string>
#include <vector>

#include "geom/polygon.h"

namespace hexnav {

// Coordinates beyond [-kCoordinateLimit, kCoordinateLimit] are rejected.
constexpr double kCoordinateLimit = 1e3;
// Upper bound on the vertices of one map (all rings of all polygons), so that
// a hostile file cannot make the pipeline run for minutes.
constexpr std::size_t kMaxMapVertices = 200000;
// Upper bound on holes per polygon and on polygons per map.
constexpr std::size_t kMaxMapPolygons = 20000;

// The result of processing: obstacles as the simulator holds them and the
// triangulations of the obstacle region and of the free space.
struct ProcessedGeometry {
  std::vector<Polygon> obstacles;             // clipped to D, overlaps united, touching kept apart
  std::vector<Triangle> obstacle_triangles;   // CCW; each polygon's triangles contiguous, in polygon order
  std::vector<int32_t> obstacle_of_triangle;  // [obstacle_triangles.size()] polygon index
  std::vector<Triangle> free_triangles;       // CCW, tiling D minus the obstacles
};

// Checks the raw input rule by rule (finite numbers, the coordinate limit, at
// least 3 distinct vertices, non-zero area, no self-intersection, holes
// inside their shell, the vertex limit) and throws hexnav::Error naming
// `where`, the obstacle, ring and vertex of the first problem.
// Rings are numbered 0 = outer, 1.. = holes.
void validate_obstacles(const std::vector<Polygon>& obstacles, const std::string& where);

// validate_obstacles, then clip, unite, remove collinear and repeated
// vertices, round to float32, triangulate. Throws hexnav::Error when a
// polygon has nothing inside D or no free space is left.
ProcessedGeometry process_obstacles(const std::vector<Polygon>& obstacles, const std::string& where);

// Area of a ring by the shoelace formula (positive when counter-clockwise).
double ring_signed_area(const Ring& ring);

// True iff some part of positive area (more than kMinClearArea) of D's free
// space lies at distance >= `clearance` from every obstacle and from the
// border of D. Tries the incentres of the largest free triangles first; when
// none has the clearance, decides with GEOS: the square [c, 1-c]^2 minus the
// obstacles buffered by c (circular arcs as 16 segments per quarter circle,
// whose chords make it lenient by up to 0.12% of c near convex corners).
bool free_space_has_clearance(const ProcessedGeometry& geometry, double clearance);
// Area below which the region left at clearance counts as empty (a square of
// side 1e-6): GEOS's overlay can leave slivers of rounding noise.
constexpr double kMinClearArea = 1e-12;

}  // namespace hexnav
