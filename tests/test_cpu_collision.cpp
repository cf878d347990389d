// Collision queries of the CPU backend (runtime/cpu/embree_collider.h)
// against an independent GEOS check, the grid path of the CUDA backend
// (segment_blocked_grid) and exact hand-made cases.
#include <catch2/catch.hpp>
#include <geos_c.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <string>
#include <thread>
#include <time.h>
#include <vector>

#if defined(__SSE2__)
#include <xmmintrin.h>
#endif

#include "core/error.h"
#include "core/predicates.h"
#include "cpu/embree_collider.h"
#include "maps/map_view.h"
#include "geom/geos_util.h"
#include "maps/generators.h"
#include "maps/map.h"
#include "maps/prepared.h"

using namespace hexnav;

namespace {

Polygon box_polygon(double x0, double y0, double x1, double y1) {
  Polygon p;
  p.outer = {{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}};
  return p;
}

// A map with an axis-aligned square, two squares that share an edge (kept
// apart, DESIGN section 2), a triangle, a thin wall and a square with a hole.
// Dyadic coordinates: every vertex, and the points the exact cases below
// use, are exact in float32.
Map hand_made_map() {
  std::vector<Polygon> polygons;
  polygons.push_back(box_polygon(0.375, 0.375, 0.625, 0.625));    // 0: the square
  polygons.push_back(box_polygon(0.0625, 0.75, 0.1875, 0.875));   // 1: left of a shared edge
  polygons.push_back(box_polygon(0.1875, 0.75, 0.3125, 0.875));   // 2: right of it
  Polygon tri;
  tri.outer = {{0.75, 0.125}, {0.875, 0.125}, {0.8125, 0.25}};    // 3: a triangle
  polygons.push_back(tri);
  polygons.push_back(box_polygon(0.0625, 0.125, 0.25, 0.1328125));  // 4: a thin wall (1/128 thick)
  Polygon holed = box_polygon(0.6875, 0.6875, 0.9375, 0.9375);      // 5: square with a square hole
  holed.holes.push_back({{0.75, 0.75}, {0.75, 0.875}, {0.875, 0.875}, {0.875, 0.75}});
  polygons.push_back(holed);
  return make_map(polygons, "hand-made test map");
}

// An independent blocked test with GEOS: the segment leaves D, or it meets the
// union of the map's obstacle polygons (not its triangles). It answers
// "ambiguous" within 1e-6 of touching, where a decision may hinge on the
// rounding of the data (the collider is exact on float32 input; GEOS works
// on the same float32 coordinates in double).
class GeosOracle {
 public:
  enum Verdict { kFree, kBlocked, kAmbiguous };

  explicit GeosOracle(const Map& map) {
    GEOSContextHandle_t h = m_ctx.get();
    geos::Geometry parts = geos::make_multipolygon(m_ctx, map.geometry.obstacles);
    m_obstacles = geos::checked(m_ctx, GEOSUnaryUnion_r(h, parts.get()), "union of the obstacles");
    // Obstacles eroded by the tolerance: a segment that meets them is
    // blocked with room to spare. Their distance tells the free ones.
    m_eroded = geos::checked(m_ctx, GEOSBuffer_r(h, m_obstacles.get(), -kTolerance, 8), "erosion");
    m_domain = geos::make_box(m_ctx, 0, 0, 1, 1);
    m_domain_inner = geos::make_box(m_ctx, kTolerance, kTolerance, 1 - kTolerance, 1 - kTolerance);
    m_domain_outer = geos::make_box(m_ctx, -kTolerance, -kTolerance, 1 + kTolerance, 1 + kTolerance);
    m_p_obstacles = GEOSPrepare_r(h, m_obstacles.get());
    m_p_eroded = GEOSPrepare_r(h, m_eroded.get());
    m_p_domain = GEOSPrepare_r(h, m_domain.get());
    m_p_domain_inner = GEOSPrepare_r(h, m_domain_inner.get());
    m_p_domain_outer = GEOSPrepare_r(h, m_domain_outer.get());
    if (!m_p_obstacles || !m_p_eroded || !m_p_domain || !m_p_domain_inner || !m_p_domain_outer) {
      throw Error("GEOS: GEOSPrepare failed: " + m_ctx.last_error());
    }
  }
  ~GeosOracle() {
    GEOSContextHandle_t h = m_ctx.get();
    for (const GEOSPreparedGeometry* g :
         {m_p_obstacles, m_p_eroded, m_p_domain, m_p_domain_inner, m_p_domain_outer}) {
      if (g) GEOSPreparedGeom_destroy_r(h, g);
    }
  }
  GeosOracle(const GeosOracle&) = delete;
  GeosOracle& operator=(const GeosOracle&) = delete;

