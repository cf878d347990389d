#pragma once
// The eight map families of DESIGN section 2. Each generator is a deterministic
// function of (seed, budget) that returns raw polygons; make_map processes them.
#include <cstdint>
#include <string>
#include <vector>

#include "maps/map.h"

namespace hexnav {

// A primitive budget P x T: at most P obstacle polygons, each triangulated
// into at most T triangles.
struct Budget {
  int polygons = 64;
  int triangles_per_polygon = 256;
};

// "simple" = 6x10, "complex" = 64x256, or "PxT" with P, T >= 1; throws
// hexnav::Error naming the text otherwise.
Budget parse_budget(const std::string& text);
std::string budget_name(const Budget& budget);

// forest, ruins, hex-forest, dungeon, city, office, maze, teotihuacan.
const std::vector<std::string>& generator_names();
// The test families, generated and trained on when named but not listed by
// generator_names(): wall-gap (one wall across D with one gap).
const std::vector<std::string>& test_generator_names();
// Any of generator_names() and test_generator_names().
bool is_generator(const std::string& name);

// The raw polygons of family `name` for (seed, budget); throws hexnav::Error
// for an unknown name (listing the known ones).
std::vector<Polygon> generate_polygons(const std::string& name, uint64_t seed, const Budget& budget);

// generate_polygons then make_map; meta records generator, seed and budget.
Map generate_map(const std::string& name, uint64_t seed, const Budget& budget);

}  // namespace hexnav
