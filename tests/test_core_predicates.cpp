// The shared predicates of core/predicates.h (the blocked test of DESIGN
// section 2) against GEOS, an independent method, and on exact cases where a
// segment grazes a triangle.
#include <catch2/catch.hpp>

#include <cstdint>
#include <vector>

#include "core/predicates.h"
#include "geom/geos_util.h"

namespace {

using namespace hexnav;

class Rng {
 public:
  explicit Rng(uint64_t seed) : m_state(seed) {}
  // uniform in [0, 1)
  double uniform() {
    m_state = m_state * 6364136223846793005ull + 1442695040888963407ull;
    return double(m_state >> 11) * 0x1.0p-53;
  }
  float in(float lo, float hi) { return lo + float(uniform()) * (hi - lo); }

 private:
  uint64_t m_state;
};

geos::Geometry line_string(const geos::Context& ctx, Vec2 p, Vec2 q) {
  const double xy[4] = {p.x, p.y, q.x, q.y};
  GEOSCoordSequence* seq = GEOSCoordSeq_copyFromBuffer_r(ctx.get(), xy, 2, 0, 0);
  REQUIRE(seq != nullptr);
  return geos::checked(ctx, GEOSGeom_createLineString_r(ctx.get(), seq), "line string");
}

geos::Geometry triangle_polygon(const geos::Context& ctx, Vec2 a, Vec2 b, Vec2 c) {
  Polygon p;
  p.outer = {to_double(a), to_double(b), to_double(c)};
  return geos::make_polygon(ctx, p);
}

}  // namespace

TEST_CASE("segment_meets_triangle agrees with GEOS on 100k random segments and triangles", "[core]") {
  geos::Context ctx;
  Rng rng(20240611);
  int compared = 0, skipped = 0, met = 0;
  for (int i = 0; i < 100000; ++i) {
    // triangles of mixed size and either orientation, segments of a
    // comparable length near them, so that both outcomes are common
    const Vec2 centre{rng.in(0, 1), rng.in(0, 1)};
    const float size = rng.in(0.01f, 0.3f);
    const Vec2 a{centre.x + rng.in(-size, size), centre.y + rng.in(-size, size)};
    const Vec2 b{centre.x + rng.in(-size, size), centre.y + rng.in(-size, size)};
    const Vec2 c{centre.x + rng.in(-size, size), centre.y + rng.in(-size, size)};
    if (orient2d(a, b, c) == 0) continue;  // GEOS has no degenerate polygons
    const float reach = 0.8f * size;
    const Vec2 p{centre.x + rng.in(-reach, reach), centre.y + rng.in(-reach, reach)};
    const Vec2 q{p.x + rng.in(-2 * reach, 2 * reach), p.y + rng.in(-2 * reach, 2 * reach)};
    if (p == q) continue;  // degenerate segments are tested exactly below

    geos::Geometry segment = line_string(ctx, p, q);
    geos::Geometry triangle = triangle_polygon(ctx, a, b, c);
    const char intersects = GEOSIntersects_r(ctx.get(), segment.get(), triangle.get());
    REQUIRE(intersects != 2);
    // Near-touching cases are left to the exact tests below: GEOS and the
    // predicate may round them differently. Skipped: apart by less than 1e-6,
    // or meeting in a piece shorter than 1e-6 (grazing a corner).
    if (!intersects) {
      double distance = 0;
      REQUIRE(GEOSDistance_r(ctx.get(), segment.get(), triangle.get(), &distance) == 1);
      if (distance < 1e-6) {
        ++skipped;
        continue;
      }
    } else {
      geos::Geometry common =
          geos::checked(ctx, GEOSIntersection_r(ctx.get(), segment.get(), triangle.get()), "intersection");
      double length = 0;
      REQUIRE(GEOSLength_r(ctx.get(), common.get(), &length) == 1);
      if (length < 1e-6) {
        ++skipped;
        continue;
      }
    }
    ++compared;
    met += intersects;
    INFO("segment (" << p.x << ", " << p.y << ") - (" << q.x << ", " << q.y << "), triangle ("
                     << a.x << ", " << a.y << ") (" << b.x << ", " << b.y << ") (" << c.x << ", "
                     << c.y << ")");
    REQUIRE(segment_meets_triangle(p, q, a, b, c) == bool(intersects));
  }
  // both outcomes well represented, few cases skipped
  CHECK(compared > 95000);
  CHECK(met > 20000);
  CHECK(compared - met > 20000);
  CHECK(skipped < 500);
}