  // The exact GEOS answer on the float32 coordinates, ambiguity ignored.
  bool blocked_exact(Vec2 p, Vec2 q) const {
    geos::Geometry s = segment(p, q);
    return !(GEOSPreparedCovers_r(m_ctx.get(), m_p_domain, s.get()) == 1) ||
           GEOSPreparedIntersects_r(m_ctx.get(), m_p_obstacles, s.get()) == 1;
  }

  Verdict judge(Vec2 p, Vec2 q) const {
    GEOSContextHandle_t h = m_ctx.get();
    geos::Geometry s = segment(p, q);
    const bool leaves = GEOSPreparedCovers_r(h, m_p_domain_outer, s.get()) != 1;
    if (leaves) return kBlocked;
    if (GEOSPreparedIntersects_r(h, m_p_eroded, s.get()) == 1) return kBlocked;
    const bool inside = GEOSPreparedCovers_r(h, m_p_domain_inner, s.get()) == 1;
    if (!inside) return kAmbiguous;
    double distance = 0;
    if (GEOSPreparedDistance_r(h, m_p_obstacles, s.get(), &distance) != 1) {
      throw Error("GEOS: GEOSPreparedDistance failed: " + m_ctx.last_error());
    }
    return distance >= kTolerance ? kFree : kAmbiguous;
  }

 private:
  static constexpr double kTolerance = 1e-6;

  // A LineString, or a Point for p == q (a LineString of two equal points is
  // not valid).
  geos::Geometry segment(Vec2 p, Vec2 q) const {
    GEOSContextHandle_t h = m_ctx.get();
    if (p == q) return geos::checked(m_ctx, GEOSGeom_createPointFromXY_r(h, p.x, p.y), "point");
    const double xy[4] = {double(p.x), double(p.y), double(q.x), double(q.y)};
    GEOSCoordSequence* seq = GEOSCoordSeq_copyFromBuffer_r(h, xy, 2, 0, 0);
    return geos::checked(m_ctx, GEOSGeom_createLineString_r(h, seq), "segment");
  }

  geos::Context m_ctx;
  geos::Geometry m_obstacles, m_eroded, m_domain, m_domain_inner, m_domain_outer;
  const GEOSPreparedGeometry* m_p_obstacles = nullptr;
  const GEOSPreparedGeometry* m_p_eroded = nullptr;
  const GEOSPreparedGeometry* m_p_domain = nullptr;
  const GEOSPreparedGeometry* m_p_domain_inner = nullptr;
  const GEOSPreparedGeometry* m_p_domain_outer = nullptr;
};

struct Segments {
  std::vector<Vec2> p, q;
};

// n random segments: starts uniform in [-0.02, 1.02]^2 (some leave D),
// directions uniform, lengths uniform in [0, 0.045] (a step is at most
// alpha sqrt(2) = 0.042), one in ten up to 0.3 (several grid cells).
Segments random_segments(uint64_t seed, int64_t n) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  Segments s;
  s.p.resize(std::size_t(n));
  s.q.resize(std::size_t(n));
  for (int64_t i = 0; i < n; ++i) {
    const double x = -0.02 + 1.04 * u(rng), y = -0.02 + 1.04 * u(rng);
    const double angle = 6.283185307179586 * u(rng);
    const double length = (i % 10 == 9 ? 0.3 : 0.045) * u(rng);
    s.p[std::size_t(i)] = {float(x), float(y)};
    s.q[std::size_t(i)] = {float(x + length * std::cos(angle)), float(y + length * std::sin(angle))};
  }
  return s;
}

// CPU time of the calling thread, in seconds.
double thread_seconds() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return double(t.tv_sec) + 1e-9 * double(t.tv_nsec);
}

struct SweepCounts {
  int64_t blocked = 0, free = 0, ambiguous = 0;
};

