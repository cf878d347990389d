// The eight map families (DESIGN section 2): each is recognisably itself
// (a structural property per family), deterministic in (seed, budget),
// within its budget after processing, and triangulated into a tiling of D.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>
#include <numeric>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/predicates.h"
#include "geom/process.h"
#include "maps/generators.h"

namespace {

using namespace hexnav;

const Budget kComplex{64, 256};
const Budget kSimple{6, 10};

double polygon_area(const Polygon& p) {
  double a = ring_signed_area(p.outer);
  for (const Ring& h : p.holes) a += ring_signed_area(h);  // holes are clockwise
  return a;
}

double ring_perimeter(const Ring& r) {
  double s = 0;
  for (size_t i = 0; i < r.size(); ++i) {
    const Vec2d d = r[(i + 1) % r.size()] - r[i];
    s += std::sqrt(norm2(d));
  }
  return s;
}

double polygon_perimeter(const Polygon& p) {
  double s = ring_perimeter(p.outer);
  for (const Ring& h : p.holes) s += ring_perimeter(h);
  return s;
}

Vec2d ring_centroid(const Ring& r) {
  double a = 0, cx = 0, cy = 0;
  for (size_t i = 0; i < r.size(); ++i) {
    const Vec2d p = r[i], q = r[(i + 1) % r.size()];
    const double c = cross(p, q);
    a += c;
    cx += (p.x + q.x) * c;
    cy += (p.y + q.y) * c;
  }
  return {cx / (3 * a), cy / (3 * a)};
}

std::vector<int> triangles_per_polygon(const ProcessedGeometry& g) {
  std::vector<int> n(g.obstacles.size(), 0);
  for (int32_t o : g.obstacle_of_triangle) ++n[size_t(o)];
  return n;
}

// The closed segment [p, q] meets no obstacle triangle.
bool segment_is_free(const Map& map, Vec2 p, Vec2 q) {
  for (const Triangle& t : map.geometry.obstacle_triangles)
    if (segment_meets_triangle(p, q, t.a, t.b, t.c)) return false;
  return true;
}

bool all_edges_axis_aligned(const Polygon& p) {
  auto ring_ok = [](const Ring& r) {
    for (size_t i = 0; i < r.size(); ++i) {
      const Vec2d a = r[i], b = r[(i + 1) % r.size()];
      if (a.x != b.x && a.y != b.y) return false;
    }
    return true;
  };
  if (!ring_ok(p.outer)) return false;
  for (const Ring& h : p.holes)
    if (!ring_ok(h)) return false;
  return true;
}

double point_segment_distance(Vec2d p, Vec2d a, Vec2d b) {
  const Vec2d ab = b - a;
  double t = dot(p - a, ab) / norm2(ab);
  t = std::max(0.0, std::min(1.0, t));
  const Vec2d d = p - (a + ab * t);
  return std::sqrt(norm2(d));
}

// Smallest distance between the boundaries of two polygons' outer rings.
double ring_distance(const Ring& r, const Ring& s) {
  double best = 1e9;
  for (const Vec2d& p : r)
    for (size_t k = 0; k < s.size(); ++k) best = std::min(best, point_segment_distance(p, s[k], s[(k + 1) % s.size()]));
  for (const Vec2d& p : s)
    for (size_t k = 0; k < r.size(); ++k) best = std::min(best, point_segment_distance(p, r[k], r[(k + 1) % r.size()]));
  return best;
}

// Connected components of the free triangles (adjacent through a shared
// edge, which the single free-space triangulation makes exact); returns the
// area of each component, largest first.
std::vector<double> free_component_areas(const Map& map) {
  const std::vector<Triangle>& f = map.geometry.free_triangles;
  std::vector<int> parent(f.size());
  std::iota(parent.begin(), parent.end(), 0);
  std::function<int(int)> find = [&](int i) { return parent[size_t(i)] == i ? i : parent[size_t(i)] = find(parent[size_t(i)]); };
  std::map<std::pair<std::pair<float, float>, std::pair<float, float>>, int> edge_owner;
  for (size_t t = 0; t < f.size(); ++t) {
    const Vec2 v[3] = {f[t].a, f[t].b, f[t].c};
    for (int k = 0; k < 3; ++k) {
      std::pair<float, float> a{v[k].x, v[k].y}, b{v[(k + 1) % 3].x, v[(k + 1) % 3].y};
      if (b < a) std::swap(a, b);
      auto it = edge_owner.find({a, b});
      if (it == edge_owner.end()) {
        edge_owner[{a, b}] = int(t);
      } else {
        parent[size_t(find(int(t)))] = find(it->second);
      }
    }
  }
  std::map<int, double> area;
  for (size_t t = 0; t < f.size(); ++t) area[find(int(t))] += 0.5 * orient2d(f[t].a, f[t].b, f[t].c);
  std::vector<double> out;
  for (const auto& kv : area) out.push_back(kv.second);
  std::sort(out.rbegin(), out.rend());
  return out;
}

// Is there a free band of width >= `width` along the x axis (horizontal
// lines y = const free from x = 0 to 1)? Scans lines at 1/512 steps.
bool has_free_band(const Map& map, bool horizontal, double width, double from, double to) {
  int run = 0;
  const int need = int(std::ceil(width * 512)) + 1;
  for (int k = 1; k < 512; ++k) {
    const float c = float(k / 512.0);
    const Vec2 p = horizontal ? Vec2{float(from), c} : Vec2{c, float(from)};
    const Vec2 q = horizontal ? Vec2{float(to), c} : Vec2{c, float(to)};
    run = segment_is_free(map, p, q) ? run + 1 : 0;
    if (run >= need) return true;
  }
  return false;
}

// Runs of free full-length lines (x = const or y = const), as [first, last] indices at 1/512.
std::vector<std::pair<int, int>> free_line_runs(const Map& map, bool horizontal) {
  std::vector<std::pair<int, int>> runs;
  int start = -1;
  for (int k = 1; k <= 512; ++k) {
    bool free = false;
    if (k < 512) {
      const float c = float(k / 512.0);
      free = segment_is_free(map, horizontal ? Vec2{0, c} : Vec2{c, 0}, horizontal ? Vec2{1, c} : Vec2{c, 1});
    }
    if (free && start < 0) start = k;
    if (!free && start >= 0) {
      runs.push_back({start, k - 1});
      start = -1;
    }
  }
  return runs;
}

}  // namespace

