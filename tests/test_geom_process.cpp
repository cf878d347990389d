// The geometry pipeline (DESIGN section 2): triangulations tile their region
// exactly, checked against areas that GEOS computes independently from the raw
// input; and every rejection names the obstacle, ring and vertex.
#include <catch2/catch.hpp>

#include <cmath>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/predicates.h"
#include "geom/geos_util.h"
#include "geom/process.h"
#include "maps/map.h"

namespace {

using namespace hexnav;

Polygon rect(double x0, double y0, double x1, double y1) {
  Polygon p;
  p.outer = {{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}};
  return p;
}

Ring reversed(Ring r) { return Ring(r.rbegin(), r.rend()); }

double polygon_area(const Polygon& p) {
  double a = ring_signed_area(p.outer);
  for (const Ring& h : p.holes) a += ring_signed_area(h);  // holes are clockwise: negative
  return a;
}

std::vector<Polygon> as_polygons(const std::vector<Triangle>& triangles) {
  std::vector<Polygon> out;
  for (const Triangle& t : triangles) {
    Polygon p;
    p.outer = {to_double(t.a), to_double(t.b), to_double(t.c)};
    out.push_back(p);
  }
  return out;
}

double area_of(const geos::Context& ctx, const geos::Geometry& g) {
  double a = 0;
  REQUIRE(GEOSArea_r(ctx.get(), g.get(), &a) == 1);
  return a;
}

geos::Geometry union_of(const geos::Context& ctx, const std::vector<Polygon>& polygons) {
  geos::Geometry all = geos::make_multipolygon(ctx, polygons);
  return geos::checked(ctx, GEOSUnaryUnion_r(ctx.get(), all.get()), "union");
}

// Through a volatile: GCC 12.2 at -O2 may fold double(float(v)) to v when it
// vectorizes a pair of such conversions.
bool float_exact(double v) {
  volatile float f = static_cast<float>(v);
  return double(f) == v;
}

// The properties every processed geometry has, whatever the input:
// - obstacle rings: outer CCW, holes CW, float32 coordinates, no repeated or collinear vertices
// - triangles: CCW (free ones with positive float32 area); each polygon's triangles
//   contiguous, in polygon order, summing to the polygon's area
// - the obstacle triangles cover exactly the raw obstacles' union clipped to D
//   (GEOS, from the raw input), the free triangles the rest of D, and no two
//   triangles overlap: the union of all triangles has the area of their sum, 1.
// Tolerance 1e-6 of area: output coordinates are rounded to float32 (2^-24
// relative), which moves a boundary by at most 6e-8.
void check_tiling(const std::vector<Polygon>& raw, const ProcessedGeometry& g) {
  for (const Polygon& p : g.obstacles) {
    REQUIRE(ring_signed_area(p.outer) > 0);
    for (const Ring& h : p.holes) REQUIRE(ring_signed_area(h) < 0);
    for (std::size_t r = 0; r <= p.holes.size(); ++r) {
      const Ring& ring = r == 0 ? p.outer : p.holes[r - 1];
      REQUIRE(ring.size() >= 3);
      for (std::size_t k = 0; k < ring.size(); ++k) {
        const Vec2d a = ring[k], b = ring[(k + 1) % ring.size()], c = ring[(k + 2) % ring.size()];
        REQUIRE(float_exact(a.x));
        REQUIRE(float_exact(a.y));
        REQUIRE(a != b);
        REQUIRE(orient2d(Vec2{float(a.x), float(a.y)}, Vec2{float(b.x), float(b.y)},
                         Vec2{float(c.x), float(c.y)}) != 0);
      }
    }
  }
  REQUIRE(g.obstacle_of_triangle.size() == g.obstacle_triangles.size());
  std::vector<double> area_of_polygon(g.obstacles.size(), 0.0);
  for (std::size_t t = 0; t < g.obstacle_triangles.size(); ++t) {
    const Triangle& tri = g.obstacle_triangles[t];
    // CCW by the exact orientation (the float32 area formula can round a
    // legitimate sliver to zero)
    REQUIRE(orient2d(tri.a, tri.b, tri.c) > 0);
    const int32_t k = g.obstacle_of_triangle[t];
    REQUIRE(k >= 0);
    REQUIRE(k < int32_t(g.obstacles.size()));
    if (t > 0) REQUIRE(k >= g.obstacle_of_triangle[t - 1]);  // contiguous, in polygon order
    area_of_polygon[k] += 0.5 * orient2d(tri.a, tri.b, tri.c);
  }
  for (std::size_t k = 0; k < g.obstacles.size(); ++k)
    REQUIRE(area_of_polygon[k] == Approx(polygon_area(g.obstacles[k])).margin(1e-9));
  double free_sum = 0, obstacle_sum = 0;
  for (const Triangle& tri : g.free_triangles) {
    REQUIRE(triangle_signed_area(tri.a, tri.b, tri.c) > 0);
    free_sum += 0.5 * orient2d(tri.a, tri.b, tri.c);
  }
  for (double a : area_of_polygon) obstacle_sum += a;

  geos::Context ctx;
  geos::Geometry domain = geos::make_box(ctx, 0, 0, 1, 1);
  geos::Geometry raw_union = union_of(ctx, raw);
  geos::Geometry expected = geos::checked(
      ctx, GEOSIntersection_r(ctx.get(), raw_union.get(), domain.get()), "clip");
  const double expected_area = area_of(ctx, expected);
  CHECK(obstacle_sum == Approx(expected_area).margin(1e-6));
  CHECK(obstacle_sum + free_sum == Approx(1.0).margin(1e-6));

  if (!g.obstacle_triangles.empty()) {
    geos::Geometry obstacle_union = union_of(ctx, as_polygons(g.obstacle_triangles));
    geos::Geometry common = geos::checked(
        ctx, GEOSIntersection_r(ctx.get(), obstacle_union.get(), expected.get()), "common");
    CHECK(area_of(ctx, obstacle_union) == Approx(obstacle_sum).margin(1e-6));  // no overlap
    CHECK(area_of(ctx, common) == Approx(expected_area).margin(1e-6));         // the right place
  }
  std::vector<Triangle> all = g.obstacle_triangles;
  all.insert(all.end(), g.free_triangles.begin(), g.free_triangles.end());
  geos::Geometry all_union = union_of(ctx, as_polygons(all));
  CHECK(area_of(ctx, all_union) == Approx(1.0).margin(1e-6));  // union = sum = 1: no overlap
}

// Processing its own output changes nothing (so a saved map loads back the
// same): the output is valid input, and a fixed point.
void check_fixed_point(const ProcessedGeometry& g) {
  REQUIRE_NOTHROW(validate_obstacles(g.obstacles, "output"));
  const ProcessedGeometry again = process_obstacles(g.obstacles, "output");
  REQUIRE(again.obstacles.size() == g.obstacles.size());
  for (std::size_t k = 0; k < g.obstacles.size(); ++k) {
    CHECK(again.obstacles[k].outer == g.obstacles[k].outer);
    CHECK(again.obstacles[k].holes == g.obstacles[k].holes);
  }
  CHECK(again.obstacle_triangles.size() == g.obstacle_triangles.size());
  CHECK(again.free_triangles.size() == g.free_triangles.size());
}

ProcessedGeometry processed(const std::vector<Polygon>& raw) {
  ProcessedGeometry g = process_obstacles(raw, "test");
  check_tiling(raw, g);
  check_fixed_point(g);
  return g;
}

// Runs f, which must throw hexnav::Error, and returns the message.
template <class F>
std::string error_of(F f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  FAIL("no hexnav::Error was thrown");
  return "";
}

using Catch::Matchers::Contains;

}  // namespace