// Every segment: Embree and the grid path agree exactly; away from touching,
// both agree with GEOS.
SweepCounts check_against_geos_and_grid(const Map& map, const PreparedMap& prepared, const Segments& s,
                                        const std::string& label) {
  const MapView view = view_of(prepared);
  const EmbreeCollider collider(prepared, label);
  const GeosOracle oracle(map);
  const int64_t n = int64_t(s.p.size());
  std::vector<uint8_t> embree(static_cast<std::size_t>(n));
  collider.blocked_batch(s.p.data(), s.q.data(), embree.data(), n);
  SweepCounts counts;
  int64_t grid_mismatches = 0, geos_mismatches = 0;
  for (int64_t i = 0; i < n; ++i) {
    const Vec2 p = s.p[std::size_t(i)], q = s.q[std::size_t(i)];
    const bool by_embree = embree[std::size_t(i)] != 0;
    const bool by_grid = segment_blocked_grid(view, p, q);
    if (by_embree != by_grid && grid_mismatches++ < 5) {
      INFO(label << ": segment " << i << " (" << p.x << ", " << p.y << ") -> (" << q.x << ", " << q.y
                 << "): embree " << by_embree << ", grid " << by_grid);
      CHECK(by_embree == by_grid);
    }
    const GeosOracle::Verdict verdict = oracle.judge(p, q);
    if (verdict == GeosOracle::kAmbiguous) {
      ++counts.ambiguous;
      continue;
    }
    const bool by_geos = verdict == GeosOracle::kBlocked;
    (by_geos ? counts.blocked : counts.free)++;
    if (by_embree != by_geos && geos_mismatches++ < 5) {
      INFO(label << ": segment " << i << " (" << p.x << ", " << p.y << ") -> (" << q.x << ", " << q.y
                 << "): embree " << by_embree << ", GEOS " << by_geos);
      CHECK(by_embree == by_geos);
    }
  }
  INFO(label << ": " << grid_mismatches << " grid and " << geos_mismatches << " GEOS disagreements");
  CHECK(grid_mismatches == 0);
  CHECK(geos_mismatches == 0);
  return counts;
}

// Segments that end exactly on an obstacle vertex, pass within float
// rounding of one, or run exactly along a triangle edge: where the padding of
// Embree's boxes matters. GEOS calls most of them ambiguous, so they are
// checked against the grid path (and edges must be blocked).
Segments contact_segments(const PreparedMap& prepared, uint64_t seed, int64_t n) {
  Segments s;
  if (prepared.triangles.empty()) return s;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::uniform_int_distribution<std::size_t> pick(0, prepared.triangles.size() - 1);
  for (int64_t i = 0; i < n; ++i) {
    const Triangle& t = prepared.triangles[pick(rng)];
    const Vec2 corners[3] = {t.a, t.b, t.c};
    const Vec2 v = corners[i % 3];
    const double angle = 6.283185307179586 * u(rng), length = 0.045 * u(rng);
    const Vec2 d{float(length * std::cos(angle)), float(length * std::sin(angle))};
    switch ((i / 3) % 3) {
      case 0:  // ends on the vertex
        s.p.push_back(v + d);
        s.q.push_back(v);
        break;
      case 1:  // passes the vertex (up to rounding of v - d and v + d)
        s.p.push_back(v - d);
        s.q.push_back(v + d);
        break;
      default:  // an edge of the triangle, exactly
        s.p.push_back(v);
        s.q.push_back(corners[(i + 1) % 3]);
        break;
    }
  }
  return s;
}

// Embree and the grid path agree on every segment; triangle edges inside D
// are blocked.
void check_contacts(const PreparedMap& prepared, const Segments& s, const std::string& label) {
  const MapView view = view_of(prepared);
  const EmbreeCollider collider(prepared, label);
  int64_t mismatches = 0, free_edges = 0;
  for (std::size_t i = 0; i < s.p.size(); ++i) {
    const Vec2 p = s.p[i], q = s.q[i];
    const bool by_embree = collider.blocked(p, q), by_grid = segment_blocked_grid(view, p, q);
    if (by_embree != by_grid && mismatches++ < 5) {
      INFO(label << ": contact segment " << i << " (" << p.x << ", " << p.y << ") -> (" << q.x << ", " << q.y
                 << "): embree " << by_embree << ", grid " << by_grid);
      CHECK(by_embree == by_grid);
    }
    if ((i / 3) % 3 == 2 && !by_embree) ++free_edges;
  }
  INFO(label);
  CHECK(mismatches == 0);
  CHECK(free_edges == 0);
}

}  // namespace