TEST_CASE("parse_budget reads simple, complex and PxT, and names what it rejects", "[maps][generators]") {
  CHECK(parse_budget("simple").polygons == 6);
  CHECK(parse_budget("simple").triangles_per_polygon == 10);
  CHECK(parse_budget("complex").polygons == 64);
  CHECK(parse_budget("complex").triangles_per_polygon == 256);
  const Budget b = parse_budget("3x20");
  CHECK(b.polygons == 3);
  CHECK(b.triangles_per_polygon == 20);
  CHECK(parse_budget("1x1").polygons == 1);
  CHECK(budget_name(parse_budget("simple")) == "simple");
  CHECK(budget_name(parse_budget("complex")) == "complex");
  CHECK(budget_name(parse_budget("6x10")) == "simple");
  CHECK(budget_name(b) == "3x20");
  for (const char* bad : {"", "x", "0x10", "10x0", "-1x5", "3x", "x3", "3x20x1", "abc", "3 x 20", "3x-2", "+3x2",
                          "3.5x2", "99999999999x1", "Complex", "simplex"}) {
    INFO("budget text: \"" << bad << "\"");
    try {
      parse_budget(bad);
      FAIL("accepted");
    } catch (const Error& e) {
      CHECK(std::string(e.what()).find("\"" + std::string(bad) + "\"") != std::string::npos);
    }
  }
}

