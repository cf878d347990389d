#include "maps/components.h"

#include <algorithm>
#include <cstring>
#include <numeric>
#include <tuple>

#include "core/predicates.h"

namespace hexnav {
namespace {

// A point's exact bits, so edges are matched by identical float32 vertices.
uint64_t point_key(Vec2 p) {
  uint32_t x, y;
  std::memcpy(&x, &p.x, 4);
  std::memcpy(&y, &p.y, 4);
  return (uint64_t(x) << 32) | y;
}

int32_t find_root(std::vector<int32_t>& parent, int32_t i) {
  while (parent[size_t(i)] != i) {
    parent[size_t(i)] = parent[size_t(parent[size_t(i)])];
    i = parent[size_t(i)];
  }
  return i;
}

}  // namespace

FreeComponents label_free_components(const std::vector<Triangle>& free_triangles) {
  const int32_t F = int32_t(free_triangles.size());
  // Every edge as (lower endpoint key, higher endpoint key, triangle); sorted,
  // equal edges lie next to each other.
  struct Edge {
    uint64_t lo, hi;
    int32_t triangle;
  };
  std::vector<Edge> edges;
  edges.reserve(size_t(F) * 3);
  for (int32_t f = 0; f < F; ++f) {
    const Triangle& t = free_triangles[size_t(f)];
    const uint64_t k[3] = {point_key(t.a), point_key(t.b), point_key(t.c)};
    for (int e = 0; e < 3; ++e) {
      const uint64_t u = k[e], v = k[(e + 1) % 3];
      edges.push_back({std::min(u, v), std::max(u, v), f});
    }
  }
  std::sort(edges.begin(), edges.end(), [](const Edge& a, const Edge& b) {
    return std::tie(a.lo, a.hi, a.triangle) < std::tie(b.lo, b.hi, b.triangle);
  });
  std::vector<int32_t> parent(static_cast<size_t>(F));
  std::iota(parent.begin(), parent.end(), 0);
  for (size_t i = 1; i < edges.size(); ++i) {
    if (edges[i].lo != edges[i - 1].lo || edges[i].hi != edges[i - 1].hi) continue;
    const int32_t a = find_root(parent, edges[i].triangle), b = find_root(parent, edges[i - 1].triangle);
    if (a != b) parent[size_t(std::max(a, b))] = std::min(a, b);
  }

  FreeComponents out;
  out.of_triangle.assign(size_t(F), -1);
  std::vector<int32_t> label_of_root(static_cast<size_t>(F), -1);
  for (int32_t f = 0; f < F; ++f) {
    const int32_t r = find_root(parent, f);
    if (label_of_root[size_t(r)] < 0) {
      label_of_root[size_t(r)] = out.count();
      out.area.push_back(0.0);
    }
    const int32_t c = label_of_root[size_t(r)];
    out.of_triangle[size_t(f)] = c;
    const Triangle& t = free_triangles[size_t(f)];
    out.area[size_t(c)] += std::max(0.0, 0.5 * orient2d(t.a, t.b, t.c));
  }
  return out;
}

}  // namespace hexnav