TEST_CASE("blocked segments agree with GEOS and the grid path on a hand-made map", "[cpu][collision]") {
  const Map map = hand_made_map();
  const Segments s = random_segments(7, 200000);
  const SweepCounts c = check_against_geos_and_grid(map, prepare_map(map), s, "hand-made map");
  // the sweep is not vacuous, and the tolerance band is thin
  CHECK(c.blocked > 20000);
  CHECK(c.free > 20000);
  CHECK(c.ambiguous < 200);
}

TEST_CASE("exact contacts are decided as closed sets", "[cpu][collision]") {
  const Map map = hand_made_map();
  const PreparedMap prepared = prepare_map(map);
  const MapView view = view_of(prepared);
  const EmbreeCollider collider(prepared, "hand-made test map");
  const GeosOracle oracle(map);
  const float tiny = 1.0f / (1 << 22);  // 2.4e-7, several ulps at these coordinates
  const float nan = std::numeric_limits<float>::quiet_NaN();

  struct Case {
    const char* what;
    Vec2 p, q;
    bool blocked;
  };
  const Case cases[] = {
      // the square [0.375, 0.625]^2
      {"ends on a vertex", {0.25f, 0.25f}, {0.375f, 0.375f}, true},
      {"grazes a vertex", {0.25f, 0.5f}, {0.5f, 0.25f}, true},
      {"passes a vertex at a few ulps", {0.25f, 0.5f - tiny}, {0.5f - tiny, 0.25f}, false},
      {"runs along an edge", {0.375f, 0.25f}, {0.375f, 0.75f}, true},
      {"overlaps an edge collinearly", {0.375f, 0.25f}, {0.375f, 0.5f}, true},
      {"touches an edge's end collinearly", {0.375f, 0.625f}, {0.375f, 0.75f}, true},
      {"is collinear with an edge but apart", {0.375f, 0.6875f}, {0.375f, 0.75f}, false},
      {"runs parallel to an edge at a few ulps", {0.375f - tiny, 0.25f}, {0.375f - tiny, 0.75f}, false},
      {"ends on an edge", {0.25f, 0.5f}, {0.375f, 0.5f}, true},
      {"ends a few ulps before an edge", {0.25f, 0.5f}, {0.375f - tiny, 0.5f}, false},
      {"starts on an edge and leaves", {0.625f, 0.5f}, {0.6875f, 0.5f}, true},
      {"lies inside, touching no edge", {0.45f, 0.4f}, {0.5f, 0.41f}, true},
      {"runs along the inner diagonal", {0.4375f, 0.4375f}, {0.5625f, 0.5625f}, true},
      // two squares sharing the edge x = 0.1875, y in [0.75, 0.875]
      {"runs along a shared edge", {0.1875f, 0.7f}, {0.1875f, 0.8f}, true},
      {"crosses a shared edge", {0.125f, 0.8f}, {0.25f, 0.8f}, true},
      // the triangle (0.75, 0.125), (0.875, 0.125), (0.8125, 0.25)
      {"touches the apex from above", {0.8125f, 0.3f}, {0.8125f, 0.25f}, true},
      {"passes just above the apex", {0.75f, 0.25f + tiny}, {0.875f, 0.25f + tiny}, false},
      {"runs along the base", {0.7f, 0.125f}, {0.9f, 0.125f}, true},
      // the thin wall [0.0625, 0.25] x [0.125, 0.1328125]
      {"crosses a thin wall", {0.125f, 0.1f}, {0.125f, 0.15f}, true},
      {"passes the end of a thin wall", {0.25f + tiny, 0.1f}, {0.25f + tiny, 0.15f}, false},
      // the square [0.6875, 0.9375]^2 with the hole [0.75, 0.875]^2
      {"lies inside a hole", {0.78f, 0.78f}, {0.84f, 0.84f}, false},
      {"touches a hole's border from inside", {0.8f, 0.8f}, {0.75f, 0.8f}, true},
      // the border of D
      {"runs along the border of D", {0.0f, 0.0f}, {0.0f, 0.5f}, false},
      {"ends on the border of D", {0.03f, 0.5f}, {0.0f, 0.5f}, false},
      {"ends in a corner of D", {0.97f, 0.97f}, {1.0f, 1.0f}, false},
      {"leaves D by an ulp", {0.03f, 0.5f}, {-std::numeric_limits<float>::denorm_min(), 0.5f}, true},
      {"leaves D at the top", {0.5f, 0.99f}, {0.5f, 1.0f + 1e-7f}, true},
      {"starts outside D", {1.01f, 0.5f}, {0.99f, 0.5f}, true},
      // zero length
      {"is a point in free space", {0.3f, 0.3f}, {0.3f, 0.3f}, false},
      {"is a point inside a triangle", {0.5f, 0.45f}, {0.5f, 0.45f}, true},
      {"is a point on an edge", {0.375f, 0.5f}, {0.375f, 0.5f}, true},
      {"is a point on a vertex", {0.625f, 0.625f}, {0.625f, 0.625f}, true},
      {"is a point a few ulps off an edge", {0.375f - tiny, 0.5f}, {0.375f - tiny, 0.5f}, false},
      {"is a point on the border of D", {1.0f, 0.5f}, {1.0f, 0.5f}, false},
      {"is a point in a corner of D", {0.0f, 0.0f}, {0.0f, 0.0f}, false},
      {"is a point outside D", {-0.01f, 0.5f}, {-0.01f, 0.5f}, true},
  };
  for (const Case& c : cases) {
    INFO("the segment (" << c.p.x << ", " << c.p.y << ") -> (" << c.q.x << ", " << c.q.y << ") " << c.what);
    CHECK(collider.blocked(c.p, c.q) == c.blocked);
    CHECK(collider.blocked(c.q, c.p) == c.blocked);
    CHECK(segment_blocked_grid(view, c.p, c.q) == c.blocked);
    CHECK(oracle.blocked_exact(c.p, c.q) == c.blocked);
  }

  SECTION("a NaN endpoint is blocked") {
    CHECK(collider.blocked({nan, 0.5f}, {0.5f, 0.5f}));
    CHECK(collider.blocked({0.5f, 0.5f}, {0.5f, nan}));
    CHECK(collider.blocked({nan, nan}, {nan, nan}));
  }
}