TEST_CASE("the eight generator families are named and unknown names are refused", "[maps][generators]") {
  const std::vector<std::string> expected = {"forest", "ruins", "hex-forest", "dungeon",
                                             "city", "office", "maze", "teotihuacan"};
  CHECK(generator_names() == expected);
  for (const std::string& n : expected) CHECK(is_generator(n));
  CHECK_FALSE(is_generator("Forest"));
  CHECK_FALSE(is_generator(""));
  try {
    generate_polygons("swamp", 0, kComplex);
    FAIL("accepted an unknown generator");
  } catch (const Error& e) {
    const std::string what = e.what();
    CHECK(what.find("swamp") != std::string::npos);
    CHECK(what.find("teotihuacan") != std::string::npos);
  }
}

TEST_CASE("generators are deterministic in seed and budget, and seeds differ", "[maps][generators]") {
  for (const std::string& name : generator_names()) {
    INFO("generator " << name);
    for (const Budget& budget : {kComplex, kSimple}) {
      const std::vector<Polygon> a = generate_polygons(name, 7, budget);
      const std::vector<Polygon> b = generate_polygons(name, 7, budget);
      REQUIRE(a.size() == b.size());
      for (size_t i = 0; i < a.size(); ++i) {
        REQUIRE(a[i].outer.size() == b[i].outer.size());
        for (size_t k = 0; k < a[i].outer.size(); ++k) CHECK(a[i].outer[k] == b[i].outer[k]);
        REQUIRE(a[i].holes.size() == b[i].holes.size());
      }
      const std::vector<Polygon> c = generate_polygons(name, 8, budget);
      bool differ = c.size() != a.size();
      for (size_t i = 0; !differ && i < a.size(); ++i) differ = a[i].outer != c[i].outer || a[i].holes != c[i].holes;
      CHECK(differ);
    }
    // generate_map is make_map of generate_polygons, with the meta recorded
    const Map m = generate_map(name, 7, kComplex);
    const Map again = make_map(generate_polygons(name, 7, kComplex), "test");
    CHECK(m.geometry.obstacle_triangles.size() == again.geometry.obstacle_triangles.size());
    CHECK(m.geometry.obstacles.size() == again.geometry.obstacles.size());
    CHECK(m.meta_json.find("\"generator\":\"" + name + "\"") != std::string::npos);
    CHECK(m.meta_json.find("\"seed\":7") != std::string::npos);
    CHECK(m.meta_json.find("\"budget\":\"complex\"") != std::string::npos);
  }
}

TEST_CASE("generated maps respect their budget after processing", "[maps][generators]") {
  for (const std::string& name : generator_names()) {
    for (const Budget& budget : {kSimple, kComplex, Budget{3, 20}, Budget{1, 1}, Budget{64, 12}}) {
      for (uint64_t seed = 0; seed < 4; ++seed) {
        INFO("generator " << name << " budget " << budget_name(budget) << " seed " << seed);
        const Map m = generate_map(name, seed, budget);
        CHECK(int(m.geometry.obstacles.size()) <= budget.polygons);
        CHECK_FALSE(m.geometry.obstacles.empty());
        for (int n : triangles_per_polygon(m.geometry)) CHECK(n <= budget.triangles_per_polygon);
      }
    }
  }
}

TEST_CASE("every generator's triangulation tiles D with counter-clockwise triangles", "[maps][generators]") {
  for (const std::string& name : generator_names()) {
    for (const Budget& budget : {kComplex, kSimple}) {
      for (uint64_t seed = 0; seed < 4; ++seed) {
        INFO("generator " << name << " budget " << budget_name(budget) << " seed " << seed);
        const Map m = generate_map(name, seed, budget);
        double obstacle = 0, free = 0;
        bool ccw = true, inside = true;
        for (const Triangle& t : m.geometry.obstacle_triangles) {
          const double a2 = orient2d(t.a, t.b, t.c);
          ccw = ccw && a2 > 0;
          inside = inside && point_inside_domain(t.a) && point_inside_domain(t.b) && point_inside_domain(t.c);
          obstacle += 0.5 * a2;
        }
        for (const Triangle& t : m.geometry.free_triangles) {
          const double a2 = orient2d(t.a, t.b, t.c);
          ccw = ccw && a2 > 0;
          inside = inside && point_inside_domain(t.a) && point_inside_domain(t.b) && point_inside_domain(t.c);
          free += 0.5 * a2;
        }
        CHECK(ccw);
        CHECK(inside);
        CHECK(std::fabs(obstacle + free - 1.0) < 1e-9);
        // the polygons' own areas agree with their triangles
        double poly = 0;
        for (const Polygon& p : m.geometry.obstacles) poly += polygon_area(p);
        CHECK(std::fabs(poly - obstacle) < 1e-9);
        CHECK(free > 0.05);
      }
    }
  }
}