TEST_CASE("an empty map has two free triangles covering D", "[geom]") {
  const ProcessedGeometry g = processed({});
  CHECK(g.obstacles.empty());
  CHECK(g.obstacle_triangles.empty());
  CHECK(g.free_triangles.size() == 2);
}

TEST_CASE("a square with a hole triangulates into 8 triangles and leaves the hole free", "[geom]") {
  Polygon p = rect(0.25, 0.25, 0.75, 0.75);
  p.holes.push_back(rect(0.375, 0.375, 0.625, 0.625).outer);  // given CCW: orientation is normalised
  const ProcessedGeometry g = processed({p});
  REQUIRE(g.obstacles.size() == 1);
  REQUIRE(g.obstacles[0].holes.size() == 1);
  CHECK(g.obstacles[0].outer.size() == 4);
  CHECK(g.obstacle_triangles.size() == 8);  // n + 2h - 2 = 8 + 2 - 2
  CHECK(polygon_area(g.obstacles[0]) == Approx(0.25 - 0.0625));
  // free space: D (4 corners) with a square hole, and the square hole itself
  CHECK(g.free_triangles.size() == 8 + 2);
}

TEST_CASE("a hole touching its shell at one point is kept as a hole", "[geom]") {
  Polygon p = rect(0.25, 0.25, 0.75, 0.75);
  p.holes.push_back({{0.25, 0.5}, {0.5, 0.375}, {0.5, 0.625}});
  const ProcessedGeometry g = processed({p});
  REQUIRE(g.obstacles.size() == 1);
  CHECK(g.obstacles[0].holes.size() == 1);
  CHECK(polygon_area(g.obstacles[0]) == Approx(0.25 - 0.03125));
}