TEST_CASE("segment_meets_triangle agrees with GEOS on a coarse grid, touching cases included", "[core]") {
  // Coordinates on a 1/16 grid: touching, collinear and degenerate cases are
  // frequent, and both methods decide them exactly, so none is skipped.
  geos::Context ctx;
  Rng rng(7);
  auto grid = [&]() { return float(int(rng.uniform() * 17)) / 16.0f; };
  int compared = 0, met = 0;
  for (int i = 0; i < 20000; ++i) {
    const Vec2 a{grid(), grid()}, b{grid(), grid()}, c{grid(), grid()};
    if (orient2d(a, b, c) == 0) continue;
    const Vec2 p{grid(), grid()};
    const Vec2 q = rng.uniform() < 0.1 ? p : Vec2{grid(), grid()};
    geos::Geometry triangle = triangle_polygon(ctx, a, b, c);
    char intersects;
    if (p == q) {
      const double xy[2] = {p.x, p.y};
      GEOSCoordSequence* seq = GEOSCoordSeq_copyFromBuffer_r(ctx.get(), xy, 1, 0, 0);
      geos::Geometry point = geos::checked(ctx, GEOSGeom_createPoint_r(ctx.get(), seq), "point");
      intersects = GEOSIntersects_r(ctx.get(), point.get(), triangle.get());
    } else {
      geos::Geometry segment = line_string(ctx, p, q);
      intersects = GEOSIntersects_r(ctx.get(), segment.get(), triangle.get());
    }
    REQUIRE(intersects != 2);
    ++compared;
    met += intersects;
    INFO("segment (" << p.x << ", " << p.y << ") - (" << q.x << ", " << q.y << "), triangle ("
                     << a.x << ", " << a.y << ") (" << b.x << ", " << b.y << ") (" << c.x << ", "
                     << c.y << ")");
    REQUIRE(segment_meets_triangle(p, q, a, b, c) == bool(intersects));
  }
  CHECK(compared > 15000);
  CHECK(met > 3000);
  CHECK(compared - met > 3000);
}

TEST_CASE("a segment touching a triangle's vertex meets it", "[core]") {
  const Vec2 a{0.25f, 0.25f}, b{0.75f, 0.25f}, c{0.5f, 0.75f};
  CHECK(segment_meets_triangle({0.5f, 1.0f}, c, a, b, c));        // ends on the vertex
  CHECK(segment_meets_triangle({0.0f, 0.25f}, {0.5f, 0.0f}, a, b, c) == false);
  CHECK(segment_meets_triangle({0.0f, 0.5f}, {0.5f, 0.0f}, a, b, c));           // grazes a
  CHECK(segment_meets_triangle({0.0f, 0.4f}, {0.4f, 0.0f}, a, b, c) == false);  // passes by
  CHECK(segment_meets_triangle({0.0f, 0.0f}, {0.5f, 0.5f}, a, b, c));           // through a
  CHECK(segment_meets_triangle({0.25f, 0.0f}, {0.25f, 1.0f}, a, b, c));         // grazes a
  CHECK(segment_meets_triangle({0.0f, 0.75f}, {1.0f, 0.75f}, a, b, c));         // grazes c
  CHECK(segment_meets_triangle({0.0f, 0.75f}, {0.25f, 0.75f}, a, b, c) == false);
}