TEST_CASE("maze: a perfect 7 x 7 grid maze whose open cell walls form a spanning tree", "[maps][generators]") {
  for (uint64_t seed = 0; seed < 6; ++seed) {
    INFO("seed " << seed);
    const Map m = generate_map("maze", seed, kComplex);
    const int n = 7;
    CHECK(m.geometry.obstacles.size() == size_t((n - 1) * (n - 1)));  // one polygon per interior wall
    // cells are adjacent through a gap when the segment between their centres is free
    std::vector<int> parent(size_t(n * n));
    std::iota(parent.begin(), parent.end(), 0);
    std::function<int(int)> find = [&](int i) { return parent[size_t(i)] == i ? i : parent[size_t(i)] = find(parent[size_t(i)]); };
    int passages = 0, cycles = 0;
    auto centre = [&](int x, int y) { return Vec2{float((x + 0.5) / n), float((y + 0.5) / n)}; };
    for (int y = 0; y < n; ++y)
      for (int x = 0; x < n; ++x)
        for (int d = 0; d < 2; ++d) {
          const int nx = x + (d == 0), ny = y + (d == 1);
          if (nx >= n || ny >= n) continue;
          if (!segment_is_free(m, centre(x, y), centre(nx, ny))) continue;
          ++passages;
          const int a = find(y * n + x), b = find(ny * n + nx);
          if (a == b) ++cycles;
          parent[size_t(a)] = b;
        }
    CHECK(passages == n * n - 1);
    CHECK(cycles == 0);
    int roots = 0;
    for (int i = 0; i < n * n; ++i) roots += find(i) == i;
    CHECK(roots == 1);
    // and no wall is missing: every cell's interior is sealed except through gaps,
    // so the free space is one connected region
    CHECK(free_component_areas(m).size() == 1);
  }
}

TEST_CASE("city: axis-aligned rectangular blocks separated by a grid of streets", "[maps][generators]") {
  for (uint64_t seed = 0; seed < 6; ++seed) {
    INFO("seed " << seed);
    const Map m = generate_map("city", seed, kComplex);
    const std::vector<Polygon>& blocks = m.geometry.obstacles;
    CHECK(blocks.size() >= 8);
    struct Box {
      double x0, y0, x1, y1;
    };
    std::vector<Box> boxes;
    for (const Polygon& b : blocks) {
      CHECK(all_edges_axis_aligned(b));
      CHECK(b.holes.empty());
      Box box{1, 1, 0, 0};
      for (const Vec2d& p : b.outer) {
        box.x0 = std::min(box.x0, p.x), box.y0 = std::min(box.y0, p.y);
        box.x1 = std::max(box.x1, p.x), box.y1 = std::max(box.y1, p.y);
      }
      // a block fills most of its bounding rectangle
      CHECK(polygon_area(b) > 0.75 * (box.x1 - box.x0) * (box.y1 - box.y0));
      boxes.push_back(box);
    }
    // blocks are separated by streets of free space at least 6/256 wide
    for (size_t i = 0; i < boxes.size(); ++i)
      for (size_t j = i + 1; j < boxes.size(); ++j) {
        const double gx = std::max(boxes[i].x0 - boxes[j].x1, boxes[j].x0 - boxes[i].x1);
        const double gy = std::max(boxes[i].y0 - boxes[j].y1, boxes[j].y0 - boxes[i].y1);
        CHECK(std::max(gx, gy) >= 6.0 / 256 - 1e-9);
      }
    // through streets: at least two interior free bands crossing D in each direction
    for (bool horizontal : {true, false}) {
      int interior = 0;
      for (const auto& r : free_line_runs(m, horizontal))
        if (r.first > 1 && r.second < 511) ++interior;
      CHECK(interior >= 2);
    }
    CHECK(free_component_areas(m).size() == 1);
  }
}