TEST_CASE("a union whose hole touches the outer boundary at one point keeps the hole", "[geom]") {
  // two overlapping halves of a square around a diamond that touches x = 0.8
  Polygon lower, upper;
  lower.outer = {{0.2, 0.2}, {0.8, 0.2}, {0.8, 0.5}, {0.65, 0.35}, {0.5, 0.5}, {0.2, 0.5}};
  upper.outer = {{0.2, 0.45}, {0.45, 0.45}, {0.5, 0.5}, {0.65, 0.65}, {0.8, 0.5}, {0.8, 0.8}, {0.2, 0.8}};
  const ProcessedGeometry g = processed({lower, upper});
  REQUIRE(g.obstacles.size() == 1);
  CHECK(g.obstacles[0].holes.size() == 1);
  CHECK(polygon_area(g.obstacles[0]) == Approx(0.36 - 0.045).epsilon(1e-6));
}

TEST_CASE("a union that pinches into two lobes at one point gives two polygons", "[geom]") {
  // a bar overlapping two triangles that touch each other only at (0.5, 0.5)
  Polygon left, right, bar = rect(0.1, 0.45, 0.3, 0.55);
  left.outer = {{0.2, 0.3}, {0.5, 0.5}, {0.2, 0.7}};
  right.outer = {{0.5, 0.5}, {0.8, 0.3}, {0.8, 0.7}};
  const ProcessedGeometry g = processed({left, right, bar});
  CHECK(g.obstacles.size() == 2);
}

TEST_CASE("two squares sharing an edge stay two polygons", "[geom]") {
  const ProcessedGeometry g = processed({rect(0.1, 0.1, 0.3, 0.3), rect(0.3, 0.1, 0.5, 0.3)});
  REQUIRE(g.obstacles.size() == 2);
  CHECK(g.obstacle_triangles.size() == 4);
  CHECK(g.obstacle_of_triangle == std::vector<int32_t>{0, 0, 1, 1});
}

TEST_CASE("squares sharing part of an edge or a corner stay separate", "[geom]") {
  const ProcessedGeometry g = processed(
      {rect(0.1, 0.1, 0.3, 0.3), rect(0.3, 0.2, 0.5, 0.4), rect(0.5, 0.4, 0.7, 0.6)});
  CHECK(g.obstacles.size() == 3);
  CHECK(g.obstacle_triangles.size() == 6);
}

TEST_CASE("two overlapping squares are united into one polygon", "[geom]") {
  const ProcessedGeometry g = processed({rect(0.1, 0.1, 0.4, 0.4), rect(0.3, 0.3, 0.6, 0.6)});
  REQUIRE(g.obstacles.size() == 1);
  CHECK(g.obstacles[0].outer.size() == 8);
  CHECK(g.obstacle_triangles.size() == 6);
  CHECK(polygon_area(g.obstacles[0]) == Approx(0.09 + 0.09 - 0.01).epsilon(1e-6));
}

TEST_CASE("a chain of overlaps unites into one polygon, a separate square stays apart", "[geom]") {
  const ProcessedGeometry g = processed({rect(0.1, 0.1, 0.3, 0.3), rect(0.7, 0.7, 0.9, 0.9),
                                         rect(0.2, 0.2, 0.4, 0.4), rect(0.35, 0.1, 0.5, 0.25)});
  CHECK(g.obstacles.size() == 2);
}

