#pragma once
// Pictures of maps: free space light, each obstacle polygon filled with its
// triangulation's edges drawn thin and darker, polygon outlines dark, and the
// border of D.
#include "maps/map.h"
#include "render/raster_image.h"

namespace hexnav {

struct MapImageStyle {
  int size_px = 800;         // side of the square image, pixels; default 800
  int supersample = 3;       // drawn at this factor then box-filtered (antialiasing); default 3
  bool free_edges = false;   // also draw the free-space triangulation, faintly; default off
};

// D fills the image but for a small margin; y points up (world) as the image is read.
Image render_map_image(const Map& map, const MapImageStyle& style = {});

}  // namespace hexnav
