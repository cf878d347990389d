// Input validation (DESIGN sections 2 and 6): rule by rule, the first problem
// is reported with the obstacle, ring and vertex it concerns. GEOS explains
// what is wrong with a ring that crosses itself, as PostGIS and shapely do.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <string>
#include <vector>

#include "core/error.h"
#include "geom/exact_orientation.h"
#include "geom/geos_util.h"
#include "geom/process.h"

namespace hexnav {
namespace {

// The shortest decimal that reads back as v ("nan", "inf" and "-inf" too).
std::string format_number(double v) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  char buffer[32];
  for (int digits = 6; digits <= 17; ++digits) {
    std::snprintf(buffer, sizeof buffer, "%.*g", digits, v);
    if (std::strtod(buffer, nullptr) == v) break;
  }
  return buffer;
}

// A location that GEOS computed (a crossing), to 9 significant digits.
std::string point_text(double x, double y) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "(%.9g, %.9g)", x, y);
  return buffer;
}

std::string ring_prefix(const std::string& where, std::size_t obstacle, std::size_t ring) {
  return where + ": obstacle " + std::to_string(obstacle) + ", ring " + std::to_string(ring);
}

std::string vertex_prefix(const std::string& where, std::size_t obstacle, std::size_t ring,
                          std::size_t vertex) {
  return ring_prefix(where, obstacle, ring) + ", vertex " + std::to_string(vertex);
}

const Ring& ring_of(const Polygon& p, std::size_t r) { return r == 0 ? p.outer : p.holes[r - 1]; }

// The ring without a repeated closing vertex.
std::size_t open_size(const Ring& ring) {
  return ring.size() > 1 && ring.front() == ring.back() ? ring.size() - 1 : ring.size();
}

double distance_to_segment(Vec2d p, Vec2d a, Vec2d b) {
  const Vec2d ab = b - a, ap = p - a;
  const double l2 = norm2(ab);
  const double t = l2 > 0 ? std::clamp(dot(ap, ab) / l2, 0.0, 1.0) : 0.0;
  const Vec2d d = ap - ab * t;
  return std::sqrt(norm2(d));
}

// GEOS's reason in the words of our rules.
std::string rule_of_reason(const std::string& reason) {
  if (reason == "Self-intersection" || reason == "Ring Self-intersection")
    return "the polygon intersects itself (GEOS: " + reason + ")";
  if (reason == "Hole lies outside shell") return "the hole lies outside its shell (GEOS: " + reason + ")";
  if (reason == "Nested holes") return "the hole lies inside another hole (GEOS: " + reason + ")";
  if (reason == "Interior is disconnected")
    return "the holes cut the polygon into pieces (GEOS: " + reason + ")";
  return "the polygon is invalid (GEOS: " + reason + ")";
}

// Names the vertex at GEOS's problem location: the vertex there, or else the
// first vertex of the nearest edge.
std::string locate(const std::string& where, std::size_t i, const Polygon& p, Vec2d at) {
  std::size_t best_ring = 0, best_vertex = 0;
  double best = std::numeric_limits<double>::infinity();
  const std::size_t rings = 1 + p.holes.size();
  for (std::size_t r = 0; r < rings; ++r) {
    const Ring& ring = ring_of(p, r);
    for (std::size_t k = 0; k < open_size(ring); ++k) {
      const double d = std::sqrt(norm2(ring[k] - at));
      if (d < best) best = d, best_ring = r, best_vertex = k;
    }
  }
  if (best == 0) return vertex_prefix(where, i, best_ring, best_vertex);
  best = std::numeric_limits<double>::infinity();
  for (std::size_t r = 0; r < rings; ++r) {
    const Ring& ring = ring_of(p, r);
    const std::size_t n = open_size(ring);
    for (std::size_t k = 0; k < n; ++k) {
      const double d = distance_to_segment(at, ring[k], ring[(k + 1) % n]);
      if (d < best) best = d, best_ring = r, best_vertex = k;
    }
  }
  const std::size_t n = open_size(ring_of(p, best_ring));
  return vertex_prefix(where, i, best_ring, best_vertex) + " (the edge to vertex " +
         std::to_string((best_vertex + 1) % n) + ")";
}

// Invalid polygons of up to this many vertices are explained by GEOS (its
// words, its location); larger ones by the sweep, as GEOS can take O(n^2)
// to find the problem (check_polygon_by_sweep).
constexpr std::size_t kGeosExplainedVertices = 4096;

std::size_t vertex_count(const Polygon& p) {
  std::size_t n = p.outer.size();
  for (const Ring& h : p.holes) n += h.size();
  return n;
}

