// Dispatch, budgets and retries for the eight families (generator_<family>.cpp).
// A family's layout is processed, then simplified or thinned until the
// processed map fits the budget; generate_polygons returns those processed
// polygons (valid raw input that make_map reproduces exactly), so
// make_map(generate_polygons(...)) always meets the budget. A layout that the
// pipeline rejects is redrawn with the next attempt counter of the family's
// Philox stream (RngStream{seed, family + 1}, RngPurpose::generator,
// a = attempt, b = block).
#include "maps/generators.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "maps/generator_util.h"

namespace hexnav {

namespace {

constexpr Budget kSimpleBudget{6, 10};
constexpr Budget kComplexBudget{64, 256};
// Largest P and T parse_budget accepts: far beyond any map the pipeline takes.
constexpr long long kMaxBudgetPolygons = 20000;
constexpr long long kMaxBudgetTriangles = 1000000;
// Layouts tried per (seed, budget) before generate_polygons gives up.
constexpr uint32_t kMaxAttempts = 24;
// Rounds of simplify / drop / re-process while fitting a layout to its budget.
constexpr int kMaxFitRounds = 24;

using FamilyFn = std::vector<Polygon> (*)(gen::GenContext&);

struct Family {
  const char* name;
  FamilyFn fn;
};

const Family kFamilies[] = {
    {"forest", gen::generate_forest},   {"ruins", gen::generate_ruins},
    {"hex-forest", gen::generate_hex_forest}, {"dungeon", gen::generate_dungeon},
    {"city", gen::generate_city},       {"office", gen::generate_office},
    {"maze", gen::generate_maze},       {"teotihuacan", gen::generate_teotihuacan},
    // test families after the paper's eight: generated and trained on when
    // named, never listed by generator_names() (statistics, OOD splits)
    {"wall-gap", gen::generate_wall_gap},
};
constexpr size_t kPaperFamilies = 8;

int family_index(const std::string& name) {
  for (size_t i = 0; i < sizeof(kFamilies) / sizeof(kFamilies[0]); ++i)
    if (name == kFamilies[i].name) return int(i);
  return -1;
}

std::string known_names() {
  std::string s;
  for (const Family& f : kFamilies) s += (s.empty() ? "" : ", ") + std::string(f.name);
  return s;
}

bool parse_positive(const std::string& text, long long limit, long long& value) {
  if (text.empty() || text.size() > 9) return false;
  value = 0;
  for (char ch : text) {
    if (ch < '0' || ch > '9') return false;
    value = value * 10 + (ch - '0');
  }
  return value >= 1 && value <= limit;
}

int triangles_of(const Polygon& p) {
  size_t v = p.outer.size();
  for (const Ring& h : p.holes) v += h.size();
  return int(v + 2 * p.holes.size()) - 2;
}

// Closed segments [p, q] and [a, b] share a point.
bool segments_meet(Vec2d p, Vec2d q, Vec2d a, Vec2d b) {
  auto orient = [](Vec2d u, Vec2d v, Vec2d w) {
    const double x = cross(v - u, w - u);
    return (x > 0) - (x < 0);
  };
  auto within = [](Vec2d t, Vec2d u, Vec2d v) {
    return std::min(u.x, v.x) <= t.x && t.x <= std::max(u.x, v.x) && std::min(u.y, v.y) <= t.y &&
           t.y <= std::max(u.y, v.y);
  };
  const int o1 = orient(p, q, a), o2 = orient(p, q, b), o3 = orient(a, b, p), o4 = orient(a, b, q);
  if (o1 * o2 < 0 && o3 * o4 < 0) return true;
  return (o1 == 0 && within(a, p, q)) || (o2 == 0 && within(b, p, q)) || (o3 == 0 && within(p, a, b)) ||
         (o4 == 0 && within(q, a, b));
}

// Removes the vertex whose triangle with its neighbours is smallest (over
// all rings of the polygon) while the rings stay simple and apart; false if
// no vertex can go.
bool remove_one_vertex(Polygon& poly) {
  std::vector<Ring*> rings{&poly.outer};
  for (Ring& h : poly.holes) rings.push_back(&h);
  struct Candidate {
    double area;
    size_t ring, vertex;
  };
  std::vector<Candidate> cand;
  for (size_t r = 0; r < rings.size(); ++r) {
    const Ring& ring = *rings[r];
    const size_t n = ring.size();
    if (n <= 3) continue;
    for (size_t i = 0; i < n; ++i) {
      const Vec2d a = ring[(i + n - 1) % n], b = ring[i], c = ring[(i + 1) % n];
      cand.push_back({std::fabs(cross(b - a, c - a)), r, i});
    }
  }
  std::sort(cand.begin(), cand.end(), [](const Candidate& x, const Candidate& y) {
    return x.area != y.area ? x.area < y.area : x.ring != y.ring ? x.ring < y.ring : x.vertex < y.vertex;
  });
  for (const Candidate& c : cand) {
    Ring trial = *rings[c.ring];
    trial.erase(trial.begin() + long(c.vertex));
    if (!gen::ring_is_simple(trial)) continue;
    const double a0 = gen::ring_area(*rings[c.ring]), a1 = gen::ring_area(trial);
    if ((a0 > 0) != (a1 > 0) || a1 == 0) continue;
    // the new edge must cross no other ring, holes stay inside the outer ring
    const size_t n = trial.size();
    const Vec2d e0 = trial[(c.vertex + n - 1) % n], e1 = trial[c.vertex % n];
    bool clear = true;
    for (size_t r = 0; r < rings.size() && clear; ++r) {
      if (r == c.ring) continue;
      const Ring& other = *rings[r];
      for (size_t k = 0; k < other.size() && clear; ++k)
        if (segments_meet(e0, e1, other[k], other[(k + 1) % other.size()])) clear = false;
      if (clear) {
        if (c.ring == 0) {
          if (!gen::point_in_ring(trial, other[0])) clear = false;
        } else if (!gen::point_in_ring(*rings[0], trial[0])) {
          clear = false;
        }
      }
    }
    if (!clear) continue;
    *rings[c.ring] = trial;
    return true;
  }
  return false;
}

// Simplifies `poly` until it triangulates into at most `max_triangles`
// triangles: vertices first (smallest triangle first), then the smallest
// holes are filled. Returns false when nothing fits (the polygon is dropped).
bool simplify_to(Polygon& poly, int max_triangles) {
  while (triangles_of(poly) > max_triangles) {
    if (remove_one_vertex(poly)) continue;
    if (poly.holes.empty()) return false;
    size_t smallest = 0;
    for (size_t h = 1; h < poly.holes.size(); ++h)
      if (std::fabs(gen::ring_area(poly.holes[h])) < std::fabs(gen::ring_area(poly.holes[smallest])))
        smallest = h;
    poly.holes.erase(poly.holes.begin() + long(smallest));
  }
  return true;
}

std::vector<int> triangles_per_obstacle(const ProcessedGeometry& g) {
  std::vector<int> n(g.obstacles.size(), 0);
  for (int32_t o : g.obstacle_of_triangle) ++n[size_t(o)];
  return n;
}

bool within_budget(const ProcessedGeometry& g, const Budget& budget) {
  if (int(g.obstacles.size()) > budget.polygons) return false;
  for (int n : triangles_per_obstacle(g))
    if (n > budget.triangles_per_polygon) return false;
  return true;
}

// Processes the raw layout and simplifies or drops polygons until the
// processed map respects the budget; returns the processed polygons (valid
// raw input that make_map reproduces).
std::vector<Polygon> fit_to_budget(std::vector<Polygon> polys, const Budget& budget,
                                   const std::string& where) {
  for (int round = 0; round < kMaxFitRounds; ++round) {
    ProcessedGeometry g = process_obstacles(polys, where);
    if (within_budget(g, budget)) return g.obstacles;
    const std::vector<int> tris = triangles_per_obstacle(g);
    std::vector<Polygon> next;
    std::vector<double> area;
    for (size_t i = 0; i < g.obstacles.size(); ++i) {
      Polygon p = g.obstacles[i];
      if (tris[i] > budget.triangles_per_polygon && !simplify_to(p, budget.triangles_per_polygon)) continue;
      double a = std::fabs(gen::ring_area(p.outer));
      for (const Ring& h : p.holes) a -= std::fabs(gen::ring_area(h));
      next.push_back(std::move(p));
      area.push_back(a);
    }
    if (int(next.size()) > budget.polygons) {
      // keep the largest polygons, in their order
      std::vector<size_t> order(next.size());
      for (size_t i = 0; i < order.size(); ++i) order[i] = i;
      std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return area[a] > area[b]; });
      std::vector<char> keep(next.size(), 0);
      for (int k = 0; k < budget.polygons; ++k) keep[order[size_t(k)]] = 1;
      std::vector<Polygon> kept;
      for (size_t i = 0; i < next.size(); ++i)
        if (keep[i]) kept.push_back(std::move(next[i]));
      next = std::move(kept);
    }
    if (next.empty()) throw Error(where + ": nothing of the layout fits the budget");
    polys = std::move(next);
  }
  throw Error(where + ": the layout did not fit the budget after " + std::to_string(kMaxFitRounds) +
              " rounds");
}

