#pragma once
// Settings of the observations (DESIGN section 3), one struct per kind.
#include <cstdint>

namespace hexnav {

enum class ObsKind { none, hex, tris, raster };

// HEX observation (DESIGN section 3).
struct HexConfig {
  float s = 0.15f;       // hexagon circumradius, world units
  int32_t R = 3;         // ring radius: cells with hex distance <= R exist
  int32_t M = 24;        // occupied cells kept, nearest first
  int32_t K_cell = 64;   // triangles kept per cell, largest first
};

// TRIS observation.
struct TrisConfig {
  int32_t n_max = 256;   // nearest obstacle triangles kept
  float s = 0.15f;       // feature scale (as HEX's s)
};

// RASTER observation.
struct RasterConfig {
  int32_t G = 64;        // global map resolution
  int32_t P = 48;        // local crop resolution
  float rho = 0.3f;      // local crop half-width, world units
  int32_t static_resolution = 256;  // per-map grid the local crop reads bilinearly
};

}  // namespace hexnav