// The sweep's finding in the words of our rules (a fault other than none or undecided).
std::string explain(const std::string& where, std::size_t i, const Polygon& p, const PolygonCheck& c) {
  switch (c.fault) {
    case PolygonFault::crossing:
      return locate(where, i, p, c.at) + ": the polygon intersects itself (two edges cross) at " +
             point_text(c.at.x, c.at.y);
    case PolygonFault::self_touch:
      return locate(where, i, p, c.at) + ": the polygon intersects itself (a ring meets itself) at " +
             point_text(c.at.x, c.at.y);
    case PolygonFault::hole_outside:
      return ring_prefix(where, i, c.ring) + ": the hole lies outside its shell";
    case PolygonFault::nested_hole:
      return ring_prefix(where, i, c.ring) + ": the hole lies inside another hole";
    default:
      return where + ": obstacle " + std::to_string(i) + ": the polygon is invalid";
  }
}

void check_ring(const std::string& where, std::size_t i, std::size_t r, const Ring& ring) {
  const std::size_t n = open_size(ring);
  for (std::size_t k = 0; k < n; ++k) {
    const double coords[2] = {ring[k].x, ring[k].y};
    const char* names[2] = {"x", "y"};
    for (int c = 0; c < 2; ++c) {
      if (!std::isfinite(coords[c]))
        throw Error(vertex_prefix(where, i, r, k) + ": " + names[c] + " = " +
                    format_number(coords[c]) + " is not finite");
      if (std::fabs(coords[c]) > kCoordinateLimit)
        throw Error(vertex_prefix(where, i, r, k) + ": " + names[c] + " = " +
                    format_number(coords[c]) + " is beyond the coordinate limit [-" +
                    format_number(kCoordinateLimit) + ", " + format_number(kCoordinateLimit) + "]");
    }
  }
  std::vector<Vec2d> distinct(ring.begin(), ring.begin() + n);
  auto less = [](Vec2d a, Vec2d b) { return a.x < b.x || (a.x == b.x && a.y < b.y); };
  std::sort(distinct.begin(), distinct.end(), less);
  distinct.erase(std::unique(distinct.begin(), distinct.end()), distinct.end());
  if (distinct.size() < 3)
    throw Error(ring_prefix(where, i, r) + ": " + std::to_string(distinct.size()) +
                " distinct vertices; a ring needs at least 3");
  // zero area: every vertex on the line through two distinct ones (exactly)
  bool collinear = true;
  for (std::size_t k = 2; k < distinct.size() && collinear; ++k)
    collinear = exact_orientation(distinct[0], distinct[1], distinct[k]) == 0;
  if (collinear)
    throw Error(ring_prefix(where, i, r) + ": zero area (its " + std::to_string(distinct.size()) +
                " distinct vertices are collinear)");
}

}  // namespace

void validate_obstacles(const std::vector<Polygon>& obstacles, const std::string& where) {
  // sizes first, so that a hostile file is turned away before any work
  if (obstacles.size() > kMaxMapPolygons)
    throw Error(where + ": " + std::to_string(obstacles.size()) +
                " obstacle polygons exceed the limit of " + std::to_string(kMaxMapPolygons));
  std::size_t total = 0;
  for (std::size_t i = 0; i < obstacles.size(); ++i) {
    const Polygon& p = obstacles[i];
    if (p.holes.size() > kMaxMapPolygons)
      throw Error(where + ": obstacle " + std::to_string(i) + ": " + std::to_string(p.holes.size()) +
                  " holes exceed the limit of " + std::to_string(kMaxMapPolygons));
    total += p.outer.size();
    for (const Ring& h : p.holes) total += h.size();
  }
  if (total > kMaxMapVertices)
    throw Error(where + ": " + std::to_string(total) + " vertices in total exceed the limit of " +
                std::to_string(kMaxMapVertices));

  for (std::size_t i = 0; i < obstacles.size(); ++i) {
    const Polygon& p = obstacles[i];
    for (std::size_t r = 0; r <= p.holes.size(); ++r) check_ring(where, i, r, ring_of(p, r));
  }

  // self-intersection, holes outside their shell, nested holes, a cut interior
  geos::Context ctx;
  for (std::size_t i = 0; i < obstacles.size(); ++i) {
    const Polygon& p = obstacles[i];
    const PolygonCheck sweep = check_polygon_by_sweep(p);
    if (sweep.fault == PolygonFault::none) continue;
    if (sweep.fault != PolygonFault::undecided && vertex_count(p) > kGeosExplainedVertices)
      throw Error(explain(where, i, p, sweep));
    geos::Geometry g = geos::make_polygon(ctx, p);
    char* reason = nullptr;
    GEOSGeometry* location = nullptr;
    const char valid = GEOSisValidDetail_r(ctx.get(), g.get(), 0, &reason, &location);
    if (valid == 1) continue;
    if (valid != 0) throw Error(where + ": obstacle " + std::to_string(i) +
                                ": GEOS could not check validity: " + ctx.last_error());
    const std::string why = reason ? reason : "unknown";
    if (reason) GEOSFree_r(ctx.get(), reason);
    geos::Geometry at(ctx, location);
    double x = std::numeric_limits<double>::quiet_NaN(), y = x;
    if (at) {
      GEOSGeomGetX_r(ctx.get(), at.get(), &x);
      GEOSGeomGetY_r(ctx.get(), at.get(), &y);
    }
    if (!std::isfinite(x) || !std::isfinite(y))
      throw Error(where + ": obstacle " + std::to_string(i) + ": " + rule_of_reason(why));
    throw Error(locate(where, i, p, {x, y}) + ": " + rule_of_reason(why) + " at " + point_text(x, y));
  }
}

