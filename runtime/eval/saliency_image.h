#pragma once
// Saliency pictures (the paper's appendix E, `hexnav explain`): the gradient
// magnitude of the policy's log-probability of its action with respect to
// each observed triangle's features, drawn over the map with the hex cells
// of the observation. The gradients come from the learner
// (learn/learned_policy.h); this file only draws. Plain C++.
#include <cstdint>
#include <string>
#include <vector>

#include "core/hex.h"
#include "core/vec2.h"
#include "env/config.h"
#include "maps/map.h"
#include "render/raster_image.h"

namespace hexnav::eval {

// One observation's saliency.
struct Saliency {
  std::string obs = "hex";            // "hex" (cells and triangles) or "tris" (triangles only)
  HexConfig hex;                      // the observation's HEX sizes (s, R, M, K_cell)
  Vec2 agent, goal;                   // world units
  std::vector<float> triangle;        // HEX [M][K_cell], TRIS [N_max]: sum over the 12 features of |d log pi / d feature|
  std::vector<int32_t> triangle_id;   // the same shape: the map triangle each slot holds, -1 for padding
  std::vector<float> cell;            // HEX [M]: the cell's triangles' sum
  std::vector<Axial> cell_of_row;     // HEX [M]: each occupied row's hex cell (ego lattice)
  std::vector<uint8_t> cell_mask;     // HEX [M]: 1 where the row is an occupied cell
  Vec2 action;                        // the policy's (mean) action, ego frame
  double log_prob = 0;                // its log-probability
};

// The picture: the map with the agent (blue disc) and goal (green star);
// HEX: left panel the cells' saliency (every ring cell outlined, the kept
// ones filled), right panel the triangles'; TRIS: the triangles' only.
// Colours: the inferno scale over [0, max] of each panel (normalised per
// frame as the paper's), with a colour bar. `panel_px`: side of one panel.
Image render_saliency(const Map& map, const Saliency& saliency, const std::string& title, int panel_px = 600);

// The inferno colour scale at u in [0, 1] (clamped).
Rgb inferno(double u);

}  // namespace hexnav::eval
