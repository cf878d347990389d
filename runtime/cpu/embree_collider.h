#pragma once
// Collision queries on the CPU (DESIGN sections 2 and 7). Embree 3's BVH over
// the obstacle triangles only finds candidates; the shared predicate
// segment_meets_triangle (core/predicates.h) decides, so the CPU backend
// takes exactly the decision of segment_blocked_grid (maps/map_view.h), the
// CUDA backend's path. Plain C++: no Embree type appears here.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/vec2.h"
#include "geom/polygon.h"

namespace hexnav {

struct PreparedMap;

// One Embree scene over one map's obstacle triangles. All Embree scenes of a
// process share one Embree device, created on first use (thread-safely) and
// released when the last collider is gone.
//
// Queries are const and thread-safe: any number of threads may call blocked
// and blocked_batch on one collider at once. Construction and destruction
// are not concurrent with queries on the same collider.
class EmbreeCollider {
 public:
  // Builds the scene over a copy of `obstacle_triangles` (float32, either
  // orientation; degenerate triangles are allowed and count as their edges).
  // `where` names the source in error messages ("map bank, map 12").
  // Throws hexnav::Error when a vertex is not finite or lies beyond
  // kCoordinateLimit (geom/process.h), naming the triangle, vertex and
  // coordinate (Embree would silently drop such a primitive), and when
  // Embree reports an error.
  explicit EmbreeCollider(const std::vector<Triangle>& obstacle_triangles,
                          const std::string& where = "EmbreeCollider");
  // The obstacle triangles of a prepared map (maps/prepared.h).
  explicit EmbreeCollider(const PreparedMap& map, const std::string& where = "EmbreeCollider");

  ~EmbreeCollider();
  EmbreeCollider(EmbreeCollider&&) noexcept;
  EmbreeCollider& operator=(EmbreeCollider&&) noexcept;
  EmbreeCollider(const EmbreeCollider&) = delete;
  EmbreeCollider& operator=(const EmbreeCollider&) = delete;

  // The blocked test of DESIGN section 2: the closed segment [p, q] leaves
  // D = [0,1]^2 (segment_inside_domain is false; a NaN endpoint counts as
  // leaving) or meets an obstacle triangle's interior or boundary. p == q is
  // allowed (blocked iff the point is outside D or in a closed triangle).
  bool blocked(Vec2 p, Vec2 q) const;

  // blocked for n segments. A thread that calls this runs the n queries
  // itself (callers parallelise over environments).
  //   inputs:  p [n], q [n]  world units, host memory
  //   outputs: out [n]       1 = blocked, 0 = free
  void blocked_batch(const Vec2* p, const Vec2* q, uint8_t* out, int64_t n) const;

  int64_t num_triangles() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> m_impl;
};

}  // namespace hexnav