TEST_CASE("colliders over bare triangle lists: empty, degenerate, far out", "[cpu][collision]") {
  SECTION("no obstacles: only leaving D blocks") {
    const EmbreeCollider empty(std::vector<Triangle>{});
    CHECK(empty.num_triangles() == 0);
    CHECK_FALSE(empty.blocked({0.1f, 0.1f}, {0.9f, 0.9f}));
    CHECK_FALSE(empty.blocked({0.5f, 0.5f}, {0.5f, 0.5f}));
    CHECK(empty.blocked({0.5f, 0.5f}, {1.5f, 0.5f}));
  }
  SECTION("a degenerate triangle blocks along its edges only") {
    const EmbreeCollider c(std::vector<Triangle>{{{0.25f, 0.5f}, {0.5f, 0.5f}, {0.75f, 0.5f}}});
    CHECK(c.blocked({0.4f, 0.4f}, {0.4f, 0.6f}));
    CHECK(c.blocked({0.5f, 0.5f}, {0.5f, 0.5f}));
    CHECK(c.blocked({0.75f, 0.5f}, {0.8f, 0.5f}));
    CHECK_FALSE(c.blocked({0.8f, 0.4f}, {0.8f, 0.6f}));
    CHECK_FALSE(c.blocked({0.5f, 0.5f + 1e-7f}, {0.5f, 0.5f + 1e-7f}));
  }
  SECTION("triangles beyond D, within the coordinate limit, are accepted") {
    const EmbreeCollider c(std::vector<Triangle>{{{-999.0f, -999.0f}, {999.0f, -999.0f}, {0.0f, 0.25f}}});
    CHECK(c.blocked({0.0f, 0.25f}, {0.0f, 0.25f}));
    CHECK(c.blocked({0.1f, 0.0f}, {0.1f, 0.05f}));
    CHECK_FALSE(c.blocked({0.0f, 0.26f}, {0.5f, 0.9f}));
  }
  SECTION("a collider moves") {
    EmbreeCollider a(std::vector<Triangle>{{{0.25f, 0.25f}, {0.75f, 0.25f}, {0.5f, 0.75f}}});
    EmbreeCollider b(std::move(a));
    CHECK(b.blocked({0.5f, 0.4f}, {0.5f, 0.4f}));
    EmbreeCollider c(std::vector<Triangle>{});
    c = std::move(b);
    CHECK(c.num_triangles() == 1);
    CHECK(c.blocked({0.1f, 0.3f}, {0.9f, 0.3f}));
  }
}