TEST_CASE("hex-forest: tree centres sit near a hexagonal lattice", "[maps][generators]") {
  for (uint64_t seed = 0; seed < 6; ++seed) {
    INFO("seed " << seed);
    const Map m = generate_map("hex-forest", seed, kComplex);
    std::vector<Vec2d> c;
    for (const Polygon& p : m.geometry.obstacles) {
      const Vec2d q = ring_centroid(p.outer);
      if (q.x > 0.1 && q.x < 0.9 && q.y > 0.1 && q.y < 0.9) c.push_back(q);
    }
    REQUIRE(c.size() >= 5);
    // the spacing: median nearest-neighbour distance
    std::vector<double> nn;
    for (size_t i = 0; i < c.size(); ++i) {
      double best = 1e9;
      for (size_t j = 0; j < c.size(); ++j)
        if (i != j) best = std::min(best, std::sqrt(norm2(c[i] - c[j])));
      nn.push_back(best);
    }
    std::vector<double> sorted = nn;
    std::sort(sorted.begin(), sorted.end());
    const double a = sorted[sorted.size() / 2];
    CHECK(a > 0.2);
    CHECK(a < 0.38);
    // neighbours at about the spacing point along six directions 60 degrees
    // apart: the mean of exp(6 i theta) over neighbour pairs has length near 1
    // (a random scatter gives about 1 / sqrt(pairs))
    double sx = 0, sy = 0;
    int pairs = 0;
    for (size_t i = 0; i < c.size(); ++i)
      for (size_t j = i + 1; j < c.size(); ++j) {
        const Vec2d d = c[j] - c[i];
        const double len = std::sqrt(norm2(d));
        if (len > 1.3 * a) continue;
        CHECK(len > 0.6 * a);
        const double t = 6 * std::atan2(d.y, d.x);
        sx += std::cos(t);
        sy += std::sin(t);
        ++pairs;
      }
    REQUIRE(pairs >= 4);
    CHECK(std::sqrt(sx * sx + sy * sy) / pairs > 0.6);
  }
}

TEST_CASE("dungeon: a few large obstacles, the rock holed by rooms joined by corridors", "[maps][generators]") {
  for (uint64_t seed = 0; seed < 6; ++seed) {
    INFO("seed " << seed);
    const Map m = generate_map("dungeon", seed, kComplex);
    const std::vector<Polygon>& obs = m.geometry.obstacles;
    CHECK(obs.size() >= 1);
    CHECK(obs.size() <= 8);
    size_t largest = 0;
    for (size_t i = 1; i < obs.size(); ++i)
      if (polygon_area(obs[i]) > polygon_area(obs[largest])) largest = i;
    CHECK(polygon_area(obs[largest]) > 0.35);  // the rock
    CHECK(obs[largest].holes.size() >= 1);     // holed by the carved network
    for (const Polygon& p : obs) CHECK(all_edges_axis_aligned(p));
    // the carved network is one region (rooms joined by corridors) holding
    // nearly all the free space; sealed vaults are the small rest
    const std::vector<double> comp = free_component_areas(m);
    double total = 0;
    for (double a : comp) total += a;
    CHECK(comp[0] > 0.8 * total);
    // and it is a hole of the rock: some hole of the largest polygon has its area
    double best_hole = 0;
    for (const Ring& h : obs[largest].holes) best_hole = std::max(best_hole, -ring_signed_area(h));
    CHECK(best_hole >= comp[0] - 1e-9);
    // rooms: the network is far more than a corridor (corridors are 2/64 wide)
    CHECK(comp[0] > 0.1);
  }
}