TEST_CASE("a polygon crossing the border of D is clipped to D", "[geom]") {
  const ProcessedGeometry g = processed({rect(-0.25, 0.375, 0.25, 0.625)});
  REQUIRE(g.obstacles.size() == 1);
  CHECK(g.obstacle_triangles.size() == 2);
  CHECK(polygon_area(g.obstacles[0]) == Approx(0.0625));
  for (const Vec2d& v : g.obstacles[0].outer) CHECK(v.x >= 0);
}

TEST_CASE("a polygon crossing a corner of D is clipped to the corner", "[geom]") {
  const ProcessedGeometry g = processed({{{{0.8, 0.9}, {1.3, 0.7}, {1.1, 1.4}}, {}}});
  REQUIRE(g.obstacles.size() == 1);
}

TEST_CASE("a U crossing the border of D is clipped into two pieces", "[geom]") {
  Polygon u;
  u.outer = {{-0.5, 0.2}, {0.3, 0.2}, {0.3, 0.4}, {-0.2, 0.4}, {-0.2, 0.6},
             {0.3, 0.6},  {0.3, 0.8}, {-0.5, 0.8}};
  const ProcessedGeometry g = processed({u});
  CHECK(g.obstacles.size() == 2);
  CHECK(g.obstacle_triangles.size() == 4);
}

TEST_CASE("a hole crossing the border of D opens the polygon into a C", "[geom]") {
  Polygon p = rect(-0.2, 0.2, 0.4, 0.8);
  p.holes.push_back(rect(-0.1, 0.3, 0.2, 0.7).outer);
  const ProcessedGeometry g = processed({p});
  REQUIRE(g.obstacles.size() == 1);
  CHECK(g.obstacles[0].holes.empty());
  CHECK(g.obstacles[0].outer.size() == 8);
  CHECK(g.obstacle_triangles.size() == 6);
}

TEST_CASE("polygons touching along a slanted edge with a T-junction stay separate", "[geom]") {
  // b's vertex (0.4, 0.2) lies on a's edge, up to the rounding of the decimal
  // inputs (which may make them overlap by a sliver, and so be united)
  Polygon a, b, c;
  a.outer = {{0.1, 0.1}, {0.7, 0.3}, {0.2, 0.5}};
  b.outer = {{0.1, 0.1}, {0.4, 0.2}, {0.5, 0.05}};
  c.outer = {{0.4, 0.2}, {0.7, 0.3}, {0.6, 0.1}};
  const ProcessedGeometry g = processed({a, b, c});
  CHECK(g.obstacles.size() >= 2);
}

TEST_CASE("a jittered grid of cells sharing vertices tiles D", "[geom]") {
  uint64_t state = 99;
  auto uniform = [&]() {
    state = state * 6364136223846793005ull + 1442695040888963407ull;
    return double(state >> 11) * 0x1.0p-53;
  };
  const int n = 8;
  std::vector<std::vector<Vec2d>> grid(n + 1, std::vector<Vec2d>(n + 1));
  for (int i = 0; i <= n; ++i)
    for (int j = 0; j <= n; ++j) {
      // border points stay on the border; inner points move by up to 0.3 cells
      const double jx = (j == 0 || j == n) ? 0 : 0.3 * (uniform() - 0.5) / n;
      const double jy = (i == 0 || i == n) ? 0 : 0.3 * (uniform() - 0.5) / n;
      grid[i][j] = {double(j) / n + jx, double(i) / n + jy};
    }
  std::vector<Polygon> cells;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      if (uniform() < 0.5) continue;
      Polygon p;
      p.outer = {grid[i][j], grid[i][j + 1], grid[i + 1][j + 1], grid[i + 1][j]};
      cells.push_back(p);
    }
  const ProcessedGeometry g = processed(cells);
  CHECK(g.obstacles.size() == cells.size());
  CHECK(g.obstacle_triangles.size() == 2 * cells.size());
}

TEST_CASE("polygons flush with the border of D or touching it at one point are kept", "[geom]") {
  Polygon diamond;
  diamond.outer = {{0, 0.5}, {0.2, 0.3}, {0.4, 0.5}, {0.2, 0.7}};
  Polygon corner = rect(0.75, 0, 1, 0.25);
  const ProcessedGeometry g = processed({diamond, corner, rect(0.5, 0.75, 0.75, 1)});
  REQUIRE(g.obstacles.size() == 3);
  CHECK(g.obstacle_triangles.size() == 6);
}