bool free_space_has_clearance(const ProcessedGeometry& geometry, double clearance) {
  if (!(clearance < 0.5)) return false;
  const std::vector<Polygon>& obstacles = geometry.obstacles;

  // Fast path: the incentre of a large free triangle lies in the free space;
  // its distance to the border of D and to every obstacle edge is its clearance.
  std::vector<std::size_t> largest(geometry.free_triangles.size());
  for (std::size_t t = 0; t < largest.size(); ++t) largest[t] = t;
  auto area = [&](std::size_t t) {
    const Triangle& tri = geometry.free_triangles[t];
    const Vec2d a = to_double(tri.a), b = to_double(tri.b), c = to_double(tri.c);
    return cross(b - a, c - a);
  };
  const std::size_t candidates = std::min<std::size_t>(largest.size(), 64);
  std::partial_sort(largest.begin(), largest.begin() + candidates, largest.end(),
                    [&](std::size_t s, std::size_t t) { return area(s) > area(t); });
  for (std::size_t k = 0; k < candidates; ++k) {
    const Triangle& tri = geometry.free_triangles[largest[k]];
    const Vec2d a = to_double(tri.a), b = to_double(tri.b), c = to_double(tri.c);
    const double la = std::sqrt(norm2(c - b)), lb = std::sqrt(norm2(a - c)), lc = std::sqrt(norm2(b - a));
    const Vec2d p = (a * la + b * lb + c * lc) / (la + lb + lc);
    double r = std::min(std::min(p.x, 1 - p.x), std::min(p.y, 1 - p.y));
    for (std::size_t i = 0; i < obstacles.size() && r >= clearance; ++i) {
      const Polygon& o = obstacles[i];
      for (std::size_t ri = 0; ri <= o.holes.size() && r >= clearance; ++ri) {
        const Ring& ring = ring_of(o, ri);
        for (std::size_t v = 0; v < ring.size() && r >= clearance; ++v)
          r = std::min(r, distance_to_segment(p, ring[v], ring[(v + 1) % ring.size()]));
      }
    }
    if (r >= clearance) return true;
  }

  // Decide with GEOS. Buffering each polygon apart and uniting the buffers
  // is much faster than buffering a MultiPolygon of thousands of parts.
  geos::Context ctx;
  geos::Geometry inner = geos::make_box(ctx, clearance, clearance, 1 - clearance, 1 - clearance);
  if (obstacles.empty()) return true;
  std::vector<geos::Geometry> grown;
  grown.reserve(obstacles.size());
  for (const Polygon& o : obstacles) {
    geos::Geometry g = geos::make_polygon(ctx, o);
    grown.push_back(geos::checked(ctx, GEOSBuffer_r(ctx.get(), g.get(), clearance, 16), "buffer of an obstacle"));
  }
  std::vector<GEOSGeometry*> raw(grown.size());
  for (std::size_t i = 0; i < grown.size(); ++i) raw[i] = grown[i].get();
  geos::Geometry collection = geos::checked(
      ctx, GEOSGeom_createCollection_r(ctx.get(), GEOS_GEOMETRYCOLLECTION, raw.data(),
                                       static_cast<unsigned>(raw.size())),
      "collection of the buffered obstacles");
  for (geos::Geometry& g : grown) g.release();  // the collection owns them now
  geos::Geometry blocked =
      geos::checked(ctx, GEOSUnaryUnion_r(ctx.get(), collection.get()), "union of the buffered obstacles");
  geos::Geometry left = geos::checked(ctx, GEOSDifference_r(ctx.get(), inner.get(), blocked.get()),
                                      "difference of D and the buffered obstacles");
  double left_area = 0;
  if (!GEOSArea_r(ctx.get(), left.get(), &left_area)) throw Error("GEOS: area failed: " + ctx.last_error());
  return left_area > kMinClearArea;
}

}  // namespace hexnav
