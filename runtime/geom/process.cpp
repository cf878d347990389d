// Polygon processing (DESIGN section 2). Every CGAL include of hexnav lives in
// this translation unit: its templates compile slowly.
#include "geom/process.h"

#include <CGAL/Boolean_set_operations_2.h>
#include <CGAL/Constrained_Delaunay_triangulation_2.h>
#include <CGAL/Exact_predicates_exact_constructions_kernel.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_2.h>
#include <CGAL/Polygon_2_algorithms.h>
#include <CGAL/Polygon_set_2.h>
#include <CGAL/Polygon_with_holes_2.h>
#include <CGAL/Spatial_sort_traits_adapter_2.h>
#include <CGAL/property_map.h>
#include <CGAL/spatial_sort.h>
#include <CGAL/Triangulation_face_base_with_info_2.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <numeric>
#include <utility>
#include <vector>

#include "core/error.h"
#include "core/predicates.h"
#include "geom/exact_orientation.h"
#include "geom/geos_util.h"

namespace hexnav {
namespace {

using Epeck = CGAL::Exact_predicates_exact_constructions_kernel;
using Epick = CGAL::Exact_predicates_inexact_constructions_kernel;
using ExactPoint = Epeck::Point_2;
using ExactPolygon = CGAL::Polygon_2<Epeck>;
using ExactPolygonWithHoles = CGAL::Polygon_with_holes_2<Epeck>;
using ExactPolygonSet = CGAL::Polygon_set_2<Epeck>;

struct FaceInfo {
  int nesting_level = -1;  // 0 for faces reachable from the infinite face without crossing a constraint
};
using Vb = CGAL::Triangulation_vertex_base_2<Epick>;
using Fbb = CGAL::Triangulation_face_base_with_info_2<FaceInfo, Epick>;
using Fb = CGAL::Constrained_triangulation_face_base_2<Epick, Fbb>;
using Tds = CGAL::Triangulation_data_structure_2<Vb, Fb>;
using Cdt = CGAL::Constrained_Delaunay_triangulation_2<Epick, Tds, CGAL::Exact_predicates_tag>;
using CdtPoint = Cdt::Point;
using FaceHandle = Cdt::Face_handle;

bool less_xy(Vec2d a, Vec2d b) { return a.x < b.x || (a.x == b.x && a.y < b.y); }

// Consecutive duplicates and a repeated closing vertex removed.
std::vector<Vec2d> without_repeats(const std::vector<Vec2d>& ring) {
  std::vector<Vec2d> out;
  out.reserve(ring.size());
  for (const Vec2d& v : ring)
    if (out.empty() || out.back() != v) out.push_back(v);
  while (out.size() > 1 && out.back() == out.front()) out.pop_back();
  return out;
}

// Repeated and collinear vertices removed (exactly). Removing a vertex can make
// its neighbours collinear, hence the stack and the wrap-around pass.
std::vector<Vec2d> without_collinear(const std::vector<Vec2d>& ring) {
  std::vector<Vec2d> out;
  out.reserve(ring.size());
  for (const Vec2d& v : without_repeats(ring)) {
    while (!out.empty() && out.back() == v) out.pop_back();
    while (out.size() >= 2 && exact_orientation(out[out.size() - 2], out.back(), v) == 0) out.pop_back();
    out.push_back(v);
  }
  std::size_t first = 0;
  bool changed = true;
  while (changed && out.size() - first >= 3) {
    changed = false;
    const std::size_t n = out.size();
    if (out[n - 1] == out[first] ||
        exact_orientation(out[n - 2], out[n - 1], out[first]) == 0) {
      out.pop_back();
      changed = true;
    } else if (exact_orientation(out[n - 1], out[first], out[first + 1]) == 0) {
      ++first;
      changed = true;
    }
  }
  out.erase(out.begin(), out.begin() + first);
  if (out.size() < 3) out.clear();
  return out;
}

// Orientation of a simple ring without collinear vertices: the turn at its
// lexicographically smallest vertex, which is convex.
int ring_orientation(const std::vector<Vec2d>& ring) {
  const std::size_t n = ring.size();
  std::size_t k = 0;
  for (std::size_t i = 1; i < n; ++i)
    if (less_xy(ring[i], ring[k])) k = i;
  return exact_orientation(ring[(k + n - 1) % n], ring[k], ring[(k + 1) % n]);
}

// Starts the ring at its lexicographically smallest vertex, so that the output
// does not depend on where CGAL starts a boundary.
void rotate_to_smallest(std::vector<Vec2d>& ring) {
  auto it = std::min_element(ring.begin(), ring.end(), less_xy);
  std::rotate(ring.begin(), it, ring.end());
}

// A boundary cycle of a CGAL face may pass a vertex twice (a hole touching the
// outer boundary at one point); this splits it into loops that visit every
// vertex once.
std::vector<std::vector<Vec2d>> split_at_repeated_vertices(const std::vector<Vec2d>& ring) {
  std::vector<std::vector<Vec2d>> loops;
  std::vector<Vec2d> stack;
  std::map<std::pair<double, double>, std::size_t> position;
  for (const Vec2d& v : ring) {
    auto it = position.find({v.x, v.y});
    if (it == position.end()) {
      position[{v.x, v.y}] = stack.size();
      stack.push_back(v);
      continue;
    }
    const std::size_t p = it->second;
    loops.emplace_back(stack.begin() + p, stack.end());
    for (std::size_t i = p + 1; i < stack.size(); ++i) position.erase({stack[i].x, stack[i].y});
    stack.resize(p + 1);
  }
  loops.push_back(std::move(stack));
  return loops;
}

ExactPolygon to_exact_ccw(const Ring& ring) {
  ExactPolygon polygon;
  for (const Vec2d& v : without_repeats(ring)) polygon.push_back(ExactPoint(v.x, v.y));
  if (polygon.orientation() == CGAL::CLOCKWISE) polygon.reverse_orientation();
  return polygon;
}

// v rounded to the nearest float32. Through a volatile: GCC 12.2's SLP
// vectorizer at -O2 folds the pair {double(float(p.x)), double(float(p.y))}
// into {p.x, p.y}, dropping the rounding (seen on Debian's g++ 12.2.0).
double round_to_float32(double v) {
  volatile float f = static_cast<float>(v);
  return double(f);
}

// The value rounded to float32 through CGAL's double approximation (the
// middle of an interval around the exact value; CGAL computes the exact value
// when that interval is not tight), which is the float nearest the exact value
// but within about 1e-16 of a float rounding boundary. Deterministic: the
// same input takes the same path through the lazy evaluation.
double to_float32(const Epeck::FT& value) { return round_to_float32(CGAL::to_double(value)); }

struct Box {
  double x0, y0, x1, y1;
};

Box bounding_box(const Polygon& polygon) {
  Box b{polygon.outer[0].x, polygon.outer[0].y, polygon.outer[0].x, polygon.outer[0].y};
  for (const Vec2d& v : polygon.outer) {
    b.x0 = std::min(b.x0, v.x), b.y0 = std::min(b.y0, v.y);
    b.x1 = std::max(b.x1, v.x), b.y1 = std::max(b.y1, v.y);
  }
  return b;
}

Box clipped_bounding_box(const Polygon& polygon) {
  const Box b = bounding_box(polygon);
  return {std::max(b.x0, 0.0), std::max(b.y0, 0.0), std::min(b.x1, 1.0), std::min(b.y1, 1.0)};
}

int find_root(std::vector<int>& parent, int i) {
  while (parent[i] != i) i = parent[i] = parent[parent[i]];
  return i;
}

// Float32 polygons from the boundary cycles of one region (already rounded):
// every cycle split into simple loops and cleaned; counter-clockwise loops
// become outer rings, clockwise loops holes of the smallest outer ring that
// contains them. Appends to `out`.
void add_polygons_from_cycles(const std::vector<std::vector<Vec2d>>& cycles, std::vector<Polygon>& out) {
  std::vector<std::vector<Vec2d>> shells, holes;
  for (const auto& cycle : cycles) {
    for (auto& loop : split_at_repeated_vertices(without_repeats(cycle))) {
      std::vector<Vec2d> clean = without_collinear(loop);
      if (clean.empty()) continue;
      const int o = ring_orientation(clean);
      if (o > 0) shells.push_back(std::move(clean));
      if (o < 0) holes.push_back(std::move(clean));
    }
  }
  std::vector<Polygon> polygons(shells.size());
  std::vector<double> shell_area(shells.size());
  for (std::size_t s = 0; s < shells.size(); ++s) {
    polygons[s].outer = shells[s];
    shell_area[s] = ring_signed_area(shells[s]);
  }
  for (auto& hole : holes) {
    if (shells.empty()) break;
    std::size_t best = 0;
    if (shells.size() > 1) {
      double best_area = -1;
      for (std::size_t s = 0; s < shells.size(); ++s) {
        std::vector<CdtPoint> shell_points;
        for (const Vec2d& v : shells[s]) shell_points.emplace_back(v.x, v.y);
        CGAL::Bounded_side side = CGAL::ON_BOUNDARY;
        for (std::size_t k = 0; k < hole.size() && side == CGAL::ON_BOUNDARY; ++k)
          side = CGAL::bounded_side_2(shell_points.begin(), shell_points.end(),
                                      CdtPoint(hole[k].x, hole[k].y), Epick());
        if (side == CGAL::ON_BOUNDED_SIDE && (best_area < 0 || shell_area[s] < best_area)) {
          best = s;
          best_area = shell_area[s];
        }
      }
    }
    polygons[best].holes.push_back(std::move(hole));
  }
  for (Polygon& p : polygons) {
    rotate_to_smallest(p.outer);
    for (Ring& h : p.holes) rotate_to_smallest(h);
    std::sort(p.holes.begin(), p.holes.end(),
              [](const Ring& a, const Ring& b) { return less_xy(a[0], b[0]); });
    out.push_back(std::move(p));
  }
}

// The float32 polygons of an exact polygon set, sorted by their first vertex
// (so that the order does not depend on CGAL's).
std::vector<Polygon> to_float_polygons(const ExactPolygonSet& set) {
  std::vector<ExactPolygonWithHoles> pieces;
  set.polygons_with_holes(std::back_inserter(pieces));
  std::vector<Polygon> out;
  for (const ExactPolygonWithHoles& piece : pieces) {
    std::vector<std::vector<Vec2d>> cycles;
    auto add_cycle = [&](const ExactPolygon& p) {
      std::vector<Vec2d> cycle;
      cycle.reserve(p.size());
      for (auto v = p.vertices_begin(); v != p.vertices_end(); ++v)
        cycle.push_back({to_float32(v->x()), to_float32(v->y())});
      cycles.push_back(std::move(cycle));
    };
    add_cycle(piece.outer_boundary());
    for (auto h = piece.holes_begin(); h != piece.holes_end(); ++h) add_cycle(*h);
    add_polygons_from_cycles(cycles, out);
  }
  std::sort(out.begin(), out.end(),
            [](const Polygon& a, const Polygon& b) { return less_xy(a.outer[0], b.outer[0]); });
  return out;
}

// The float32 polygons of a raw polygon without holes inside D, which needs
// no Boolean operation: rounded and cleaned like the output of one.
std::vector<Polygon> to_float_polygons(const Ring& ring) {
  std::vector<Vec2d> cycle;
  cycle.reserve(ring.size());
  for (const Vec2d& v : ring) cycle.push_back({round_to_float32(v.x), round_to_float32(v.y)});
  if (ring_orientation(without_collinear(ring)) < 0) std::reverse(cycle.begin(), cycle.end());
  std::vector<Polygon> out;
  add_polygons_from_cycles({cycle}, out);
  std::sort(out.begin(), out.end(),
            [](const Polygon& a, const Polygon& b) { return less_xy(a.outer[0], b.outer[0]); });
  return out;
}

// The float32 polygons of an exact polygon set, one per face of its
// arrangement: each a connected interior. (polygons_with_holes can give one
// polygon whose hole touches its outer boundary at two points, an interior in
// two pieces, which GEOS rejects.) Sorted by their first vertex.
std::vector<Polygon> to_float_polygons_by_face(const ExactPolygonSet& set) {
  std::vector<Polygon> out;
  const auto& arrangement = set.arrangement();
  for (auto f = arrangement.faces_begin(); f != arrangement.faces_end(); ++f) {
    if (!f->contained() || f->is_unbounded()) continue;
    std::vector<std::vector<Vec2d>> cycles;
    auto add_ccb = [&](auto first) {
      std::vector<Vec2d> cycle;
      auto c = first;
      do {
        const ExactPoint& p = c->source()->point();
        cycle.push_back({to_float32(p.x()), to_float32(p.y())});
      } while (++c != first);
      cycles.push_back(std::move(cycle));
    };
    add_ccb(f->outer_ccb());
    for (auto h = f->inner_ccbs_begin(); h != f->inner_ccbs_end(); ++h) add_ccb(*h);
    add_polygons_from_cycles(cycles, out);
  }
  std::sort(out.begin(), out.end(),
            [](const Polygon& a, const Polygon& b) { return less_xy(a.outer[0], b.outer[0]); });
  return out;
}

// Whether GEOS accepts the polygon, as validate_obstacles does.
bool geos_valid(const geos::Context& ctx, const Polygon& polygon) {
  const PolygonFault fault = check_polygon_by_sweep(polygon).fault;
  if (fault != PolygonFault::undecided) return fault == PolygonFault::none;
  geos::Geometry g = geos::make_polygon(ctx, polygon);
  const char valid = GEOSisValid_r(ctx.get(), g.get());
  if (valid != 0 && valid != 1) throw Error("GEOS: validity check failed: " + ctx.last_error());
  return valid == 1;
}

bool ring_is_simple(const Ring& ring) {
  std::vector<CdtPoint> points;
  points.reserve(ring.size());
  for (const Vec2d& v : ring) points.emplace_back(v.x, v.y);
  return points.size() >= 3 && CGAL::is_simple_2(points.begin(), points.end(), Epick());
}

// Rounding to float32 can make a polygon that CGAL computed exactly invalid:
// a hole that came close to its shell or to another hole at two places now
// touches it there (the interior falls apart), or edges of two rings now
// coincide; and CGAL's own polygons_with_holes can give a hole touching the
// outer boundary at two points. Such a polygon is rebuilt exactly from its
// rounded rings (the shell minus the union of the holes), split into the
// faces of that set's arrangement (connected interiors, each a valid polygon
// with holes; pieces may touch at points) and
// rounded again, until every piece is valid: the vertices are float32 already
// unless rounded edges cross, so this settles at once in practice. A polygon
// with a ring that is no longer simple is kept as it is. Valid polygons are
// returned unchanged and in their order; repaired ones are sorted with them
// by their first vertex.
std::vector<Polygon> made_valid(std::vector<Polygon> pieces, const geos::Context& ctx) {
  constexpr int kMaxRounds = 8;
  std::vector<Polygon> out;
  bool repaired = false;
  for (int round = 0; round < kMaxRounds && !pieces.empty(); ++round) {
    std::vector<Polygon> again;
    for (Polygon& p : pieces) {
      bool simple = ring_is_simple(p.outer);
      for (std::size_t h = 0; simple && h < p.holes.size(); ++h) simple = ring_is_simple(p.holes[h]);
      if (!simple || geos_valid(ctx, p)) {
        out.push_back(std::move(p));
        continue;
      }
      repaired = true;
      ExactPolygonSet set(to_exact_ccw(p.outer));
      if (!p.holes.empty()) {
        ExactPolygonSet holes;
        for (const Ring& h : p.holes) holes.join(to_exact_ccw(h));
        set.difference(holes);
      }
      for (Polygon& q : to_float_polygons_by_face(set)) again.push_back(std::move(q));  // zero-area pieces are gone
    }
    pieces = std::move(again);
  }
  for (Polygon& p : pieces) out.push_back(std::move(p));  // not settled: kept as they are
  if (repaired)
    std::stable_sort(out.begin(), out.end(),
                     [](const Polygon& a, const Polygon& b) { return less_xy(a.outer[0], b.outer[0]); });
  return out;
}
enum class Overlap { none, some, unknown };

bool in_closed_box(Vec2d v, Vec2d a, Vec2d b) {
  return std::min(a.x, b.x) <= v.x && v.x <= std::max(a.x, b.x) && std::min(a.y, b.y) <= v.y &&
         v.y <= std::max(a.y, b.y);
}

// Whether the interiors of two simple rings overlap, decided with exact
// predicates where the boundaries cross properly or do not meet at all;
// `unknown` where they touch (a shared vertex or edge), which the exact
// Boolean operations decide.
Overlap interiors_overlap(const Ring& a, const Ring& b) {
  auto point = [](Vec2d v) { return CdtPoint(v.x, v.y); };
  bool touch = false;
  const std::size_t na = a.size(), nb = b.size();
  for (std::size_t i = 0; i < na; ++i) {
    const Vec2d p = a[i], q = a[(i + 1) % na];
    if (p == q) continue;
    for (std::size_t j = 0; j < nb; ++j) {
      const Vec2d r = b[j], t = b[(j + 1) % nb];
      if (r == t) continue;
      if (std::max(p.x, q.x) < std::min(r.x, t.x) || std::max(r.x, t.x) < std::min(p.x, q.x) ||
          std::max(p.y, q.y) < std::min(r.y, t.y) || std::max(r.y, t.y) < std::min(p.y, q.y))
        continue;
      const int o1 = exact_orientation(p, q, r), o2 = exact_orientation(p, q, t);
      const int o3 = exact_orientation(r, t, p), o4 = exact_orientation(r, t, q);
      // a proper crossing: near it each region is a half-plane, and two
      // half-planes bounded by crossing lines share a quadrant
      if (o1 * o2 < 0 && o3 * o4 < 0) return Overlap::some;
      if ((o1 == 0 && in_closed_box(r, p, q)) || (o2 == 0 && in_closed_box(t, p, q)) ||
          (o3 == 0 && in_closed_box(p, r, t)) || (o4 == 0 && in_closed_box(q, r, t)))
        touch = true;
    }
  }
  if (touch) return Overlap::unknown;
  // disjoint boundaries: the interiors overlap iff one ring lies inside the other
  std::vector<CdtPoint> pa, pb;
  for (const Vec2d& v : without_repeats(a)) pa.push_back(point(v));
  for (const Vec2d& v : without_repeats(b)) pb.push_back(point(v));
  if (CGAL::bounded_side_2(pb.begin(), pb.end(), pa[0], Epick()) == CGAL::ON_BOUNDED_SIDE) return Overlap::some;
  if (CGAL::bounded_side_2(pa.begin(), pa.end(), pb[0], Epick()) == CGAL::ON_BOUNDED_SIDE) return Overlap::some;
  return Overlap::none;
}

// Rings of up to this many vertices are inserted vertex by vertex along the
// ring, as hexnav always has: the order of CGAL's faces, and so of a map's
// triangles (which the reset sampler's area cdf and the observations index),
// depends on the insertion order, and every map so far was built this way.
constexpr std::size_t kRingInsertedInOrder = 1024;

// Inserts a closed ring as constraints. Along the ring, each vertex of a
// long convex run lands outside the hull of the ones before and flips the
// whole fan they left: O(n^2) flips for a round ring. Longer rings therefore
// have their vertices inserted first in CGAL's spatial order (a Hilbert
// sort, deterministic), then their edges: O(n log n).
void insert_ring(Cdt& cdt, const Ring& ring) {
  std::vector<CdtPoint> points;
  points.reserve(ring.size());
  for (const Vec2d& v : ring) points.emplace_back(v.x, v.y);
  if (points.size() <= kRingInsertedInOrder) {
    cdt.insert_constraint(points.begin(), points.end(), /*close=*/true);
    return;
  }
  std::vector<std::pair<std::size_t, std::size_t>> edges;
  edges.reserve(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) edges.emplace_back(i, (i + 1) % points.size());
  cdt.insert_constraints(points.begin(), points.end(), edges.begin(), edges.end());
}

// Flood fill from `start` across unconstrained edges, giving every face
// reached the nesting level `level`; constrained edges to unmarked faces are
// queued in `border` (the classic mark_domains of CGAL's examples; CGAL 5.5
// has no mark_domain_in_triangulation).
void mark_domain(Cdt& cdt, FaceHandle start, int level, std::deque<Cdt::Edge>& border) {
  if (start->info().nesting_level != -1) return;
  std::deque<FaceHandle> queue{start};
  while (!queue.empty()) {
    FaceHandle f = queue.front();
    queue.pop_front();
    if (f->info().nesting_level != -1) continue;
    f->info().nesting_level = level;
    for (int i = 0; i < 3; ++i) {
      FaceHandle n = f->neighbor(i);
      if (n->info().nesting_level != -1) continue;
      if (cdt.is_constrained(Cdt::Edge(f, i)))
        border.emplace_back(f, i);
      else
        queue.push_back(n);
    }
  }
}

void mark_nesting_levels(Cdt& cdt) {
  for (auto f = cdt.all_faces_begin(); f != cdt.all_faces_end(); ++f) f->info().nesting_level = -1;
  std::deque<Cdt::Edge> border;
  mark_domain(cdt, cdt.infinite_face(), 0, border);
  while (!border.empty()) {
    Cdt::Edge e = border.front();
    border.pop_front();
    FaceHandle n = e.first->neighbor(e.second);
    if (n->info().nesting_level == -1) mark_domain(cdt, n, e.first->info().nesting_level + 1, border);
  }
}

// The face as a float32 triangle (CGAL's faces are counter-clockwise); false
// for a face that rounds to a degenerate triangle, which only a vertex CGAL
// constructed where constraints cross can produce.
bool to_triangle(FaceHandle f, Triangle& t) {
  auto vec = [](const CdtPoint& p) { return Vec2{float(p.x()), float(p.y())}; };
  t = {vec(f->vertex(0)->point()), vec(f->vertex(1)->point()), vec(f->vertex(2)->point())};
  return orient2d(t.a, t.b, t.c) > 0;
}

void triangulate_polygon(const Polygon& polygon, int32_t index, ProcessedGeometry& out) {
  Cdt cdt;
  insert_ring(cdt, polygon.outer);
  for (const Ring& h : polygon.holes) insert_ring(cdt, h);
  mark_nesting_levels(cdt);
  for (auto f = cdt.finite_faces_begin(); f != cdt.finite_faces_end(); ++f) {
    Triangle t;
    if (f->info().nesting_level % 2 == 1 && to_triangle(f, t)) {
      out.obstacle_triangles.push_back(t);
      out.obstacle_of_triangle.push_back(index);
    }
  }
}

bool inside_polygon(const Polygon& polygon, const Box& box, const CdtPoint& p) {
  if (p.x() < box.x0 || p.x() > box.x1 || p.y() < box.y0 || p.y() > box.y1) return false;
  auto side = [&](const Ring& ring) {
    std::vector<CdtPoint> points;
    points.reserve(ring.size());
    for (const Vec2d& v : ring) points.emplace_back(v.x, v.y);
    return CGAL::bounded_side_2(points.begin(), points.end(), p, Epick());
  };
  if (side(polygon.outer) != CGAL::ON_BOUNDED_SIDE) return false;
  for (const Ring& h : polygon.holes)
    if (side(h) != CGAL::ON_UNBOUNDED_SIDE) return false;
  return true;
}

// One CDT of D's border and every obstacle edge. Faces connected without
// crossing a constraint lie all in the free space or all in one obstacle, so
// each such region is classified once, by the centroid of its largest face:
// free iff it lies in no obstacle. (Nesting-level parity would be wrong where
// obstacles touch: crossing a shared edge leaves one obstacle and enters another.)
void triangulate_free_space(ProcessedGeometry& out, const std::string& where) {
  Cdt cdt;
  insert_ring(cdt, {{0, 0}, {1, 0}, {1, 1}, {0, 1}});
  for (const Polygon& p : out.obstacles) {
    insert_ring(cdt, p.outer);
    for (const Ring& h : p.holes) insert_ring(cdt, h);
  }
  std::vector<Box> boxes;
  boxes.reserve(out.obstacles.size());
  for (const Polygon& p : out.obstacles) boxes.push_back(clipped_bounding_box(p));

  for (auto f = cdt.all_faces_begin(); f != cdt.all_faces_end(); ++f) f->info().nesting_level = -1;
  int region = 0;
  std::vector<bool> region_is_free;
  for (auto start = cdt.finite_faces_begin(); start != cdt.finite_faces_end(); ++start) {
    if (start->info().nesting_level != -1) continue;
    FaceHandle largest = start;
    double largest_area = -1;
    std::deque<FaceHandle> queue{start};
    start->info().nesting_level = region;
    while (!queue.empty()) {
      FaceHandle f = queue.front();
      queue.pop_front();
      const double area = CGAL::area(f->vertex(0)->point(), f->vertex(1)->point(), f->vertex(2)->point());
      if (area > largest_area) largest = f, largest_area = area;
      for (int i = 0; i < 3; ++i) {
        FaceHandle n = f->neighbor(i);
        if (cdt.is_infinite(n) || n->info().nesting_level != -1 || cdt.is_constrained(Cdt::Edge(f, i)))
          continue;
        n->info().nesting_level = region;
        queue.push_back(n);
      }
    }
    const CdtPoint c = CGAL::centroid(largest->vertex(0)->point(), largest->vertex(1)->point(),
                                      largest->vertex(2)->point());
    bool free = c.x() > 0 && c.x() < 1 && c.y() > 0 && c.y() < 1;
    for (std::size_t k = 0; free && k < out.obstacles.size(); ++k)
      if (inside_polygon(out.obstacles[k], boxes[k], c)) free = false;
    region_is_free.push_back(free);
    ++region;
  }
  for (auto f = cdt.finite_faces_begin(); f != cdt.finite_faces_end(); ++f) {
    Triangle t;
    // A sliver whose float32 area rounds to zero (a gap where rounding moved
    // a T-junction off an edge) is left out: the sampler could never pick it.
    if (region_is_free[f->info().nesting_level] && to_triangle(f, t) &&
        triangle_signed_area(t.a, t.b, t.c) > 0)
      out.free_triangles.push_back(t);
  }
  if (out.free_triangles.empty())
    throw Error(where + ": the obstacles cover all of D = [0,1]^2; no free space is left");
}

}  // namespace

int exact_orientation(Vec2d a, Vec2d b, Vec2d c) {
  const CGAL::Orientation o =
      CGAL::orientation(Epick::Point_2(a.x, a.y), Epick::Point_2(b.x, b.y), Epick::Point_2(c.x, c.y));
  return o == CGAL::LEFT_TURN ? 1 : (o == CGAL::RIGHT_TURN ? -1 : 0);
}

double ring_signed_area(const Ring& ring) {
  const std::size_t n = ring.size();
  if (n < 3) return 0;
  // relative to the first vertex, which keeps the products small
  double twice = 0;
  for (std::size_t i = 1; i + 1 < n; ++i) {
    const Vec2d a = ring[i] - ring[0], b = ring[i + 1] - ring[0];
    twice += a.x * b.y - a.y * b.x;
  }
  return 0.5 * twice;
}

PolygonCheck check_polygon_by_sweep(const Polygon& polygon) {
  auto fault = [](PolygonFault f, Vec2d at = {0, 0}, std::size_t ring = 0) {
    PolygonCheck c;
    c.fault = f;
    c.at = at;
    c.ring = ring;
    return c;
  };
  auto vec = [](const CdtPoint& p) { return Vec2d{p.x(), p.y()}; };
  // the rings without repeated consecutive vertices, one after another
  std::vector<CdtPoint> points;
  std::vector<std::size_t> first, ring_of;  // first[r]: ring r's first point; ring_of[k]: point k's ring
  for (std::size_t r = 0; r <= polygon.holes.size(); ++r) {
    first.push_back(points.size());
    for (const Vec2d& v : without_repeats(r == 0 ? polygon.outer : polygon.holes[r - 1])) {
      points.emplace_back(v.x, v.y);
      ring_of.push_back(r);
    }
    if (points.size() - first.back() < 3) return fault(PolygonFault::undecided);
  }
  first.push_back(points.size());
  const std::size_t total = points.size();
  if (polygon.holes.empty() && CGAL::is_simple_2(points.begin(), points.end(), Epick())) return fault(PolygonFault::none);
  auto next = [&](std::size_t k) { return k + 1 < first[ring_of[k] + 1] ? k + 1 : first[ring_of[k]]; };

  // every vertex once: a repeat within a ring is a self-touch, one across rings a touch GEOS judges
  std::vector<std::size_t> sorted(total);
  std::iota(sorted.begin(), sorted.end(), std::size_t(0));
  std::sort(sorted.begin(), sorted.end(), [&](std::size_t a, std::size_t b) { return points[a] < points[b]; });
  for (std::size_t k = 1; k < total; ++k) {
    const std::size_t a = sorted[k - 1], b = sorted[k];
    if (points[a] != points[b]) continue;
    return ring_of[a] == ring_of[b] ? fault(PolygonFault::self_touch, vec(points[a]))
                                    : fault(PolygonFault::undecided);
  }
  // the input vertex at a point, or total
  std::vector<CdtPoint> sorted_points(total);
  for (std::size_t k = 0; k < total; ++k) sorted_points[k] = points[sorted[k]];
  auto input_vertex = [&](const CdtPoint& p) {
    const auto it = std::lower_bound(sorted_points.begin(), sorted_points.end(), p);
    return it != sorted_points.end() && *it == p ? sorted[std::size_t(it - sorted_points.begin())] : total;
  };

  // the CDT of all edges, vertices inserted in spatial order (O(n log n))
  Cdt cdt;
  std::vector<std::size_t> order(sorted);
  using SortTraits = CGAL::Spatial_sort_traits_adapter_2<Epick, CGAL::Pointer_property_map<CdtPoint>::const_type>;
  CGAL::spatial_sort(order.begin(), order.end(), SortTraits(CGAL::make_property_map(std::as_const(points))));
  std::vector<Cdt::Vertex_handle> vertex(total);
  FaceHandle hint;
  for (std::size_t k : order) {
    vertex[k] = cdt.insert(points[k], hint);
    hint = vertex[k]->face();
  }
  for (std::size_t k = 0; k < total; ++k) cdt.insert_constraint(vertex[k], vertex[next(k)]);

  // a crossing adds a vertex where the edges cross
  if (cdt.number_of_vertices() != total) {
    for (auto v = cdt.finite_vertices_begin(); v != cdt.finite_vertices_end(); ++v)
      if (input_vertex(v->point()) == total) return fault(PolygonFault::crossing, vec(v->point()));
    return fault(PolygonFault::undecided);
  }
  // a vertex on an edge (or edges that overlap) splits the edge
  for (std::size_t k = 0; k < total; ++k) {
    if (cdt.is_edge(vertex[k], vertex[next(k)])) continue;
    const Vec2d a = vec(points[k]), b = vec(points[next(k)]);
    auto around = cdt.incident_vertices(vertex[k]), done = around;
    do {
      if (cdt.is_infinite(around)) continue;
      const Vec2d c = vec(around->point());
      if (exact_orientation(a, b, c) != 0 || !(dot(c - a, b - a) > 0)) continue;
      // c is on the edge: a touch of two rings is GEOS's to judge
      const std::size_t owner = input_vertex(around->point());
      if (owner < total && ring_of[owner] != ring_of[k]) return fault(PolygonFault::undecided);
      return fault(PolygonFault::self_touch, c);
    } while (++around != done);
    return fault(PolygonFault::undecided);
  }

  // disjoint simple rings: the shell outermost, every hole directly inside it
  mark_nesting_levels(cdt);
  for (std::size_t r = 1; r + 1 < first.size(); ++r) {
    FaceHandle f;
    int i = 0;
    if (!cdt.is_edge(vertex[first[r]], vertex[first[r] + 1], f, i)) return fault(PolygonFault::undecided);
    const int outside = std::min(f->info().nesting_level, f->neighbor(i)->info().nesting_level);
    // (a shell inside a hole: that hole is outside the shell)
    if (outside == 0) return fault(PolygonFault::hole_outside, {0, 0}, r);
    if (outside > 1) return fault(PolygonFault::nested_hole, {0, 0}, r);
  }
  return fault(PolygonFault::none);
}

ProcessedGeometry process_obstacles(const std::vector<Polygon>& obstacles, const std::string& where) {
  validate_obstacles(obstacles, where);
  const int n = static_cast<int>(obstacles.size());

  // Clip to D. A polygon without holes inside D is its own clipped set; its
  // exact polygon set is built only if a Boolean operation needs it.
  ExactPolygon domain;
  domain.push_back(ExactPoint(0, 0));
  domain.push_back(ExactPoint(1, 0));
  domain.push_back(ExactPoint(1, 1));
  domain.push_back(ExactPoint(0, 1));
  std::vector<std::unique_ptr<ExactPolygonSet>> clipped(n);
  std::vector<bool> plain(n);  // no holes, inside D
  std::vector<Box> boxes(n);
  for (int i = 0; i < n; ++i) {
    const Polygon& p = obstacles[i];
    const Box raw = bounding_box(p);
    const bool inside = raw.x0 >= 0 && raw.y0 >= 0 && raw.x1 <= 1 && raw.y1 <= 1;
    plain[i] = inside && p.holes.empty();
    boxes[i] = clipped_bounding_box(p);
    if (plain[i]) continue;
    auto set = std::make_unique<ExactPolygonSet>(to_exact_ccw(p.outer));
    if (!p.holes.empty()) {
      ExactPolygonSet holes;
      for (const Ring& h : p.holes) holes.join(to_exact_ccw(h));
      set->difference(holes);
    }
    if (!inside) set->intersection(domain);
    if (set->is_empty())
      throw Error(where + ": obstacle " + std::to_string(i) +
                  ": nothing of it lies inside D = [0,1]^2 (its part inside D has zero area)");
    clipped[i] = std::move(set);
  }
  auto exact_set = [&](int i) -> ExactPolygonSet& {
    if (!clipped[i]) clipped[i] = std::make_unique<ExactPolygonSet>(to_exact_ccw(obstacles[i].outer));
    return *clipped[i];
  };

  // Unite polygons whose interiors overlap: connected components of the
  // overlap graph. Candidates come from a sweep over bounding boxes (open
  // overlap: boxes that only touch cannot hold overlapping interiors).
  std::vector<int> parent(n);
  std::iota(parent.begin(), parent.end(), 0);
  std::vector<int> by_x0(n);
  std::iota(by_x0.begin(), by_x0.end(), 0);
  std::sort(by_x0.begin(), by_x0.end(), [&](int a, int b) {
    return boxes[a].x0 < boxes[b].x0 || (boxes[a].x0 == boxes[b].x0 && a < b);
  });
  // edge pairs above which the exact sweep beats the all-pairs filter
  constexpr std::size_t kMaxFilterPairs = 1 << 16;
  for (int ia = 0; ia < n; ++ia) {
    const int a = by_x0[ia];
    for (int ib = ia + 1; ib < n && boxes[by_x0[ib]].x0 < boxes[a].x1; ++ib) {
      const int b = by_x0[ib];
      if (!(boxes[b].y0 < boxes[a].y1 && boxes[a].y0 < boxes[b].y1)) continue;
      if (find_root(parent, a) == find_root(parent, b)) continue;
      Overlap overlap = Overlap::unknown;
      if (plain[a] && plain[b] &&
          obstacles[a].outer.size() * obstacles[b].outer.size() <= kMaxFilterPairs)
        overlap = interiors_overlap(obstacles[a].outer, obstacles[b].outer);
      // do_intersect is regularized: polygons that only touch do not intersect
      if (overlap == Overlap::unknown)
        overlap = exact_set(a).do_intersect(exact_set(b)) ? Overlap::some : Overlap::none;
      if (overlap == Overlap::some) parent[find_root(parent, a)] = find_root(parent, b);
    }
  }

  ProcessedGeometry out;
  geos::Context geos_ctx;
  std::vector<int> size(n, 0);
  for (int i = 0; i < n; ++i) ++size[find_root(parent, i)];
  std::vector<bool> done(n, false);
  for (int i = 0; i < n; ++i) {
    const int root = find_root(parent, i);
    if (done[root]) continue;
    done[root] = true;
    std::vector<Polygon> pieces;
    if (size[root] == 1 && plain[i]) {
      pieces = to_float_polygons(obstacles[i].outer);
    } else if (size[root] == 1) {
      pieces = to_float_polygons(*clipped[i]);
    } else {
      std::vector<ExactPolygonWithHoles> members;
      for (int k = i; k < n; ++k)
        if (find_root(parent, k) == root) exact_set(k).polygons_with_holes(std::back_inserter(members));
      ExactPolygonSet united;
      united.join(members.begin(), members.end());  // aggregated: divide and conquer
      pieces = to_float_polygons(united);
    }
    pieces = made_valid(std::move(pieces), geos_ctx);
    if (pieces.empty())
      throw Error(where + ": obstacle " + std::to_string(i) +
                  ": nothing of it is left inside D = [0,1]^2 once rounded to float32");
    for (Polygon& p : pieces) out.obstacles.push_back(std::move(p));
  }

  for (std::size_t k = 0; k < out.obstacles.size(); ++k)
    triangulate_polygon(out.obstacles[k], static_cast<int32_t>(k), out);
  triangulate_free_space(out, where);
  return out;
}

}  // namespace hexnav