TEST_CASE("maze walls sharing edges and T-junctions stay separate and tile D", "[geom]") {
  // walls 0.05 thick on a 0.2 grid; coordinates such as 0.1 are not float32,
  // so the rounding must keep shared edges shared
  std::vector<Polygon> walls = {
      rect(0.1, 0.1, 0.9, 0.15),   // bottom
      rect(0.1, 0.15, 0.15, 0.9),  // left, standing on the bottom wall
      rect(0.5, 0.15, 0.55, 0.6),  // middle, a T-junction with the bottom wall
      rect(0.15, 0.6, 0.5, 0.65),  // between the left and the middle walls
      rect(0.55, 0.4, 0.8, 0.45),  // to the right of the middle wall
      rect(0.8, 0.3, 0.85, 0.7),   // T-junction on its end
      rect(0.0, 0.9, 0.4, 0.95),   // flush with x = 0
  };
  const ProcessedGeometry g = processed(walls);
  CHECK(g.obstacles.size() == walls.size());
  CHECK(g.obstacle_triangles.size() == 2 * walls.size());
}

TEST_CASE("collinear and repeated vertices are removed before triangulating", "[geom]") {
  Polygon p;
  p.outer = {{0.25, 0.25}, {0.5, 0.25},  {0.5, 0.25}, {0.75, 0.25}, {0.75, 0.5},
             {0.75, 0.75}, {0.5, 0.75},  {0.25, 0.75}, {0.25, 0.5}, {0.25, 0.25}};
  const ProcessedGeometry g = processed({p});
  REQUIRE(g.obstacles.size() == 1);
  CHECK(g.obstacles[0].outer.size() == 4);
  CHECK(g.obstacle_triangles.size() == 2);
  CHECK(g.free_triangles.size() == 8);
}

TEST_CASE("a clockwise outer ring comes out counter-clockwise with float32 coordinates", "[geom]") {
  Polygon p;
  p.outer = reversed({{0.1, 0.1}, {0.7, 0.2}, {0.3, 0.9}});
  const ProcessedGeometry g = processed({p});
  REQUIRE(g.obstacles.size() == 1);
  CHECK(ring_signed_area(g.obstacles[0].outer) > 0);
}

TEST_CASE("processing is deterministic", "[geom]") {
  std::vector<Polygon> raw = {rect(0.1, 0.1, 0.4, 0.4), rect(0.3, 0.3, 0.6, 0.6),
                              {{{0.6, 0.1}, {0.95, 0.2}, {0.7, 0.45}}, {}}};
  const ProcessedGeometry a = process_obstacles(raw, "a"), b = process_obstacles(raw, "b");
  REQUIRE(a.obstacle_triangles.size() == b.obstacle_triangles.size());
  for (std::size_t t = 0; t < a.obstacle_triangles.size(); ++t) {
    CHECK(a.obstacle_triangles[t].a == b.obstacle_triangles[t].a);
    CHECK(a.obstacle_triangles[t].b == b.obstacle_triangles[t].b);
    CHECK(a.obstacle_triangles[t].c == b.obstacle_triangles[t].c);
  }
  CHECK(a.free_triangles.size() == b.free_triangles.size());
}

TEST_CASE("random overlapping polygons tile D", "[geom]") {
  // star-shaped random polygons, many overlapping each other and the border
  uint64_t state = 12345;
  auto uniform = [&]() {
    state = state * 6364136223846793005ull + 1442695040888963407ull;
    return double(state >> 11) * 0x1.0p-53;
  };
  for (int map = 0; map < 20; ++map) {
    std::vector<Polygon> raw;
    const int count = 1 + int(uniform() * 12);
    for (int i = 0; i < count; ++i) {
      const double cx = -0.1 + 1.2 * uniform(), cy = -0.1 + 1.2 * uniform();
      const int n = 3 + int(uniform() * 10);
      Polygon p;
      for (int k = 0; k < n; ++k) {
        const double angle = 2 * M_PI * (k + 0.8 * uniform()) / n, r = 0.03 + 0.15 * uniform();
        p.outer.push_back({cx + r * std::cos(angle), cy + r * std::sin(angle)});
      }
      raw.push_back(p);
    }
    INFO("map " << map);
    try {
      processed(raw);
    } catch (const Error& e) {
      // a star entirely outside D is a legitimate rejection
      CHECK_THAT(std::string(e.what()), Contains("nothing of it lies inside D"));
    }
  }
}