std::string make_where(const std::string& name, uint64_t seed, const Budget& budget) {
  return "generator " + name + " seed " + std::to_string(seed) + " budget " + budget_name(budget);
}

std::string make_meta(const std::string& name, uint64_t seed, const Budget& budget) {
  nlohmann::json meta;
  meta["generator"] = name;
  meta["seed"] = seed;
  meta["budget"] = budget_name(budget);
  return meta.dump();
}

// One accepted layout: the processed polygons and the map make_map built of them.
struct Generated {
  std::vector<Polygon> polygons;
  Map map;
};

Generated generate_checked(const std::string& name, uint64_t seed, const Budget& budget) {
  const int f = family_index(name);
  if (f < 0) throw Error("unknown generator \"" + name + "\" (known: " + known_names() + ")");
  if (budget.polygons < 1 || budget.triangles_per_polygon < 1)
    throw Error("generator " + name + ": budget " + budget_name(budget) + " needs P, T >= 1");
  const std::string where = make_where(name, seed, budget);
  std::string last_error;
  for (uint32_t attempt = 0; attempt < kMaxAttempts; ++attempt) {
    gen::GenContext ctx{seed, budget, gen::GenRng(seed, uint32_t(f + 1), attempt)};
    try {
      std::vector<Polygon> raw = kFamilies[f].fn(ctx);
      if (raw.empty()) throw Error(where + ": empty layout");
      std::vector<Polygon> fitted = fit_to_budget(std::move(raw), budget, where);
      Map map = make_map(fitted, where, make_meta(name, seed, budget));
      if (!within_budget(map.geometry, budget)) throw Error(where + ": processed map exceeds the budget");
      return {std::move(fitted), std::move(map)};
    } catch (const std::exception& e) {
      // a layout the pipeline rejects (or cannot fit) is redrawn
      last_error = e.what();
    }
  }
  throw Error(where + ": no valid layout in " + std::to_string(kMaxAttempts) + " attempts (last: " +
              last_error + ")");
}

}  // namespace