TEST_CASE("bad obstacle geometry is rejected with the triangle named", "[cpu][collision]") {
  const Triangle good{{0.25f, 0.25f}, {0.75f, 0.25f}, {0.5f, 0.75f}};
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  Triangle with_nan = good;
  with_nan.b.y = nan;
  CHECK_THROWS_WITH(EmbreeCollider(std::vector<Triangle>{good, with_nan}, "map 4"),
                    Catch::Contains("map 4: obstacle triangle 1, vertex b: y = nan is not finite"));
  Triangle with_inf = good;
  with_inf.c.x = -inf;
  CHECK_THROWS_WITH(EmbreeCollider(std::vector<Triangle>{with_inf}),
                    Catch::Contains("obstacle triangle 0, vertex c: x = -inf is not finite"));
  Triangle huge = good;
  huge.a.x = 1e30f;
  CHECK_THROWS_AS(EmbreeCollider(std::vector<Triangle>{good, good, huge}), Error);
  CHECK_THROWS_WITH(EmbreeCollider(std::vector<Triangle>{good, good, huge}),
                    Catch::Contains("obstacle triangle 2, vertex a: x = 1.00000002e+30 is beyond the "
                                    "coordinate limit [-1000, 1000]"));
  Triangle just_over = good;
  just_over.c.y = 1000.001f;
  CHECK_THROWS_WITH(EmbreeCollider(std::vector<Triangle>{just_over}),
                    Catch::Contains("vertex c: y = 1000.00098"));
}

TEST_CASE("blocked_batch is thread-safe and equals blocked", "[cpu][collision]") {
  const Map map = hand_made_map();
  const PreparedMap prepared = prepare_map(map);
  const EmbreeCollider collider(prepared);
  const Segments s = random_segments(11, 40000);
  const int64_t n = int64_t(s.p.size());
  std::vector<uint8_t> single(static_cast<std::size_t>(n));
  for (std::size_t i = 0; i < s.p.size(); ++i) single[i] = collider.blocked(s.p[i], s.q[i]);
  // sizes that find bugs: 0, 1, 255, 256, 257 and the rest, on four threads at once
  const int threads = 4;
  std::vector<std::vector<uint8_t>> out(threads, std::vector<uint8_t>(std::size_t(n), 2));
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) {
    pool.emplace_back([&, t] {
      int64_t at = 0;
      for (int64_t chunk : {int64_t(0), int64_t(1), int64_t(255), int64_t(256), int64_t(257), n}) {
        chunk = std::min(chunk, n - at);
        collider.blocked_batch(s.p.data() + at, s.q.data() + at, out[std::size_t(t)].data() + at, chunk);
        at += chunk;
      }
    });
  }
  for (std::thread& t : pool) t.join();
  for (int t = 0; t < threads; ++t) CHECK(out[std::size_t(t)] == single);
}

TEST_CASE("blocked segments agree with GEOS and the grid path on maps of all eight families",
          "[cpu][collision]") {
  // 1M random segments in all: 8 families x 5 seeds x 25k, at the complex budget.
  const Budget budget = parse_budget("complex");
  int64_t segments = 0;
  for (const std::string& family : generator_names()) {
    SweepCounts sum;
    for (uint64_t seed = 0; seed < 5; ++seed) {
      const std::string label = family + " seed " + std::to_string(seed);
      const Map map = generate_map(family, seed, budget);
      const PreparedMap prepared = prepare_map(map);
      const Segments s = random_segments(1000 + seed, 25000);
      const SweepCounts c = check_against_geos_and_grid(map, prepared, s, label);
      sum.blocked += c.blocked;
      sum.free += c.free;
      sum.ambiguous += c.ambiguous;
      segments += int64_t(s.p.size());
      check_contacts(prepared, contact_segments(prepared, 2000 + seed, 3000), label);
    }
    INFO(family << ": " << sum.blocked << " blocked, " << sum.free << " free, " << sum.ambiguous
                << " ambiguous");
    CHECK(sum.blocked > 1000);
    CHECK(sum.free > 1000);
    CHECK(sum.ambiguous < 125000 / 200);  // the tolerance band stays thin: < 0.5 %
  }
  CHECK(segments == 1000000);
}