// Rejections: one test per rule, each checking what the message names.

TEST_CASE("a non-finite coordinate is rejected naming obstacle, ring and vertex", "[geom]") {
  std::vector<Polygon> raw = {rect(0.1, 0.1, 0.2, 0.2), rect(0.3, 0.3, 0.4, 0.4)};
  raw[1].outer[2].x = std::nan("");
  CHECK_THAT(error_of([&] { validate_obstacles(raw, "map.json"); }),
             Contains("map.json: obstacle 1, ring 0, vertex 2: x = nan is not finite"));
  raw[1].outer[2].x = 0.4;
  Polygon holed = rect(0.5, 0.5, 0.9, 0.9);
  holed.holes.push_back(rect(0.6, 0.6, 0.7, 0.7).outer);
  holed.holes[0][1].y = -INFINITY;
  raw.push_back(holed);
  CHECK_THAT(error_of([&] { process_obstacles(raw, "map.json"); }),
             Contains("map.json: obstacle 2, ring 1, vertex 1: y = -inf is not finite"));
}

TEST_CASE("a coordinate beyond the limit is rejected", "[geom]") {
  std::vector<Polygon> raw = {rect(0.1, 0.1, 1500, 0.2)};
  CHECK_THAT(error_of([&] { validate_obstacles(raw, "m"); }),
             Contains("m: obstacle 0, ring 0, vertex 1: x = 1500 is beyond the coordinate limit"));
  raw = {rect(-1000, -1000, 0.2, 0.2)};  // the limit itself is allowed
  CHECK_NOTHROW(validate_obstacles(raw, "m"));
}

TEST_CASE("a ring with fewer than 3 distinct vertices is rejected", "[geom]") {
  Polygon p;
  p.outer = {{0.1, 0.1}, {0.2, 0.2}, {0.1, 0.1}};  // the closing vertex does not count
  CHECK_THAT(error_of([&] { validate_obstacles({p}, "m"); }),
             Contains("m: obstacle 0, ring 0: 2 distinct vertices; a ring needs at least 3"));
  p.outer = {};
  CHECK_THAT(error_of([&] { validate_obstacles({p}, "m"); }), Contains("0 distinct vertices"));
  p.outer = {{0.1, 0.1}, {0.2, 0.1}, {0.2, 0.2}, {0.1, 0.1}};  // closed triangle: fine
  CHECK_NOTHROW(validate_obstacles({p}, "m"));
  Polygon holed = rect(0.1, 0.1, 0.9, 0.9);
  holed.holes.push_back({{0.5, 0.5}, {0.5, 0.5}});
  CHECK_THAT(error_of([&] { validate_obstacles({holed}, "m"); }),
             Contains("m: obstacle 0, ring 1: 1 distinct vertices"));
}

TEST_CASE("a ring of zero area is rejected", "[geom]") {
  Polygon p;
  p.outer = {{0.1, 0.1}, {0.2, 0.2}, {0.4, 0.4}, {0.3, 0.3}};
  CHECK_THAT(error_of([&] { validate_obstacles({rect(0.5, 0.5, 0.6, 0.6), p}, "m"); }),
             Contains("m: obstacle 1, ring 0: zero area"));
}

TEST_CASE("a self-intersecting ring is rejected naming the vertex where it crosses", "[geom]") {
  Polygon bowtie;
  bowtie.outer = {{0.1, 0.1}, {0.3, 0.3}, {0.3, 0.1}, {0.1, 0.3}};  // edges 0-1 and 2-3 cross at (0.2, 0.2)
  const std::string m = error_of([&] { validate_obstacles({bowtie}, "m"); });
  CHECK_THAT(m, Contains("m: obstacle 0, ring 0, vertex 0 (the edge to vertex 1): "));
  CHECK_THAT(m, Contains("intersects itself"));
  CHECK_THAT(m, Contains("at (0.2, 0.2)"));
  Polygon spike;  // crossing at an existing vertex: that vertex is named
  spike.outer = {{0.1, 0.1}, {0.5, 0.1}, {0.5, 0.5}, {0.3, 0.1}, {0.1, 0.5}};
  CHECK_THAT(error_of([&] { validate_obstacles({spike}, "m"); }),
             Contains("m: obstacle 0, ring 0, vertex 3: the polygon intersects itself"));
}