TEST_CASE("office: thin walls broken by door gaps, rooms reachable along corridors", "[maps][generators]") {
  for (uint64_t seed = 0; seed < 6; ++seed) {
    INFO("seed " << seed);
    const Map m = generate_map("office", seed, kComplex);
    const std::vector<Polygon>& walls = m.geometry.obstacles;
    CHECK(walls.size() >= 8);
    for (const Polygon& w : walls) {
      CHECK(all_edges_axis_aligned(w));
      // mean thickness 2 A / P of a thin wall
      CHECK(2 * polygon_area(w) / polygon_perimeter(w) < 0.012);
    }
    // every room is reachable: the free space is one region
    CHECK(free_component_areas(m).size() == 1);
    // a corridor crosses the floor
    CHECK((has_free_band(m, true, 0.035, 0, 1) || has_free_band(m, false, 0.035, 0, 1)));
    // door gaps: walls end across a gap of a door's width from another wall
    int doors = 0;
    for (size_t i = 0; i < walls.size(); ++i)
      for (size_t j = i + 1; j < walls.size(); ++j) {
        const double d = ring_distance(walls[i].outer, walls[j].outer);
        if (d > 0.03 && d < 0.05) ++doors;
      }
    CHECK(doors >= 4);
  }
}

TEST_CASE("forest: convex and star-shaped trees of mixed size, with clearings", "[maps][generators]") {
  int convex = 0, star = 0;
  for (uint64_t seed = 0; seed < 8; ++seed) {
    INFO("seed " << seed);
    const Map m = generate_map("forest", seed, kComplex);
    CHECK(m.geometry.obstacles.size() >= 3);
    double amin = 1, amax = 0;
    for (const Polygon& p : m.geometry.obstacles) {
      CHECK(p.holes.empty());
      const double a = polygon_area(p);
      amin = std::min(amin, a);
      amax = std::max(amax, a);
      bool inside = true;
      for (const Vec2d& v : p.outer) inside = inside && v.x > 0 && v.x < 1 && v.y > 0 && v.y < 1;
      if (!inside) continue;  // clipped by the edge of D
      // star-shaped about its centroid: every edge sees it on the left
      const Vec2d c = ring_centroid(p.outer);
      bool is_star = true, is_convex = true;
      const size_t n = p.outer.size();
      for (size_t i = 0; i < n; ++i) {
        const Vec2d a0 = p.outer[i], a1 = p.outer[(i + 1) % n], a2 = p.outer[(i + 2) % n];
        is_star = is_star && cross(a1 - a0, c - a0) > 0;
        is_convex = is_convex && cross(a1 - a0, a2 - a1) > 0;
      }
      CHECK(is_star);
      convex += is_convex;
      star += !is_convex;
    }
    CHECK(amax > 4 * amin);  // mixed sizes
    // a clearing: some point of D lies 0.09 or more from every tree
    bool clearing = false;
    for (int i = 2; i <= 38 && !clearing; ++i)
      for (int j = 2; j <= 38 && !clearing; ++j) {
        const Vec2d q{i / 40.0, j / 40.0};
        double best = 1e9;
        bool in_tree = false;
        for (const Polygon& p : m.geometry.obstacles) {
          for (size_t k = 0; k < p.outer.size(); ++k)
            best = std::min(best, point_segment_distance(q, p.outer[k], p.outer[(k + 1) % p.outer.size()]));
        }
        for (const Triangle& t : m.geometry.obstacle_triangles)
          in_tree = in_tree || point_in_triangle(Vec2{float(q.x), float(q.y)}, t.a, t.b, t.c);
        clearing = !in_tree && best >= 0.09;
      }
    CHECK(clearing);
  }
  CHECK(convex >= 5);
  CHECK(star >= 5);
}

