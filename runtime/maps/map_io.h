#pragma once
// Map files (DESIGN section 6): the hexnav JSON format
//   {"format": "hexnav-map/1", "obstacles": [{"outer": [[x,y],...], "holes": [[[x,y],...],...]}], "meta": {...}}
// and GeoJSON FeatureCollections of Polygons.
#include <string>

#include "maps/map.h"

namespace hexnav {

// Largest map file accepted, in bytes.
constexpr std::size_t kMaxMapFileBytes = 64u << 20;
// Deepest JSON nesting accepted (the parser's stack is bounded by this).
constexpr int kMaxJsonDepth = 64;

// Parses and validates map text (either format); `where` names the source in errors.
Map parse_map(const std::string& text, const std::string& where);
// Reads and parses a file; errors name the path.
Map load_map(const std::string& path);
// The map in the hexnav JSON format (floats with 9 significant digits).
std::string map_to_json(const Map& map);
// Writes to a temporary file beside `path` and renames it: never a partly written file.
void save_map(const Map& map, const std::string& path);
// Writes `text` to `path` atomically (temporary file and rename).
void write_file_atomically(const std::string& path, const std::string& text);

}  // namespace hexnav
