#pragma once
// Pieces the CPU observation builders share (internal to runtime/obs).
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/vec2.h"
#include "obs/cpu_obs.h"
#include "obs/simd.h"

namespace hexnav {
namespace obs_detail {

// The ego frame, or hexnav::Error naming the builder when there is none
// (agent at its goal) or the state is not finite.
inline EgoFrame ego_frame_or_throw(Vec2 pos, Vec2 goal, const char* where, float* length) {
  const EgoFrame frame = ego_frame_of(pos, goal, length);
  if (!(*length > 0.0f)) {
    const auto text = [](Vec2 p) { return "(" + std::to_string(p.x) + ", " + std::to_string(p.y) + ")"; };
    if (*length == 0.0f) {
      throw Error(std::string(where) + ": agent at its goal has no ego frame (position = goal = " + text(pos) +
                  ")");
    }
    throw Error(std::string(where) + ": position " + text(pos) + " or goal " + text(goal) + " is not finite");
  }
  return frame;
}

inline void zero_floats(float* p, std::size_t n) {
  if (n) std::memset(p, 0, n * sizeof(float));
}
inline void fill_bytes(uint8_t* p, uint8_t v, std::size_t n) {
  if (n) std::memset(p, v, n);
}

template <class T>
void grow(std::vector<T>& v, std::size_t n) {
  if (v.size() < n) v.resize(n);
}

inline void reserve_batch(FeatureBatch& b, std::size_t n) {
  for (std::vector<float>* v : {&b.ax, &b.ay, &b.bx, &b.by, &b.cx, &b.cy, &b.area, &b.ego_x, &b.ego_y, &b.origin_x,
                                &b.origin_y}) {
    grow(*v, n);
  }
}

inline void set_batch_entry(FeatureBatch& b, std::size_t k, const Triangle& t, float area, Vec2 ego_centroid,
                            Vec2 origin) {
  b.ax[k] = t.a.x, b.ay[k] = t.a.y, b.bx[k] = t.b.x, b.by[k] = t.b.y, b.cx[k] = t.c.x, b.cy[k] = t.c.y;
  b.area[k] = area;
  b.ego_x[k] = ego_centroid.x, b.ego_y[k] = ego_centroid.y;
  b.origin_x[k] = origin.x, b.origin_y[k] = origin.y;
}

// triangle_features of the first n entries of b into out [n][12].
void feature_rows(const EgoFrame& frame, float s, const FeatureBatch& b, int32_t n, float* out);

}  // namespace obs_detail
}  // namespace hexnav
