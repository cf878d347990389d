// prepare_map: the packed triangles, the two culling grids, the free-area
// table and the sampler's fallback pair.
#include <catch2/catch.hpp>
#include <algorithm>
#include <cmath>
#include <string>

#include "core/error.h"
#include "core/grid.h"
#include "core/predicates.h"
#include "maps/map_view.h"
#include "maps/generators.h"
#include "maps/map_io.h"
#include "maps/prepared.h"

using hexnav::Map;
using hexnav::PreparedMap;

namespace {

Map test_map() {
  return hexnav::parse_map(R"({"format": "hexnav-map/1", "obstacles": [
    {"outer": [[0.1, 0.1], [0.45, 0.1], [0.45, 0.45], [0.1, 0.45]],
     "holes": [[[0.2, 0.2], [0.2, 0.3], [0.3, 0.3], [0.3, 0.2]]]},
    {"outer": [[0.5, 0.5], [0.96875, 0.5], [0.75, 0.9]]},
    {"outer": [[0.0, 0.6], [0.1, 0.6], [0.1, 0.7], [0.0, 0.7]]}]})",
                           "prepared.json");
}

}  // namespace

TEST_CASE("prepare_map packs triangles with their areas and centroids", "[maps][prepared]") {
  const Map map = test_map();
  const PreparedMap p = hexnav::prepare_map(map);
  const auto& tris = map.geometry.obstacle_triangles;
  REQUIRE(p.triangles.size() == tris.size());
  REQUIRE(p.area.size() == tris.size());
  REQUIRE(p.centroid.size() == tris.size());
  for (std::size_t t = 0; t < tris.size(); ++t) {
    REQUIRE((p.triangles[t].a == tris[t].a && p.triangles[t].b == tris[t].b && p.triangles[t].c == tris[t].c));
    REQUIRE(p.area[t] == hexnav::triangle_signed_area(tris[t].a, tris[t].b, tris[t].c));
    REQUIRE(p.area[t] > 0);
    REQUIRE(p.centroid[t] == hexnav::triangle_centroid(tris[t].a, tris[t].b, tris[t].c));
  }
}

TEST_CASE("every triangle is listed in every grid cell its bounding box overlaps, ids ascending",
          "[maps][prepared]") {
  const Map map = test_map();
  for (int32_t n : {1, 7, 32}) {
    CAPTURE(n);
    const PreparedMap p = hexnav::prepare_map(map, n);
    REQUIRE(p.grid_cells == n);
    REQUIRE(p.cell_start.size() == std::size_t(n * n + 1));
    REQUIRE(p.cell_start.front() == 0);
    REQUIRE(std::size_t(p.cell_start.back()) == p.cell_triangles.size());
    for (int32_t c = 0; c < n * n; ++c) {
      REQUIRE(std::is_sorted(p.cell_triangles.begin() + p.cell_start[c], p.cell_triangles.begin() + p.cell_start[c + 1]));
      REQUIRE(std::adjacent_find(p.cell_triangles.begin() + p.cell_start[c],
                                 p.cell_triangles.begin() + p.cell_start[c + 1]) ==
              p.cell_triangles.begin() + p.cell_start[c + 1]);
    }
    for (std::size_t t = 0; t < p.triangles.size(); ++t) {
      const hexnav::Triangle& tri = p.triangles[t];
      const hexnav::CellRange r = hexnav::grid_cells_of_box(
          std::min({tri.a.x, tri.b.x, tri.c.x}), std::min({tri.a.y, tri.b.y, tri.c.y}),
          std::max({tri.a.x, tri.b.x, tri.c.x}), std::max({tri.a.y, tri.b.y, tri.c.y}), n);
      for (int32_t i = r.i0; i <= r.i1; ++i) {
        for (int32_t j = r.j0; j <= r.j1; ++j) {
          const int32_t c = i * n + j;
          REQUIRE(std::binary_search(p.cell_triangles.begin() + p.cell_start[c],
                                     p.cell_triangles.begin() + p.cell_start[c + 1], int32_t(t)));
        }
      }
    }
    // the centroid grid lists each triangle exactly once, in its centroid's cell
    REQUIRE(p.centroid_cell_start.size() == std::size_t(n * n + 1));
    REQUIRE(p.centroid_cell_triangles.size() == p.triangles.size());
    for (int32_t c = 0; c < n * n; ++c) {
      for (int32_t k = p.centroid_cell_start[c]; k < p.centroid_cell_start[c + 1]; ++k) {
        const int32_t t = p.centroid_cell_triangles[k];
        if (k > p.centroid_cell_start[c]) REQUIRE(p.centroid_cell_triangles[k - 1] < t);
        const hexnav::Vec2 m = p.centroid[t];
        REQUIRE(hexnav::grid_coordinate(m.y, n) * n + hexnav::grid_coordinate(m.x, n) == c);
      }
    }
  }
  CHECK_THROWS_AS(hexnav::prepare_map(map, 0), hexnav::Error);
}

TEST_CASE("the free-area table is an ascending cdf ending exactly at 1", "[maps][prepared]") {
  const Map map = test_map();
  const PreparedMap p = hexnav::prepare_map(map);
  REQUIRE(p.free_triangles.size() == map.geometry.free_triangles.size());
  REQUIRE(p.free_area_cdf.size() == p.free_triangles.size());
  REQUIRE(std::is_sorted(p.free_area_cdf.begin(), p.free_area_cdf.end()));
  REQUIRE(p.free_area_cdf.front() > 0.0f);
  REQUIRE(p.free_area_cdf.back() == 1.0f);
  // each step is the triangle's share of the free area (float rounding)
  double total = 0;
  for (const hexnav::Triangle& t : p.free_triangles) total += 0.5 * hexnav::orient2d(t.a, t.b, t.c);
  double running = 0;
  for (std::size_t f = 0; f < p.free_triangles.size(); ++f) {
    const hexnav::Triangle& t = p.free_triangles[f];
    running += 0.5 * hexnav::orient2d(t.a, t.b, t.c);
    REQUIRE(p.free_area_cdf[f] == Approx(running / total).margin(1e-6));
  }
}