TEST_CASE("a hole outside its shell is rejected naming the hole", "[geom]") {
  Polygon p = rect(0.1, 0.1, 0.4, 0.4);
  p.holes.push_back(rect(0.2, 0.2, 0.3, 0.3).outer);
  p.holes.push_back(rect(0.6, 0.6, 0.7, 0.7).outer);
  const std::string m = error_of([&] { validate_obstacles({p}, "m"); });
  CHECK_THAT(m, Contains("m: obstacle 0, ring 2, vertex "));
  CHECK_THAT(m, Contains("outside its shell"));
}

TEST_CASE("a hole crossing its shell is rejected", "[geom]") {
  Polygon p = rect(0.1, 0.1, 0.4, 0.4);
  p.holes.push_back(rect(0.3, 0.2, 0.5, 0.3).outer);
  CHECK_THAT(error_of([&] { validate_obstacles({p}, "m"); }), Contains("m: obstacle 0, ring "));
}

TEST_CASE("more vertices or polygons than the limits are rejected", "[geom]") {
  std::vector<Polygon> many(kMaxMapPolygons + 1, rect(0.1, 0.1, 0.2, 0.2));
  CHECK_THAT(error_of([&] { validate_obstacles(many, "m"); }),
             Contains("20001 obstacle polygons exceed the limit of 20000"));
  Polygon huge;
  for (std::size_t k = 0; k < kMaxMapVertices + 1; ++k) {
    const double angle = 2 * M_PI * double(k) / double(kMaxMapVertices + 1);
    huge.outer.push_back({0.5 + 0.4 * std::cos(angle), 0.5 + 0.4 * std::sin(angle)});
  }
  CHECK_THAT(error_of([&] { validate_obstacles({huge}, "m"); }),
             Contains("200001 vertices in total exceed the limit of 200000"));
  Polygon holey = rect(0, 0, 1, 1);
  holey.holes.assign(kMaxMapPolygons + 1, rect(0.1, 0.1, 0.2, 0.2).outer);
  CHECK_THAT(error_of([&] { validate_obstacles({holey}, "m"); }),
             Contains("m: obstacle 0: 20001 holes exceed the limit of 20000"));
}

TEST_CASE("a polygon with nothing inside D is rejected naming it", "[geom]") {
  CHECK_THAT(error_of([&] { process_obstacles({rect(0.1, 0.1, 0.2, 0.2), rect(1.5, 0.1, 2, 0.2)}, "m"); }),
             Contains("m: obstacle 1: nothing of it lies inside D"));
  // touching D along its border from outside leaves zero area inside
  CHECK_THAT(error_of([&] { process_obstacles({rect(-0.5, 0.2, 0, 0.4)}, "m"); }),
             Contains("m: obstacle 0: nothing of it lies inside D"));
}

TEST_CASE("obstacles covering D are rejected: no free space", "[geom]") {
  CHECK_THAT(error_of([&] { process_obstacles({rect(-1, -1, 2, 2)}, "m"); }),
             Contains("m: the obstacles cover all of D"));
  CHECK_THAT(error_of([&] { process_obstacles({rect(0, 0, 0.5, 1), rect(0.5, 0, 1, 1)}, "m"); }),
             Contains("no free space"));
}

TEST_CASE("make_map rejects free space without room at the sampler's clearance", "[geom]") {
  // two slabs leave a corridor 0.01 wide (< 2 * 0.0075)
  std::vector<Polygon> narrow = {rect(0, 0, 0.495, 1), rect(0.505, 0, 1, 1)};
  CHECK_THAT(error_of([&] { make_map(narrow, "generator maze seed 3"); }),
             Contains("generator maze seed 3: the free space has no room at clearance 0.0075"));
  // a corridor 0.05 wide is fine
  std::vector<Polygon> wide = {rect(0, 0, 0.475, 1), rect(0.525, 0, 1, 1)};
  const Map map = make_map(wide, "generator maze seed 3", R"({"a": 1})");
  CHECK(map.geometry.obstacles.size() == 2);
  CHECK(map.meta_json == R"({"a": 1})");
  // a thin free border band next to the border of D is not room either
  std::vector<Polygon> band = {rect(0.01, 0.01, 0.99, 0.99)};
  CHECK_THAT(error_of([&] { make_map(band, "band.json"); }), Contains("band.json: the free space"));
}