Budget parse_budget(const std::string& text) {
  if (text == "simple") return kSimpleBudget;
  if (text == "complex") return kComplexBudget;
  const size_t x = text.find('x');
  long long p = 0, t = 0;
  if (x == std::string::npos || !parse_positive(text.substr(0, x), kMaxBudgetPolygons, p) ||
      !parse_positive(text.substr(x + 1), kMaxBudgetTriangles, t)) {
    throw Error("budget \"" + text + "\": expected simple, complex or PxT with integers 1 <= P <= " +
                std::to_string(kMaxBudgetPolygons) + " and 1 <= T <= " + std::to_string(kMaxBudgetTriangles) +
                " (e.g. 64x256)");
  }
  return Budget{int(p), int(t)};
}

std::string budget_name(const Budget& budget) {
  if (budget.polygons == kSimpleBudget.polygons && budget.triangles_per_polygon == kSimpleBudget.triangles_per_polygon)
    return "simple";
  if (budget.polygons == kComplexBudget.polygons &&
      budget.triangles_per_polygon == kComplexBudget.triangles_per_polygon)
    return "complex";
  return std::to_string(budget.polygons) + "x" + std::to_string(budget.triangles_per_polygon);
}

const std::vector<std::string>& generator_names() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> v;
    for (size_t i = 0; i < kPaperFamilies; ++i) v.push_back(kFamilies[i].name);
    return v;
  }();
  return names;
}

const std::vector<std::string>& test_generator_names() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> v;
    for (size_t i = kPaperFamilies; i < sizeof(kFamilies) / sizeof(kFamilies[0]); ++i) v.push_back(kFamilies[i].name);
    return v;
  }();
  return names;
}

bool is_generator(const std::string& name) { return family_index(name) >= 0; }

std::vector<Polygon> generate_polygons(const std::string& name, uint64_t seed, const Budget& budget) {
  return generate_checked(name, seed, budget).polygons;
}

Map generate_map(const std::string& name, uint64_t seed, const Budget& budget) {
  return generate_checked(name, seed, budget).map;
}

}  // namespace hexnav
