#include "maps/map.h"

#include <cstdio>
#include <utility>

#include "core/error.h"

namespace hexnav {

Map make_map(const std::vector<Polygon>& raw_obstacles, const std::string& where, std::string meta_json,
             double clearance) {
  Map map;
  map.geometry = process_obstacles(raw_obstacles, where);
  if (!free_space_has_clearance(map.geometry, clearance)) {
    char text[32];
    std::snprintf(text, sizeof text, "%g", clearance);
    throw Error(where + ": the free space has no room at clearance " + text +
                " (alpha/4) from the obstacles and the border of D, so the reset sampler could not place a start "
                "and a goal");
  }
  map.meta_json = std::move(meta_json);
  return map;
}

}  // namespace hexnav
