#pragma once
#include <string>
#include <vector>

#include "geom/process.h"

namespace hexnav {

// Clearance in world units that the reset sampler keeps from obstacles and
// from the border of D: the default alpha/4 (DESIGN section 2). make_map
// rejects a map whose free space has no room at this clearance.
constexpr double kSamplerClearance = 0.0075;

// A map: obstacle polygons inside D = [0,1]^2 as the simulator holds them,
// with their triangulations. Built only through make_map (or the loaders and
// generators, which call it), so every Map is valid.
struct Map {
  ProcessedGeometry geometry;
  std::string meta_json = "{}";  // the file's "meta" object, verbatim JSON
};

// Validates and processes raw polygons into a Map; `where` names the source
// in error messages (a file name, "generator forest seed 3").
Map make_map(const std::vector<Polygon>& raw_obstacles, const std::string& where,
             std::string meta_json = "{}");

}  // namespace hexnav