TEST_CASE("a segment running along a triangle's edge meets it", "[core]") {
  const Vec2 a{0.25f, 0.25f}, b{0.75f, 0.25f}, c{0.5f, 0.75f};
  CHECK(segment_meets_triangle({0.25f, 0.25f}, {0.75f, 0.25f}, a, b, c));   // the edge itself
  CHECK(segment_meets_triangle({0.375f, 0.25f}, {0.5f, 0.25f}, a, b, c));   // inside the edge
  CHECK(segment_meets_triangle({0.0f, 0.25f}, {0.375f, 0.25f}, a, b, c));   // collinear overlap
  CHECK(segment_meets_triangle({0.0f, 0.25f}, {1.0f, 0.25f}, a, b, c));     // covers the edge
  CHECK(segment_meets_triangle({0.0f, 0.25f}, {0.25f, 0.25f}, a, b, c));    // collinear, ends at a
  CHECK(segment_meets_triangle({0.0f, 0.25f}, {0.125f, 0.25f}, a, b, c) == false);  // collinear, short of a
  CHECK(segment_meets_triangle({0.875f, 0.25f}, {1.0f, 0.25f}, a, b, c) == false);  // beyond b
  CHECK(segment_meets_triangle({0.0f, 0.2f}, {1.0f, 0.2f}, a, b, c) == false);      // parallel below
}

TEST_CASE("a segment ending on a triangle's boundary meets it", "[core]") {
  const Vec2 a{0.25f, 0.25f}, b{0.75f, 0.25f}, c{0.5f, 0.75f};
  CHECK(segment_meets_triangle({0.5f, 0.0f}, {0.5f, 0.25f}, a, b, c));      // on edge ab
  CHECK(segment_meets_triangle({1.0f, 1.0f}, {0.625f, 0.5f}, a, b, c));     // on edge bc
  CHECK(segment_meets_triangle({0.5f, 0.0f}, {0.5f, 0.24f}, a, b, c) == false);
  CHECK(segment_meets_triangle({0.45f, 0.4f}, {0.55f, 0.4f}, a, b, c));     // inside, no edge crossed
  // either orientation of the triangle
  CHECK(segment_meets_triangle({0.5f, 0.0f}, {0.5f, 0.25f}, a, c, b));
  CHECK(segment_meets_triangle({0.45f, 0.4f}, {0.55f, 0.4f}, b, a, c));
}

TEST_CASE("a degenerate segment (p == q) meets a triangle iff the point lies in it", "[core]") {
  const Vec2 a{0.25f, 0.25f}, b{0.75f, 0.25f}, c{0.5f, 0.75f};
  CHECK(segment_meets_triangle({0.5f, 0.5f}, {0.5f, 0.5f}, a, b, c));      // inside
  CHECK(segment_meets_triangle({0.5f, 0.25f}, {0.5f, 0.25f}, a, b, c));    // on an edge
  CHECK(segment_meets_triangle(a, a, a, b, c));                            // on a vertex
  CHECK(segment_meets_triangle({0.5f, 0.2f}, {0.5f, 0.2f}, a, b, c) == false);
  CHECK(segments_intersect({0.5f, 0.25f}, {0.5f, 0.25f}, a, b));
  CHECK(segments_intersect({0.5f, 0.3f}, {0.5f, 0.3f}, a, b) == false);
  CHECK(segments_intersect({0.5f, 0.25f}, {0.5f, 0.25f}, {0.5f, 0.25f}, {0.5f, 0.25f}));
}

TEST_CASE("a degenerate triangle meets only segments that touch its edges", "[core]") {
  const Vec2 a{0.25f, 0.25f}, b{0.5f, 0.5f}, c{0.75f, 0.75f};  // collinear
  CHECK(point_in_triangle({0.375f, 0.375f}, a, b, c));
  CHECK(point_in_triangle({0.375f, 0.4f}, a, b, c) == false);
  CHECK(segment_meets_triangle({0.0f, 1.0f}, {1.0f, 0.0f}, a, b, c));
  CHECK(segment_meets_triangle({0.0f, 0.1f}, {1.0f, 0.1f}, a, b, c) == false);
}