#if defined(__SSE2__)
TEST_CASE("building and querying colliders leaves the thread's floating-point mode alone",
          "[cpu][collision]") {
  // Embree's manual suggests flush-to-zero and denormals-are-zero for speed;
  // either would change comparisons near 0 (a step to x = -1e-45 leaves D)
  // and so the episodes, against the CUDA backend, which keeps denormals.
  // Compare the control bits only (rounding, FTZ, DAZ, masks): the low six
  // bits are sticky exception flags that any denormal operation sets.
  constexpr unsigned kControlBits = ~0x3Fu;
  const unsigned before = _mm_getcsr() & kControlBits;
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0.0f, 0.999f);
  // 20k triangles: large enough for Embree to build on several threads
  std::vector<Triangle> triangles(20000);
  for (Triangle& t : triangles) {
    const Vec2 c{u(rng), u(rng)};
    t = {c, {c.x + 0.001f, c.y}, {c.x, c.y + 0.001f}};
  }
  const EmbreeCollider collider(triangles);
  CHECK(collider.blocked(triangles[5].a, triangles[5].a));
  CHECK(collider.blocked({-std::numeric_limits<float>::denorm_min(), 0.5f}, {0.5f, 0.5f}));
  CHECK((_mm_getcsr() & kControlBits) == before);
}
#endif

// Not run by default ("[.]"): hexnav_tests "[benchmark]" prints
// ns per blocked query, Embree against the grid path, on forest and ruins
// maps at the complex budget, for 1M steps of length alpha = 0.03 from
// random free starts.
TEST_CASE("collision queries: ns per query, Embree and the grid path", "[.][benchmark]") {
  const Budget budget = parse_budget("complex");
  const int64_t n = 1000000;
  for (const char* family : {"forest", "ruins"}) {
    for (uint64_t seed = 0; seed < 4; ++seed) {
      const Map map = generate_map(family, seed, budget);
      const PreparedMap prepared = prepare_map(map);
      const MapView view = view_of(prepared);
      const EmbreeCollider collider(prepared);
      std::mt19937_64 rng(seed);
      std::uniform_real_distribution<double> u(0.0, 1.0);
      std::vector<Vec2> p(static_cast<std::size_t>(n)), q(static_cast<std::size_t>(n));
      for (std::size_t i = 0; i < std::size_t(n); ++i) {
        do {
          p[i] = {float(u(rng)), float(u(rng))};
        } while (segment_blocked_grid(view, p[i], p[i]));
        const double angle = 6.283185307179586 * u(rng);
        q[i] = {float(p[i].x + 0.03 * std::cos(angle)), float(p[i].y + 0.03 * std::sin(angle))};
      }
      std::vector<uint8_t> by_embree(static_cast<std::size_t>(n)), by_grid(static_cast<std::size_t>(n));
      // Thread CPU time, best of 3: the development machines are shared.
      double embree_ns = 1e30, grid_ns = 1e30;
      for (int repeat = 0; repeat < 3; ++repeat) {
        const double t0 = thread_seconds();
        collider.blocked_batch(p.data(), q.data(), by_embree.data(), n);
        const double t1 = thread_seconds();
        for (std::size_t i = 0; i < std::size_t(n); ++i) by_grid[i] = segment_blocked_grid(view, p[i], q[i]);
        const double t2 = thread_seconds();
        embree_ns = std::min(embree_ns, (t1 - t0) * 1e9 / double(n));
        grid_ns = std::min(grid_ns, (t2 - t1) * 1e9 / double(n));
      }
      int64_t blocked = 0;
      for (uint8_t b : by_embree) blocked += b;
      std::printf(
          "{\"bench\": \"collision\", \"map\": \"%s %llu\", \"triangles\": %zu, \"queries\": %lld, "
          "\"blocked_fraction\": %.4f, \"embree_ns_per_query\": %.1f, \"grid_ns_per_query\": %.1f}\n",
          family, static_cast<unsigned long long>(seed), prepared.triangles.size(), static_cast<long long>(n),
          double(blocked) / double(n), embree_ns, grid_ns);
      CHECK(by_embree == by_grid);
    }
  }
}
