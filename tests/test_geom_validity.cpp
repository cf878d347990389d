// Polygon validity without GEOS's O(n^2) cases (issue 14, quadratic
// loading): the sweep's verdict (check_polygon_by_sweep) against GEOS's on
// random polygons full of touches and overlaps, large invalid polygons
// named by the sweep, and large rings that load and tile their area.
#include <catch2/catch.hpp>

#include <cmath>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "core/error.h"
#include "geom/exact_orientation.h"
#include "geom/geos_util.h"
#include "geom/process.h"

namespace {

using namespace hexnav;
using Catch::Matchers::Contains;

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

// A star-shaped ring around c of k vertices at random radii, its vertices on
// a grid of step 1/16 (so rings share vertices, touch edges and overlap).
Ring star_ring(std::mt19937& rng, Vec2d c, double r_max, int k, bool snap) {
  std::uniform_real_distribution<double> radius(0.3 * r_max, r_max);
  Ring ring;
  for (int i = 0; i < k; ++i) {
    const double t = 2 * M_PI * (i + 0.5 * std::uniform_real_distribution<double>(0, 1)(rng)) / k;
    const double r = radius(rng);
    Vec2d p{c.x + r * std::cos(t), c.y + r * std::sin(t)};
    if (snap) p = {std::round(p.x * 16) / 16, std::round(p.y * 16) / 16};
    ring.push_back(p);
  }
  return ring;
}

bool geos_valid(const Polygon& p) {
  geos::Context ctx;
  geos::Geometry g = geos::make_polygon(ctx, p);
  const char valid = GEOSisValid_r(ctx.get(), g.get());
  REQUIRE((valid == 0 || valid == 1));
  return valid == 1;
}

// A star of `spikes` spikes (2 * spikes vertices) around (0.5, 0.5).
Ring star(int spikes, double inner = 0.1, double outer = 0.4) {
  Ring ring;
  for (int i = 0; i < 2 * spikes; ++i) {
    const double t = M_PI * i / spikes, r = i % 2 ? inner : outer;
    ring.push_back({0.5 + r * std::cos(t), 0.5 + r * std::sin(t)});
  }
  return ring;
}

double area_of(const Triangle& t) {
  const Vec2d a = to_double(t.a), b = to_double(t.b), c = to_double(t.c);
  return 0.5 * cross(b - a, c - a);
}

Ring square(double x0, double y0, double x1, double y1) { return {{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}}; }

}  // namespace

TEST_CASE("the sweep's validity agrees with GEOS on random polygons with touching and overlapping rings",
          "[geom]") {
  std::mt19937 rng(14);
  std::uniform_real_distribution<double> u(0, 1);
  int valid = 0, invalid = 0, undecided = 0;
  for (int trial = 0; trial < 3000; ++trial) {
    const bool snap = trial % 2 == 0;
    Polygon p;
    p.outer = star_ring(rng, {0.5, 0.5}, 0.45, 3 + int(u(rng) * 12), snap);
    const int holes = int(u(rng) * 4);
    for (int h = 0; h < holes; ++h)
      p.holes.push_back(star_ring(rng, {0.2 + 0.6 * u(rng), 0.2 + 0.6 * u(rng)}, 0.05 + 0.2 * u(rng),
                                  3 + int(u(rng) * 6), snap));
    // a ring of fewer than 3 distinct or collinear vertices is validate_obstacles' to reject first
    bool degenerate = false;
    for (std::size_t r = 0; r <= p.holes.size(); ++r) {
      const Ring& ring = r == 0 ? p.outer : p.holes[r - 1];
      bool flat = true;
      for (std::size_t k = 2; k < ring.size() && flat; ++k) flat = exact_orientation(ring[0], ring[1], ring[k]) == 0;
      degenerate = degenerate || flat;
    }
    if (degenerate) continue;
    const PolygonCheck c = check_polygon_by_sweep(p);
    if (c.fault == PolygonFault::undecided) {
      ++undecided;
      continue;
    }
    INFO("trial " << trial << ", fault " << int(c.fault) << ", holes " << p.holes.size());
    CHECK(geos_valid(p) == (c.fault == PolygonFault::none));
    (c.fault == PolygonFault::none ? valid : invalid) += 1;
  }
  // every branch is exercised
  CHECK(valid > 300);
  CHECK(invalid > 300);
  CHECK(undecided > 10);
}