TEST_CASE("ruins: many thin broken wall fragments with narrow gaps", "[maps][generators]") {
  for (uint64_t seed = 0; seed < 6; ++seed) {
    INFO("seed " << seed);
    const Map m = generate_map("ruins", seed, kComplex);
    const std::vector<Polygon>& obs = m.geometry.obstacles;
    CHECK(obs.size() >= 6);
    // a fragment is long for its thickness (mean thickness 2 A / P)
    int thin = 0;
    for (const Polygon& p : obs) {
      double x0 = 1, y0 = 1, x1 = 0, y1 = 0;
      for (const Vec2d& v : p.outer) x0 = std::min(x0, v.x), y0 = std::min(y0, v.y), x1 = std::max(x1, v.x), y1 = std::max(y1, v.y);
      const double thickness = 2 * polygon_area(p) / polygon_perimeter(p);
      thin += thickness < 0.02 && std::hypot(x1 - x0, y1 - y0) > 5 * thickness;
    }
    CHECK(thin >= int(0.6 * obs.size()));
    int narrow = 0;
    for (size_t i = 0; i < obs.size(); ++i)
      for (size_t j = i + 1; j < obs.size(); ++j)
        if (ring_distance(obs[i].outer, obs[j].outer) < 0.06) ++narrow;
    CHECK(narrow >= 2);
  }
}

TEST_CASE("teotihuacan: stepped pyramids of nested tiers along a free avenue", "[maps][generators]") {
  for (uint64_t seed = 0; seed < 6; ++seed) {
    INFO("seed " << seed);
    const Map m = generate_map("teotihuacan", seed, kComplex);
    const std::vector<Polygon>& obs = m.geometry.obstacles;
    CHECK(obs.size() >= 20);
    for (const Polygon& p : obs) CHECK(all_edges_axis_aligned(p));
    // stepped: a tier is a ring whose hole is exactly the outline of the tier above
    auto same_ring = [](Ring a, Ring b) {
      auto less = [](Vec2d p, Vec2d q) { return p.x < q.x || (p.x == q.x && p.y < q.y); };
      std::sort(a.begin(), a.end(), less);
      std::sort(b.begin(), b.end(), less);
      return a == b;
    };
    int nested = 0;
    for (const Polygon& p : obs)
      for (const Ring& h : p.holes)
        for (const Polygon& q : obs)
          if (&q != &p && same_ring(h, q.outer)) ++nested;
    CHECK(nested >= 3);
    // the avenue: a band at least 0.05 wide, free from one edge of D for 0.6 of its length
    bool avenue = false;
    for (bool horizontal : {true, false}) {
      avenue = avenue || has_free_band(m, horizontal, 0.05, 0.0, 0.6) || has_free_band(m, horizontal, 0.05, 0.4, 1.0);
    }
    CHECK(avenue);
    // lined with structures: many polygons lie within 0.05 of the avenue's edges
    // (checked coarsely: the map is dense in triangles)
    CHECK(m.geometry.obstacle_triangles.size() > 300);
  }
}

TEST_CASE("a 20-map coarse check of the paper's Table 3 means at the complex budget", "[maps][generators]") {
  struct Row {
    const char* name;
    double obstacle, free, polygons;
  };
  const Row rows[] = {{"forest", 109.3, 109.7, 8.9},     {"ruins", 183.5, 200.8, 13.7},
                      {"hex-forest", 51.0, 85.5, 9.5},   {"dungeon", 123.7, 69.1, 4.5},
                      {"city", 125.2, 186.4, 11.6},      {"office", 341.6, 364.2, 17.4},
                      {"maze", 235.3, 155.4, 36.0},      {"teotihuacan", 707.4, 498.5, 38.7}};
  for (const Row& r : rows) {
    double o = 0, f = 0, p = 0;
    const int n = 20;
    for (uint64_t seed = 0; seed < uint64_t(n); ++seed) {
      const Map m = generate_map(r.name, seed, kComplex);
      o += double(m.geometry.obstacle_triangles.size()) / n;
      f += double(m.geometry.free_triangles.size()) / n;
      p += double(m.geometry.obstacles.size()) / n;
    }
    INFO(r.name << ": obstacle triangles " << o << ", free triangles " << f << ", polygons " << p);
    // the targets are 25% / 35% / 25% over 100 maps; 20 maps get a margin
    CHECK(std::fabs(o / r.obstacle - 1) < 0.3);
    CHECK(std::fabs(f / r.free - 1) < 0.4);
    CHECK(std::fabs(p / r.polygons - 1) < 0.3);
  }
}
