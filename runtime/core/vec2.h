#pragma once
#include "core/hd.h"

namespace hexnav {

// A 2D vector. Vec2 (float32) is what the simulator stores; Vec2d (double) is
// what the host-only geometry pipeline works in.
template <class T>
struct Vec2T {
  T x = 0, y = 0;
};
using Vec2 = Vec2T<float>;
using Vec2d = Vec2T<double>;

template <class T> HEXNAV_HD Vec2T<T> operator+(Vec2T<T> a, Vec2T<T> b) { return {a.x + b.x, a.y + b.y}; }
template <class T> HEXNAV_HD Vec2T<T> operator-(Vec2T<T> a, Vec2T<T> b) { return {a.x - b.x, a.y - b.y}; }
template <class T> HEXNAV_HD Vec2T<T> operator*(T k, Vec2T<T> a) { return {k * a.x, k * a.y}; }
template <class T> HEXNAV_HD Vec2T<T> operator*(Vec2T<T> a, T k) { return {a.x * k, a.y * k}; }
template <class T> HEXNAV_HD Vec2T<T> operator/(Vec2T<T> a, T k) { return {a.x / k, a.y / k}; }
template <class T> HEXNAV_HD bool operator==(Vec2T<T> a, Vec2T<T> b) { return a.x == b.x && a.y == b.y; }
template <class T> HEXNAV_HD bool operator!=(Vec2T<T> a, Vec2T<T> b) { return !(a == b); }
template <class T> HEXNAV_HD T dot(Vec2T<T> a, Vec2T<T> b) { return a.x * b.x + a.y * b.y; }
template <class T> HEXNAV_HD T cross(Vec2T<T> a, Vec2T<T> b) { return a.x * b.y - a.y * b.x; }
template <class T> HEXNAV_HD T norm2(Vec2T<T> a) { return a.x * a.x + a.y * a.y; }

HEXNAV_HD Vec2d to_double(Vec2 a) { return {double(a.x), double(a.y)}; }

// The ego frame of DESIGN section 3: origin at the agent, x-axis toward the
// goal. cos/sin come from the goal offset divided by its length (no
// trigonometric functions, so host and device round identically).
struct EgoFrame {
  Vec2 origin;
  float cos_theta = 1, sin_theta = 0;
};

// The ego frame at agent x toward goal g, and |g - x| in *length where
// given; requires g != x (the caller checks the length where it may be 0).
HEXNAV_HD EgoFrame ego_frame_of(Vec2 x, Vec2 g, float* length = nullptr) {
  const float dx = g.x - x.x, dy = g.y - x.y;
  const float L = sqrtf(dx * dx + dy * dy);
  if (length) *length = L;
  return {x, dx / L, dy / L};
}

// p_ego = R^T (p - x)
HEXNAV_HD Vec2 to_ego(const EgoFrame& f, Vec2 p) {
  const Vec2 d = p - f.origin;
  return {f.cos_theta * d.x + f.sin_theta * d.y, f.cos_theta * d.y - f.sin_theta * d.x};
}

// world vector = R v (for ego-frame actions)
HEXNAV_HD Vec2 rotate_from_ego(const EgoFrame& f, Vec2 v) {
  return {f.cos_theta * v.x - f.sin_theta * v.y, f.sin_theta * v.x + f.cos_theta * v.y};
}

}  // namespace hexnav