TEST_CASE("the fallback pair is two distinct points at the sampler's clearance", "[maps][prepared]") {
  const Map map = test_map();
  const PreparedMap p = hexnav::prepare_map(map);
  const hexnav::MapView v = hexnav::view_of(p);
  REQUIRE(v.num_triangles == int32_t(p.triangles.size()));
  REQUIRE(v.num_free == int32_t(p.free_triangles.size()));
  REQUIRE(v.cell_start == p.cell_start.data());
  REQUIRE_FALSE(p.fallback_start == p.fallback_goal);
  REQUIRE(hexnav::has_clearance(v, p.fallback_start, float(hexnav::kDefaultSamplerClearance)));
  REQUIRE(hexnav::has_clearance(v, p.fallback_goal, float(hexnav::kDefaultSamplerClearance)));
}

namespace {

// The reference of has_clearance: asks every triangle, with no grid and no
// box filter.
bool clear_of_every_triangle(const PreparedMap& p, hexnav::Vec2 q, float clearance) {
  if (!(q.x >= clearance && q.x <= 1.0f - clearance && q.y >= clearance && q.y <= 1.0f - clearance)) return false;
  const double c2 = double(clearance) * double(clearance);
  for (const hexnav::Triangle& t : p.triangles) {
    if (hexnav::point_in_triangle(q, t.a, t.b, t.c)) return false;
    if (hexnav::point_segment_distance2(q, t.a, t.b) < c2 || hexnav::point_segment_distance2(q, t.b, t.c) < c2 ||
        hexnav::point_segment_distance2(q, t.c, t.a) < c2) {
      return false;
    }
  }
  return true;
}

}  // namespace

TEST_CASE("has_clearance agrees with the distance to every triangle near obstacles and away from them", "[maps][prepared]") {
  const PreparedMap p = hexnav::prepare_map(hexnav::generate_map("forest", 3, hexnav::parse_budget("complex")));
  const hexnav::MapView v = hexnav::view_of(p);
  const float clearance = float(hexnav::kDefaultSamplerClearance);
  auto reference = [&](hexnav::Vec2 q) { return clear_of_every_triangle(p, q, clearance); };
  uint64_t state = 5;
  auto uniform = [&]() {
    state = state * 6364136223846793005ull + 1442695040888963407ull;
    return float(double(state >> 40) * 0x1.0p-24);
  };
  int clear = 0, total = 0;
  hexnav::Vec2 previous{0.5f, 0.5f};
  bool previous_expected = reference(previous);
  for (int i = 0; i < 40000; ++i, ++total) {
    // half uniform over D, half within two clearances of a triangle corner
    hexnav::Vec2 q{uniform(), uniform()};
    if (i % 2) {
      const hexnav::Triangle& t = p.triangles[std::size_t(uniform() * float(p.triangles.size()))];
      q = {t.a.x + (uniform() - 0.5f) * 4 * clearance, t.a.y + (uniform() - 0.5f) * 4 * clearance};
    }
    const bool expected = reference(q);
    clear += expected;
    INFO("point (" << q.x << ", " << q.y << "), previous (" << previous.x << ", " << previous.y << ")");
    REQUIRE(hexnav::has_clearance(v, q, clearance) == expected);
    // the paired walk of the reset sampler, in both orders
    REQUIRE(hexnav::both_have_clearance(v, previous, q, clearance) == (previous_expected && expected));
    REQUIRE(hexnav::both_have_clearance(v, q, previous, clearance) == (previous_expected && expected));
    previous = q;
    previous_expected = expected;
  }
  CHECK(clear > total / 10);
  CHECK(total - clear > total / 10);
}

TEST_CASE("both_have_clearance agrees with the distance to every triangle over boxes of many cells",
          "[maps][prepared]") {
  // A clearance of several grid cells: the paired walk crosses rows and
  // columns of cells, empty ones included, at different lengths per point.
  const PreparedMap p = hexnav::prepare_map(hexnav::generate_map("ruins", 2, hexnav::parse_budget("complex")));
  const hexnav::MapView v = hexnav::view_of(p);
  uint64_t state = 11;
  auto uniform = [&]() {
    state = state * 6364136223846793005ull + 1442695040888963407ull;
    return float(double(state >> 40) * 0x1.0p-24);
  };
  int agreements = 0;
  for (float clearance : {0.003f, 0.02f, 0.07f}) {
    for (int i = 0; i < 4000; ++i) {
      const hexnav::Vec2 a{uniform(), uniform()}, b{uniform(), uniform()};
      const bool expected = clear_of_every_triangle(p, a, clearance) && clear_of_every_triangle(p, b, clearance);
      INFO("clearance " << clearance << ", (" << a.x << ", " << a.y << ") and (" << b.x << ", " << b.y << ")");
      REQUIRE(hexnav::both_have_clearance(v, a, b, clearance) == expected);
      agreements += expected;
    }
  }
  CHECK(agreements > 100);  // both outcomes occur
  CHECK(agreements < 11900);
}