TEST_CASE("segments crossing each other properly and collinearly intersect", "[core]") {
  CHECK(segments_intersect({0, 0}, {1, 1}, {0, 1}, {1, 0}));
  CHECK(segments_intersect({0, 0}, {0.5f, 0.5f}, {0.25f, 0.25f}, {1, 1}));       // collinear overlap
  CHECK(segments_intersect({0, 0}, {0.25f, 0.25f}, {0.25f, 0.25f}, {1, 1}));     // share an endpoint
  CHECK(segments_intersect({0, 0}, {0.25f, 0.25f}, {0.5f, 0.5f}, {1, 1}) == false);  // collinear gap
  CHECK(segments_intersect({0, 0}, {1, 0}, {0.5f, 0}, {0.5f, 1}));               // T
  CHECK(segments_intersect({0, 0}, {1, 0}, {0.5f, 0.125f}, {0.5f, 1}) == false);
}

TEST_CASE("segments touching the border of D stay inside it, leaving it does not", "[core]") {
  CHECK(segment_inside_domain({0.0f, 0.5f}, {0.5f, 0.5f}));   // starts on x = 0
  CHECK(segment_inside_domain({0.5f, 0.5f}, {1.0f, 1.0f}));   // ends on a corner
  CHECK(segment_inside_domain({0.0f, 0.0f}, {0.0f, 1.0f}));   // runs along the border
  CHECK(segment_inside_domain({1.0f, 0.25f}, {1.0f, 0.75f}));
  CHECK(segment_inside_domain({0.5f, 0.5f}, {0.5f, 0.5f}));   // degenerate, inside
  CHECK(segment_inside_domain({0.0f, 0.0f}, {0.0f, 0.0f}));   // degenerate, on a corner
  CHECK(segment_inside_domain({0.5f, 0.5f}, {-1e-7f, 0.5f}) == false);
  CHECK(segment_inside_domain({0.5f, 0.5f}, {0.5f, 1.0000001f}) == false);
  CHECK(segment_inside_domain({-0.1f, -0.1f}, {-0.1f, -0.1f}) == false);
  CHECK(segment_inside_domain({2.0f, 0.5f}, {0.5f, 0.5f}) == false);
}

TEST_CASE("segment_meets_triangle's shortcuts give the plain composition's answer", "[core]") {
  // The plain composition: p in the triangle, or the segment meets an edge.
  // On a 1/16 grid (touching, collinear and degenerate cases, degenerate
  // triangles and points included) and on random floats.
  auto plain = [](Vec2 p, Vec2 q, Vec2 a, Vec2 b, Vec2 c) {
    return point_in_triangle(p, a, b, c) || segments_intersect(p, q, a, b) || segments_intersect(p, q, b, c) ||
           segments_intersect(p, q, c, a);
  };
  Rng rng(11);
  auto grid = [&]() { return float(int(rng.uniform() * 17)) / 16.0f; };
  int met = 0, total = 0;
  for (int i = 0; i < 400000; ++i, ++total) {
    const bool on_grid = i % 2 == 0;
    auto coord = [&]() { return on_grid ? grid() : rng.in(0, 1); };
    const Vec2 a{coord(), coord()}, b{coord(), coord()};
    const Vec2 c = rng.uniform() < 0.05 ? a : Vec2{coord(), coord()};
    const Vec2 p{coord(), coord()};
    const Vec2 q = rng.uniform() < 0.05 ? p : Vec2{coord(), coord()};
    const bool expected = plain(p, q, a, b, c);
    met += expected;
    INFO("segment (" << p.x << ", " << p.y << ") - (" << q.x << ", " << q.y << "), triangle (" << a.x << ", "
                     << a.y << ") (" << b.x << ", " << b.y << ") (" << c.x << ", " << c.y << ")");
    REQUIRE(segment_meets_triangle(p, q, a, b, c) == expected);
  }
  CHECK(met > total / 10);
  CHECK(total - met > total / 10);
}