TEST_CASE("the sweep names each fault of GEOS's rules", "[geom]") {
  Polygon bowtie;
  bowtie.outer = {{0.1, 0.1}, {0.3, 0.3}, {0.3, 0.1}, {0.1, 0.3}};
  PolygonCheck c = check_polygon_by_sweep(bowtie);
  CHECK(c.fault == PolygonFault::crossing);
  CHECK(std::abs(c.at.x - 0.2) < 1e-12);
  CHECK(std::abs(c.at.y - 0.2) < 1e-12);

  Polygon figure_eight;  // meets itself at (0.2, 0.2)
  figure_eight.outer = {{0.1, 0.1}, {0.2, 0.2}, {0.3, 0.1}, {0.3, 0.3}, {0.2, 0.2}, {0.1, 0.3}};
  c = check_polygon_by_sweep(figure_eight);
  CHECK(c.fault == PolygonFault::self_touch);
  CHECK((c.at.x == 0.2 && c.at.y == 0.2));

  Polygon outside;
  outside.outer = square(0.1, 0.1, 0.4, 0.4);
  outside.holes = {square(0.2, 0.2, 0.3, 0.3), square(0.6, 0.6, 0.7, 0.7)};
  c = check_polygon_by_sweep(outside);
  CHECK(c.fault == PolygonFault::hole_outside);
  CHECK(c.ring == 2);

  Polygon nested;
  nested.outer = square(0.1, 0.1, 0.9, 0.9);
  nested.holes = {square(0.2, 0.2, 0.8, 0.8), square(0.4, 0.4, 0.6, 0.6)};
  c = check_polygon_by_sweep(nested);
  CHECK(c.fault == PolygonFault::nested_hole);
  CHECK(c.ring == 2);

  Polygon shell_in_hole;
  shell_in_hole.outer = square(0.4, 0.4, 0.6, 0.6);
  shell_in_hole.holes = {square(0.1, 0.1, 0.9, 0.9)};
  CHECK(check_polygon_by_sweep(shell_in_hole).fault == PolygonFault::hole_outside);

  Polygon touching;  // a hole touching the shell at a vertex: GEOS decides (valid here)
  touching.outer = square(0.1, 0.1, 0.4, 0.4);
  touching.holes = {{{0.1, 0.25}, {0.2, 0.2}, {0.2, 0.3}}};
  CHECK(check_polygon_by_sweep(touching).fault == PolygonFault::undecided);

  Polygon holed;
  holed.outer = square(0.1, 0.1, 0.9, 0.9);
  holed.holes = {star(50, 0.05, 0.3)};
  CHECK(check_polygon_by_sweep(holed).fault == PolygonFault::none);
}

TEST_CASE("large invalid polygons are rejected naming the vertex, as GEOS names small ones", "[geom]") {
  // a star of 3000 spikes whose last spike is bent back across five others
  Polygon bent;
  bent.outer = star(3000);
  bent.outer.back() = bent.outer[bent.outer.size() - 11] * (1 + 1e-9);
  std::string m = error_of([&] { validate_obstacles({bent}, "m"); });
  CHECK_THAT(m, Contains("m: obstacle 0, ring 0, vertex 5998 (the edge to vertex 5999): the polygon intersects itself"));
  CHECK_THAT(m, Contains("two edges cross"));

  Polygon outside;
  outside.outer = square(0.05, 0.05, 0.95, 0.95);
  outside.holes = {star(3000, 0.05, 0.3), square(1.2, 1.2, 1.3, 1.3)};
  CHECK_THAT(error_of([&] { validate_obstacles({outside}, "m"); }),
             Contains("m: obstacle 0, ring 2: the hole lies outside its shell"));

  Polygon nested;
  nested.outer = square(0.01, 0.01, 0.99, 0.99);
  nested.holes = {star(3000, 0.1, 0.45), square(0.48, 0.48, 0.52, 0.52)};
  CHECK_THAT(error_of([&] { validate_obstacles({nested}, "m"); }),
             Contains("m: obstacle 0, ring 2: the hole lies inside another hole"));

  // the same faults on small polygons keep GEOS's words
  Polygon small = bent;
  small.outer = star(30);
  small.outer.back() = small.outer[small.outer.size() - 11] * (1 + 1e-9);
  CHECK_THAT(error_of([&] { validate_obstacles({small}, "m"); }), Contains("(GEOS: Self-intersection)"));
}

TEST_CASE("large rings, stars and star-shaped holes load and their triangles tile the polygon", "[geom]") {
  Polygon spiky;
  spiky.outer = star(4000);  // 8000 vertices: above the size inserted vertex by vertex
  Polygon holed;
  holed.outer = square(0.02, 0.02, 0.98, 0.98);
  holed.holes = {star(1500, 0.1, 0.45)};
  for (const Polygon& p : {spiky, holed}) {
    const ProcessedGeometry g = process_obstacles({p}, "m");
    REQUIRE(g.obstacles.size() == 1);
    double obstacle = 0, free = 0;
    for (const Triangle& t : g.obstacle_triangles) obstacle += area_of(t);
    for (const Triangle& t : g.free_triangles) free += area_of(t);
    double expected = ring_signed_area(g.obstacles[0].outer);
    for (const Ring& h : g.obstacles[0].holes) expected += ring_signed_area(h);
    // the triangles' float32 vertices are the polygon's (process rounds them): exact up to the double sums
    CHECK(std::abs(obstacle - expected) < 1e-9);
    CHECK(std::abs(obstacle + free - 1.0) < 1e-9);
  }
}
