#pragma once
#include <string>
#include <vector>

#include "core/task.h"
#include "geom/process.h"

namespace hexnav {

// A map: obstacle polygons inside D = [0,1]^2 as the simulator holds them,
// with their triangulations. Built only through make_map (or the loaders and
// generators, which call it), so every Map is valid.
struct Map {
  ProcessedGeometry geometry;
  std::string meta_json = "{}";  // the file's "meta" object, verbatim JSON
};

// Validates and processes raw polygons into a Map; `where` names the source
// in error messages (a file name, "generator forest seed 3"). Rejects a map
// whose free space has no room at `clearance` (world units; default: the
// default task's sampler clearance, alpha / 4, core/task.h) from the
// obstacles and the border of D, naming that clearance.
Map make_map(const std::vector<Polygon>& raw_obstacles, const std::string& where, std::string meta_json = "{}",
             double clearance = kDefaultSamplerClearance);

}  // namespace hexnav