TEST_CASE("the clearance check's fast path and its GEOS path agree", "[geom]") {
  // without free triangles the check has no candidate points and asks GEOS
  const std::vector<std::vector<Polygon>> maps = {
      {},
      {rect(0, 0, 0.495, 1), rect(0.505, 0, 1, 1)},
      {rect(0, 0, 0.475, 1), rect(0.525, 0, 1, 1)},
      {rect(0.01, 0.01, 0.99, 0.99)},
      {rect(0.2, 0.2, 0.4, 0.4), rect(0.6, 0.6, 0.8, 0.8)},
      {rect(0.0, 0.0, 1.0, 0.49), rect(0.0, 0.51, 1.0, 1.0)},
  };
  for (std::size_t m = 0; m < maps.size(); ++m) {
    INFO("map " << m);
    ProcessedGeometry g = process_obstacles(maps[m], "m");
    const bool fast = free_space_has_clearance(g, kDefaultSamplerClearance);
    g.free_triangles.clear();
    CHECK(free_space_has_clearance(g, kDefaultSamplerClearance) == fast);
  }
}

TEST_CASE("make_map passes errors of processing through, naming the source", "[geom]") {
  std::vector<Polygon> raw = {rect(0.1, 0.1, 0.2, 0.2)};
  raw[0].outer[3].y = std::nan("");
  CHECK_THAT(error_of([&] { make_map(raw, "city.json"); }),
             Contains("city.json: obstacle 0, ring 0, vertex 3: y = nan is not finite"));
}

// The inputs of tests/fuzz/regressions/: overlapping obstacles clipped by D,
// whose exact union, rounded to float32, had a hole touching its shell at two
// points, a hole touching another hole at two points, or two holes sharing
// edges. The output must be valid input and a fixed point of processing.
TEST_CASE("fuzzer regressions: rounding the union never leaves an invalid polygon", "[geom]") {
  const std::vector<std::vector<Polygon>> inputs = {
      // reload_hole_disconnects_interior.json
      {{{{0.1, 0.1}, {1.45, 0.0}, {1.45, 0.45}, {0.1, 0.45}}, {{{0.2, 0.2}, {0.1, 0.3}, {1.3, 0.3}, {0.3, 0.2}}}},
       {{{0.6, 0.6}, {0.7, 0.5}, {0.7, 0.7}, {0.6, 0.7}}, {}},
       {{{0.2, 0.6}, {0.8, 0.6}, {0.8, 0.7}, {0.7, 0.7}}, {}},
       {{{0.9, -0.2}, {1.3, 0.2}, {0.15, 0.3}}, {}}},
      // reload_hole_touches_shell_twice.json
      {{{{0.1, 0.1}, {1.45, 0.1}, {0.45, 5.45}, {0.1, 0.45}}, {{{0.1, 0.1}, {0.2, 0.3}, {0.3, 0.3}, {1.3, 0.2}}}},
       {{{0.9, -0.2}, {0.3, 0.3}, {0.85, 0.03}}, {}}},
      // reload_self_intersection.json
      {{{{0.1, 0.1}, {1.45, 0.0}, {0.45, 0.45}, {0.1, 0.45}}, {{{0.2, 0.2}, {0.2, 0.3}, {0.3, 0.3}, {0.3, 0.2}}}},
       {{{0.6, 0.6}, {0.7, 0.5}, {0.7, 0.7}, {0.6, 0.7}}, {}},
       {{{0.2, 0.6}, {0.8, 0.6}, {0.8, 0.7}, {0.7, 0.7}}, {}},
       {{{0.9, -0.2}, {0.3, 0.2}, {0.15, 0.3}}, {}}},
  };
  for (std::size_t i = 0; i < inputs.size(); ++i) {
    CAPTURE(i);
    const ProcessedGeometry g = processed(inputs[i]);  // tiles D; valid input; a fixed point
    CHECK_NOTHROW(validate_obstacles(g.obstacles, "output"));
  }
}
