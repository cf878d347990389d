// The CPU observation builders agree bit for bit with a deliberately simple
// scalar reading of DESIGN section 3, written here without the shared
// headers (core/hex.h, obs/features.h, core/predicates.h): no culling grid,
// no bucketing, full sorts, brute-force distances. The reference repeats the
// float operations in the order the shared formulas use (the order is part
// of the contract between the CPU and CUDA backends), so every output is
// compared exactly (memcmp), padding included.
//
// The reference only uses the map's raw triangles: it recomputes areas and
// centroids itself, so it also checks prepare_map's packed values.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "core/error.h"
#include "maps/map_view.h"
#include "maps/generators.h"
#include "maps/prepared.h"
#include "obs/cpu_obs.h"

using namespace hexnav;

namespace ref {

// ------------------------------------------------------------ reference math

const float kSqrt3 = float(1.7320508075688772);

struct Frame {
  float ox, oy, c, s, length;
};

Frame frame_of(float px, float py, float gx, float gy) {
  const float dx = gx - px, dy = gy - py;
  const float L = std::sqrt(dx * dx + dy * dy);
  return {px, py, dx / L, dy / L, L};
}

// p_ego = R^T (p - x)
void ego(const Frame& f, float x, float y, float* ex, float* ey) {
  const float dx = x - f.ox, dy = y - f.oy;
  *ex = f.c * dx + f.s * dy;
  *ey = f.c * dy - f.s * dx;
}

struct Cell {
  int q, r;
};

// pointy-top lattice, cube rounding (ties to even, then the larger residual wins)
Cell cell_of(float x, float y, float s) {
  const float qf = (x / kSqrt3 - y / 3.0f) / s;
  const float rf = (2.0f * y / 3.0f) / s;
  const float sf = -qf - rf;
  float q = std::rint(qf), r = std::rint(rf), t = std::rint(sf);
  const float dq = std::fabs(q - qf), dr = std::fabs(r - rf), dt = std::fabs(t - sf);
  if (dq > dr && dq > dt) {
    q = -r - t;
  } else if (dr > dt) {
    r = -q - t;
  }
  return {int(q), int(r)};
}

int distance(Cell h) { return (std::abs(h.q) + std::abs(h.r) + std::abs(h.q + h.r)) / 2; }

void center(Cell h, float s, float* x, float* y) {
  *x = kSqrt3 * s * (float(h.q) + 0.5f * float(h.r));
  *y = 1.5f * s * float(h.r);
}

struct Tri {
  float ax, ay, bx, by, cx, cy;
  float area, gx, gy;  // signed area, centroid (world)
};

std::vector<Tri> triangles_of(const std::vector<Triangle>& tris) {
  std::vector<Tri> out;
  for (const Triangle& t : tris) {
    Tri r{t.a.x, t.a.y, t.b.x, t.b.y, t.c.x, t.c.y, 0, 0, 0};
    r.area = 0.5f * ((r.bx - r.ax) * (r.cy - r.ay) - (r.by - r.ay) * (r.cx - r.ax));
    r.gx = ((r.ax + r.bx) + r.cx) / 3.0f;
    r.gy = ((r.ay + r.by) + r.cy) / 3.0f;
    out.push_back(r);
  }
  return out;
}

float length(float x0, float y0, float x1, float y1) {
  const float dx = x1 - x0, dy = y1 - y0;
  return std::sqrt(dx * dx + dy * dy);
}

// 12 features relative to origin (ox, oy) of the ego frame, divided by s
void features(const Frame& f, const Tri& t, float ecx, float ecy, float ox, float oy, float s, float* out) {
  float ax, ay, bx, by, cx, cy;
  ego(f, t.ax, t.ay, &ax, &ay);
  ego(f, t.bx, t.by, &bx, &by);
  ego(f, t.cx, t.cy, &cx, &cy);
  const float v[12] = {(ax - ox) / s, (ay - oy) / s, (bx - ox) / s,      (by - oy) / s,
                       (cx - ox) / s, (cy - oy) / s, (ecx - ox) / s,     (ecy - oy) / s,
                       length(ax, ay, bx, by) / s,   length(bx, by, cx, cy) / s,
                       length(cx, cy, ax, ay) / s,   t.area / (s * s)};
  std::copy(v, v + 12, out);
}

void nav(const Frame& f, float gx, float gy, float scale, float* out) {
  float ex, ey;
  ego(f, gx, gy, &ex, &ey);
  const float v[7] = {f.c, f.s, f.ox, f.oy, ex / scale, ey / scale, f.length / scale};
  std::copy(v, v + 7, out);
}

// ------------------------------------------------------------------- HEX

struct HexOut {
  std::vector<float> E, centers, nav;
  std::vector<uint8_t> tri_mask, cell_mask;
};

HexOut hex(const std::vector<Tri>& tris, float px, float py, float gx, float gy, const HexConfig& c) {
  const int M = c.M, K = c.K_cell;
  const float s = c.s;
  HexOut o;
  o.E.assign(std::size_t(M) * K * 12, 0.0f);
  o.tri_mask.assign(std::size_t(M) * K, 0);
  o.centers.assign(std::size_t(M) * 2, 0.0f);
  o.cell_mask.assign(std::size_t(M), 0);
  o.nav.assign(7, 0.0f);
  const Frame f = frame_of(px, py, gx, gy);

  struct Member {
    int index;
    float ex, ey;
  };
  struct Occupied {
    Cell cell;
    std::vector<Member> members;
  };
  std::vector<Occupied> cells;
  for (int i = 0; i < int(tris.size()); ++i) {
    float ex, ey;
    ego(f, tris[i].gx, tris[i].gy, &ex, &ey);
    const Cell h = cell_of(ex, ey, s);
    if (distance(h) > c.R) continue;
    auto it = std::find_if(cells.begin(), cells.end(),
                           [&](const Occupied& o2) { return o2.cell.q == h.q && o2.cell.r == h.r; });
    if (it == cells.end()) {
      cells.push_back({h, {}});
      it = cells.end() - 1;
    }
    it->members.push_back({i, ex, ey});
  }
  std::sort(cells.begin(), cells.end(), [](const Occupied& a, const Occupied& b) {
    const int ka = a.cell.q * a.cell.q + a.cell.q * a.cell.r + a.cell.r * a.cell.r;
    const int kb = b.cell.q * b.cell.q + b.cell.q * b.cell.r + b.cell.r * b.cell.r;
    if (ka != kb) return ka < kb;
    if (a.cell.r != b.cell.r) return a.cell.r < b.cell.r;
    return a.cell.q < b.cell.q;
  });
  for (int m = 0; m < int(cells.size()) && m < M; ++m) {
    std::vector<Member>& mem = cells[m].members;
    std::sort(mem.begin(), mem.end(), [&](const Member& a, const Member& b) {
      if (tris[a.index].area != tris[b.index].area) return tris[a.index].area > tris[b.index].area;
      return a.index < b.index;
    });
    float ox, oy;
    center(cells[m].cell, s, &ox, &oy);
    for (int k = 0; k < int(mem.size()) && k < K; ++k) {
      features(f, tris[mem[k].index], mem[k].ex, mem[k].ey, ox, oy, s, &o.E[(std::size_t(m) * K + k) * 12]);
      o.tri_mask[std::size_t(m) * K + k] = 1;
    }
    o.centers[2 * m] = ox / s;
    o.centers[2 * m + 1] = oy / s;
    o.cell_mask[m] = 1;
  }
  nav(f, gx, gy, s, o.nav.data());
  return o;
}

// ------------------------------------------------------------------ TRIS

struct TrisOut {
  std::vector<float> T, nav;
  std::vector<uint8_t> mask;
};

TrisOut tris_obs(const std::vector<Tri>& tris, float px, float py, float gx, float gy, const TrisConfig& c) {
  TrisOut o;
  o.T.assign(std::size_t(c.n_max) * 12, 0.0f);
  o.mask.assign(std::size_t(c.n_max), 0);
  o.nav.assign(7, 0.0f);
  const Frame f = frame_of(px, py, gx, gy);
  std::vector<std::pair<float, int>> order;
  for (int i = 0; i < int(tris.size()); ++i) {
    const float dx = tris[i].gx - px, dy = tris[i].gy - py;
    order.push_back({dx * dx + dy * dy, i});
  }
  std::sort(order.begin(), order.end());  // distance, then index
  for (int k = 0; k < int(order.size()) && k < c.n_max; ++k) {
    const Tri& t = tris[order[k].second];
    float ex, ey;
    ego(f, t.gx, t.gy, &ex, &ey);
    features(f, t, ex, ey, 0.0f, 0.0f, c.s, &o.T[std::size_t(k) * 12]);
    o.mask[k] = 1;
  }
  nav(f, gx, gy, c.s, o.nav.data());
  return o;
}

// ---------------------------------------------------------------- RASTER

double orient(double ax, double ay, double bx, double by, double px, double py) {
  return (bx - ax) * (py - ay) - (by - ay) * (px - ax);
}

// closed, counter-clockwise, non-degenerate triangle
bool inside(const Tri& t, float px, float py) {
  return orient(t.ax, t.ay, t.bx, t.by, px, py) >= 0 && orient(t.bx, t.by, t.cx, t.cy, px, py) >= 0 &&
         orient(t.cx, t.cy, t.ax, t.ay, px, py) >= 0;
}

double segment_distance2(float px, float py, float ax, float ay, float bx, float by) {
  const double ux = double(bx) - double(ax), uy = double(by) - double(ay);
  const double wx = double(px) - double(ax), wy = double(py) - double(ay);
  const double uu = ux * ux + uy * uy;
  double t = uu > 0 ? (wx * ux + wy * uy) / uu : 0.0;
  t = std::min(1.0, std::max(0.0, t));
  const double dx = wx - t * ux, dy = wy - t * uy;
  return dx * dx + dy * dy;
}

// Distance to the nearest triangle; triangles whose bounding box is 0.2 or
// more away are skipped, since the SDF channel clips at 0.1 (a speed-up only:
// the value is the same).
double distance_to(const std::vector<Tri>& tris, float px, float py) {
  double best = std::numeric_limits<double>::infinity();
  for (const Tri& t : tris) {
    if (std::min({t.ax, t.bx, t.cx}) > px + 0.2f || std::max({t.ax, t.bx, t.cx}) < px - 0.2f ||
        std::min({t.ay, t.by, t.cy}) > py + 0.2f || std::max({t.ay, t.by, t.cy}) < py - 0.2f) {
      continue;
    }
    if (inside(t, px, py)) return 0.0;
    best = std::min({best, std::sqrt(segment_distance2(px, py, t.ax, t.ay, t.bx, t.by)),
                     std::sqrt(segment_distance2(px, py, t.bx, t.by, t.cx, t.cy)),
                     std::sqrt(segment_distance2(px, py, t.cx, t.cy, t.ax, t.ay))});
  }
  return best;
}

struct Sample {
  float occupancy, sdf;
};

// Occupancy and SDF value at p in D: the signed distance in double (to
// obstacles or the border in free space, minus the distance to free space
// inside obstacles), rounded once to float, / 0.1, clipped.
Sample sample(const std::vector<Tri>& obstacles, const std::vector<Tri>& free, float px, float py) {
  bool occupied = false;
  for (const Tri& t : obstacles) {
    const bool in_box = std::min({t.ax, t.bx, t.cx}) <= px && px <= std::max({t.ax, t.bx, t.cx}) &&
                        std::min({t.ay, t.by, t.cy}) <= py && py <= std::max({t.ay, t.by, t.cy});
    occupied = occupied || (in_box && inside(t, px, py));
  }
  double d;
  if (occupied) {
    d = -distance_to(free, px, py);
  } else {
    const double border = std::min({double(px), 1.0 - double(px), double(py), 1.0 - double(py)});
    d = std::min(distance_to(obstacles, px, py), border);
  }
  d += 0.0;  // +0 on a boundary
  const float v = float(d) / 0.1f;
  return {occupied ? 1.0f : 0.0f, v < -1.0f ? -1.0f : (v > 1.0f ? 1.0f : v)};
}

// An n x n grid of centre samples, filled on first use.
struct LazyGrid {
  const std::vector<Tri>* obstacles;
  const std::vector<Tri>* free;
  int n;
  std::vector<Sample> values;
  std::vector<bool> known;
  LazyGrid(const std::vector<Tri>& o, const std::vector<Tri>& f, int n_)
      : obstacles(&o), free(&f), n(n_), values(std::size_t(n_) * n_), known(std::size_t(n_) * n_, false) {}
  const Sample& at(int i, int j) {
    const std::size_t k = std::size_t(i) * n + j;
    if (!known[k]) {
      values[k] = sample(*obstacles, *free, (float(j) + 0.5f) / float(n), (float(i) + 0.5f) / float(n));
      known[k] = true;
    }
    return values[k];
  }
};

// Bilinear read, a + t (b - a) in each direction; outside D: `outside`.
float bilinear(LazyGrid& g, bool sdf, float x, float y, float outside) {
  if (!(x >= 0.0f && x <= 1.0f && y >= 0.0f && y <= 1.0f)) return outside;
  const int n = g.n;
  const float u = x * float(n) - 0.5f, v = y * float(n) - 0.5f;
  const float fu = std::floor(u), fv = std::floor(v);
  const float tu = u - fu, tv = v - fv;
  const auto clamp = [n](int k) { return std::min(n - 1, std::max(0, k)); };
  const int j0 = clamp(int(fu)), j1 = clamp(int(fu) + 1), i0 = clamp(int(fv)), i1 = clamp(int(fv) + 1);
  const auto val = [&](int i, int j) { return sdf ? g.at(i, j).sdf : g.at(i, j).occupancy; };
  const float top = val(i0, j0) + tu * (val(i0, j1) - val(i0, j0));
  const float bottom = val(i1, j0) + tu * (val(i1, j1) - val(i1, j0));
  return top + tv * (bottom - top);
}

float marker(float x, float y, float cx, float cy, float radius) {
  const float dx = x - cx, dy = y - cy;
  return dx * dx + dy * dy <= radius * radius ? 1.0f : 0.0f;
}

struct RasterOut {
  std::vector<float> global, local, nav;
};

RasterOut raster(LazyGrid& global_grid, LazyGrid& static_grid, float px, float py, float gx, float gy,
                 const RasterConfig& c, float epsilon) {
  const int G = c.G, P = c.P;
  RasterOut o;
  o.global.assign(std::size_t(4) * G * G, 0.0f);
  o.local.assign(std::size_t(4) * P * P, 0.0f);
  o.nav.assign(7, 0.0f);
  const Frame f = frame_of(px, py, gx, gy);
  const float rg = std::max(epsilon, 1.0f / float(G));
  for (int i = 0; i < G; ++i) {
    for (int j = 0; j < G; ++j) {
      const float x = (float(j) + 0.5f) / float(G), y = (float(i) + 0.5f) / float(G);
      const std::size_t k = std::size_t(i) * G + j, GG = std::size_t(G) * G;
      o.global[k] = global_grid.at(i, j).occupancy;
      o.global[GG + k] = global_grid.at(i, j).sdf;
      o.global[2 * GG + k] = marker(x, y, px, py, rg);
      o.global[3 * GG + k] = marker(x, y, gx, gy, rg);
    }
  }
  const float step = 2.0f * c.rho / float(P);
  const float rl = std::max(epsilon, step);
  float gex, gey;
  ego(f, gx, gy, &gex, &gey);
  for (int i = 0; i < P; ++i) {
    for (int j = 0; j < P; ++j) {
      const float ex = -c.rho + (float(j) + 0.5f) * step, ey = -c.rho + (float(i) + 0.5f) * step;
      const float wx = px + (f.c * ex - f.s * ey), wy = py + (f.s * ex + f.c * ey);
      const std::size_t k = std::size_t(i) * P + j, PP = std::size_t(P) * P;
      o.local[k] = bilinear(static_grid, false, wx, wy, 1.0f);
      o.local[PP + k] = bilinear(static_grid, true, wx, wy, -1.0f);
      o.local[2 * PP + k] = marker(ex, ey, 0.0f, 0.0f, rl);
      o.local[3 * PP + k] = marker(ex, ey, gex, gey, rl);
    }
  }
  nav(f, gx, gy, std::sqrt(2.0f) * c.rho, o.nav.data());
  return o;
}

}  // namespace ref

namespace {

// A map whose triangles tile D exactly without CGAL: a k x k lattice of
// squares (interior vertices jittered, or not, which makes many equal areas
// and centroid distances: the tie-breaks), each split in two; a random
// subset of squares are obstacles, in shuffled triangle order.
Map lattice_map(uint32_t seed, int k, float jitter, float obstacle_fraction) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f), coin(0.0f, 1.0f);
  std::vector<Vec2> v(std::size_t(k + 1) * (k + 1));
  for (int i = 0; i <= k; ++i) {
    for (int j = 0; j <= k; ++j) {
      Vec2 p{float(j) / float(k), float(i) / float(k)};
      if (i > 0 && i < k && j > 0 && j < k) {
        p.x += jitter * u(rng) / float(k);
        p.y += jitter * u(rng) / float(k);
      }
      v[std::size_t(i) * (k + 1) + j] = p;
    }
  }
  ProcessedGeometry g;
  for (int i = 0; i < k; ++i) {
    for (int j = 0; j < k; ++j) {
      const Vec2 a = v[std::size_t(i) * (k + 1) + j], b = v[std::size_t(i) * (k + 1) + j + 1];
      const Vec2 c = v[std::size_t(i + 1) * (k + 1) + j + 1], d = v[std::size_t(i + 1) * (k + 1) + j];
      const bool obstacle = coin(rng) < obstacle_fraction && !(i == 0 && j == 0) && !(i == k - 1 && j == k - 1);
      auto& out = obstacle ? g.obstacle_triangles : g.free_triangles;
      out.push_back(Triangle{a, b, c});
      out.push_back(Triangle{a, c, d});
    }
  }
  std::shuffle(g.obstacle_triangles.begin(), g.obstacle_triangles.end(), rng);
  g.obstacle_of_triangle.assign(g.obstacle_triangles.size(), 0);
  Map map;
  map.geometry = g;
  return map;
}

struct TestMap {
  std::string name;
  PreparedMap prepared;
  MapView view;
  std::vector<ref::Tri> obstacles, free;
};

std::vector<TestMap> test_maps() {
  std::vector<TestMap> maps;
  const auto add = [&](const std::string& name, const Map& map) {
    TestMap t;
    t.name = name;
    t.prepared = prepare_map(map);
    t.obstacles = ref::triangles_of(t.prepared.triangles);
    t.free = ref::triangles_of(t.prepared.free_triangles);
    maps.push_back(std::move(t));
  };
  add("lattice 12 regular", lattice_map(1, 12, 0.0f, 0.3f));
  add("lattice 20 jittered", lattice_map(2, 20, 0.35f, 0.35f));
  for (const std::string& family : generator_names()) {
    for (uint64_t seed : {0u, 1u}) {
      add(family + " seed " + std::to_string(seed), generate_map(family, seed, parse_budget("complex")));
    }
  }
  for (TestMap& t : maps) t.view = view_of(t.prepared);  // after the vector stops moving
  return maps;
}

const std::vector<TestMap>& shared_test_maps() {
  static const std::vector<TestMap> maps = test_maps();
  return maps;
}

struct State {
  Vec2 pos, goal;
};

// Uniform in D, now and then exactly on a vertex or centroid (ego centroid 0).
State random_state(std::mt19937& rng, const TestMap& t) {
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  for (;;) {
    State s{{u(rng), u(rng)}, {u(rng), u(rng)}};
    const int kind = int(rng() % 16);
    if (kind == 0 && !t.prepared.centroid.empty()) s.pos = t.prepared.centroid[rng() % t.prepared.centroid.size()];
    if (kind == 1 && !t.prepared.triangles.empty()) s.goal = t.prepared.triangles[rng() % t.prepared.triangles.size()].b;
    if (s.pos != s.goal) return s;
  }
}

template <class T>
bool same_bits(const std::vector<T>& expected, const T* actual) {
  return std::memcmp(expected.data(), actual, expected.size() * sizeof(T)) == 0;
}

// Index of the first sample the reference knows whose occupancy or SDF bits
// differ from the builder's grids; -1 if none.
long first_mismatch(const ref::LazyGrid& expected, const std::vector<float>& occupancy,
                    const std::vector<float>& sdf) {
  for (std::size_t k = 0; k < expected.values.size(); ++k) {
    if (!expected.known[k]) continue;
    if (std::memcmp(&expected.values[k].occupancy, &occupancy[k], 4) != 0 ||
        std::memcmp(&expected.values[k].sdf, &sdf[k], 4) != 0) {
      UNSCOPED_INFO("sample " << k << " (row " << k / expected.n << ", column " << k % expected.n
                              << "): expected occupancy " << expected.values[k].occupancy << ", sdf "
                              << expected.values[k].sdf << "; got " << occupancy[k] << ", " << sdf[k]);
      return long(k);
    }
  }
  return -1;
}

template <class T>
void fill_garbage(std::vector<T>& v) {
  std::memset(v.data(), 0xA5, v.size() * sizeof(T));
}

constexpr int kStates = 10000;

const HexConfig kHexConfigs[] = {
    {},                          // defaults: s 0.15, R 3, M 24, K 64
    {0.05f, 2, 5, 3},            // culling active, K and M binding
    {0.1f, 0, 1, 1},             // a single cell
    {0.3f, 5, 91, 8},            // every cell of a large ring
    {0.02f, 4, 61, 2},           // tiny cells
};

const TrisConfig kTrisConfigs[] = {{}, {1, 0.15f}, {7, 0.05f}, {64, 0.3f}};

}  // namespace

TEST_CASE("HEX observations agree bit for bit with the scalar reference on every family", "[obs]") {
  const auto& maps = shared_test_maps();
  std::mt19937 rng(12345);
  HexScratch scratch;
  for (int cfg = 0; cfg < int(std::size(kHexConfigs)); ++cfg) {
    const HexConfig& c = kHexConfigs[cfg];
    std::vector<float> E(std::size_t(c.M) * c.K_cell * 12), centers(std::size_t(c.M) * 2), nav(7);
    std::vector<uint8_t> tri_mask(std::size_t(c.M) * c.K_cell), cell_mask(std::size_t(c.M));
    fill_garbage(E), fill_garbage(centers), fill_garbage(nav), fill_garbage(tri_mask), fill_garbage(cell_mask);
    const int states = cfg == 0 ? kStates : kStates / 5;
    for (int k = 0; k < states; ++k) {
      const TestMap& t = maps[std::size_t(k) % maps.size()];
      const State st = random_state(rng, t);
      CAPTURE(cfg, t.name, st.pos.x, st.pos.y, st.goal.x, st.goal.y);
      build_hex_observation(t.view, st.pos, st.goal, c, scratch, E.data(), tri_mask.data(), centers.data(),
                            cell_mask.data(), nav.data());
      const ref::HexOut r = ref::hex(t.obstacles, st.pos.x, st.pos.y, st.goal.x, st.goal.y, c);
      REQUIRE(same_bits(r.cell_mask, cell_mask.data()));
      REQUIRE(same_bits(r.centers, centers.data()));
      REQUIRE(same_bits(r.tri_mask, tri_mask.data()));
      REQUIRE(same_bits(r.E, E.data()));
      REQUIRE(same_bits(r.nav, nav.data()));
    }
  }
}

TEST_CASE("TRIS observations agree bit for bit with the scalar reference on every family", "[obs]") {
  const auto& maps = shared_test_maps();
  std::mt19937 rng(777);
  TrisScratch scratch;
  for (int cfg = 0; cfg < int(std::size(kTrisConfigs)); ++cfg) {
    const TrisConfig& c = kTrisConfigs[cfg];
    std::vector<float> T(std::size_t(c.n_max) * 12), nav(7);
    std::vector<uint8_t> mask(std::size_t(c.n_max));
    fill_garbage(T), fill_garbage(nav), fill_garbage(mask);
    const int states = cfg == 0 ? kStates : kStates / 5;
    for (int k = 0; k < states; ++k) {
      const TestMap& t = maps[std::size_t(k) % maps.size()];
      const State st = random_state(rng, t);
      CAPTURE(cfg, t.name, st.pos.x, st.pos.y, st.goal.x, st.goal.y);
      build_tris_observation(t.view, st.pos, st.goal, c, scratch, T.data(), mask.data(), nav.data());
      const ref::TrisOut r = ref::tris_obs(t.obstacles, st.pos.x, st.pos.y, st.goal.x, st.goal.y, c);
      REQUIRE(same_bits(r.mask, mask.data()));
      REQUIRE(same_bits(r.T, T.data()));
      REQUIRE(same_bits(r.nav, nav.data()));
    }
  }
}

TEST_CASE("RASTER statics and observations agree bit for bit with the brute-force reference", "[obs]") {
  const auto& maps = shared_test_maps();
  std::mt19937 rng(4242);
  struct Case {
    RasterConfig c;
    float epsilon;
    int states;
  };
  const Case cases[] = {{RasterConfig{}, 0.03f, kStates}, {RasterConfig{17, 5, 0.1f, 31}, 0.001f, kStates / 5}};
  for (const Case& cs : cases) {
    const RasterConfig& c = cs.c;
    TaskConfig task;
    task.epsilon = cs.epsilon;
    std::vector<float> global(std::size_t(4) * c.G * c.G), local(std::size_t(4) * c.P * c.P), nav(7);
    fill_garbage(global), fill_garbage(local), fill_garbage(nav);
    const int per_map = cs.states / int(maps.size()) + 1;
    for (const TestMap& t : maps) {
      CAPTURE(t.name, c.G, c.P, c.static_resolution);
      const RasterStatics statics = compute_raster_statics(t.view, c);
      ref::LazyGrid global_grid(t.obstacles, t.free, c.G), static_grid(t.obstacles, t.free, c.static_resolution);
      for (int i = 0; i < c.G; ++i) {
        for (int j = 0; j < c.G; ++j) global_grid.at(i, j);
      }
      REQUIRE(first_mismatch(global_grid, statics.global_occupancy, statics.global_sdf) == -1);
      for (int k = 0; k < per_map; ++k) {
        const State st = random_state(rng, t);
        CAPTURE(st.pos.x, st.pos.y, st.goal.x, st.goal.y);
        build_raster_observation(t.view, statics, st.pos, st.goal, c, task, global.data(), local.data(), nav.data());
        const ref::RasterOut r =
            ref::raster(global_grid, static_grid, st.pos.x, st.pos.y, st.goal.x, st.goal.y, c, cs.epsilon);
        REQUIRE(same_bits(r.global, global.data()));
        REQUIRE(same_bits(r.local, local.data()));
        REQUIRE(same_bits(r.nav, nav.data()));
      }
      // and every sample of the static grid that the crops read
      REQUIRE(first_mismatch(static_grid, statics.occupancy, statics.sdf) == -1);
    }
  }
}

TEST_CASE("the full static grid of a map matches the brute-force reference and raster_sdf_at", "[obs]") {
  for (const TestMap& t : shared_test_maps()) {
    if (t.name != "lattice 20 jittered" && t.name != "forest seed 0" && t.name != "teotihuacan seed 0") continue;
    CAPTURE(t.name);
    RasterConfig c;
    c.static_resolution = 128;
    const int n = c.static_resolution;
    const RasterStatics statics = compute_raster_statics(t.view, c);
    ref::LazyGrid expected(t.obstacles, t.free, n);
    std::vector<float> occupancy_at(std::size_t(n) * n), sdf_at(std::size_t(n) * n);
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < n; ++j) {
        expected.at(i, j);
        const Vec2 p{(float(j) + 0.5f) / float(n), (float(i) + 0.5f) / float(n)};
        occupancy_at[std::size_t(i) * n + j] = raster_occupancy_at(t.view, p);
        sdf_at[std::size_t(i) * n + j] = raster_sdf_at(t.view, p);
      }
    }
    REQUIRE(first_mismatch(expected, statics.occupancy, statics.sdf) == -1);
    REQUIRE(first_mismatch(expected, occupancy_at, sdf_at) == -1);
  }
}

TEST_CASE("an agent at its goal has no observation", "[obs]") {
  const TestMap& t = shared_test_maps()[0];
  const Vec2 p{0.4f, 0.6f};
  HexScratch hs;
  TrisScratch ts;
  std::vector<float> E(24 * 64 * 12), centers(48), nav(7), T(256 * 12);
  std::vector<uint8_t> tri_mask(24 * 64), cell_mask(24), mask(256);
  CHECK_THROWS_WITH(build_hex_observation(t.view, p, p, HexConfig{}, hs, E.data(), tri_mask.data(), centers.data(),
                                          cell_mask.data(), nav.data()),
                    Catch::Contains("agent at its goal has no ego frame"));
  CHECK_THROWS_AS(build_tris_observation(t.view, p, p, TrisConfig{}, ts, T.data(), mask.data(), nav.data()), Error);
  const RasterConfig rc{8, 4, 0.3f, 8};
  const RasterStatics statics = compute_raster_statics(t.view, rc);
  std::vector<float> global(4 * 8 * 8), local(4 * 4 * 4);
  CHECK_THROWS_WITH(build_raster_observation(t.view, statics, p, p, rc, TaskConfig{}, global.data(), local.data(),
                                             nav.data()),
                    Catch::Contains("agent at its goal has no ego frame"));
}

TEST_CASE("impossible configurations are rejected naming the rule", "[obs]") {
  const TestMap& t = shared_test_maps()[0];
  HexScratch hs;
  std::vector<float> E(64 * 12), centers(2), nav(7);
  std::vector<uint8_t> tri_mask(64), cell_mask(1);
  const auto hex = [&](HexConfig c) {
    build_hex_observation(t.view, Vec2{0.2f, 0.2f}, Vec2{0.8f, 0.8f}, c, hs, E.data(), tri_mask.data(),
                          centers.data(), cell_mask.data(), nav.data());
  };
  CHECK_THROWS_WITH(hex(HexConfig{0.15f, 3, 0, 64}), Catch::Contains("M = 0 must be >= 1"));
  CHECK_THROWS_WITH(hex(HexConfig{0.15f, 3, 1, 0}), Catch::Contains("K_cell = 0 must be >= 1"));
  CHECK_THROWS_WITH(hex(HexConfig{0.0f, 3, 1, 1}), Catch::Contains("must be > 0"));
  CHECK_THROWS_WITH(hex(HexConfig{0.15f, -1, 1, 1}), Catch::Contains("R = -1 must be >= 0"));
  CHECK_THROWS_WITH(build_hex_observation(t.view, Vec2{0.2f, 0.2f}, Vec2{NAN, 0.8f}, HexConfig{0.15f, 3, 1, 1}, hs,
                                          E.data(), tri_mask.data(), centers.data(), cell_mask.data(), nav.data()),
                    Catch::Contains("is not finite"));
  TrisScratch ts;
  CHECK_THROWS_WITH(build_tris_observation(t.view, Vec2{0.2f, 0.2f}, Vec2{0.8f, 0.8f}, TrisConfig{0, 0.15f}, ts,
                                           E.data(), tri_mask.data(), nav.data()),
                    Catch::Contains("n_max = 0 must be >= 1"));
  const RasterStatics statics = compute_raster_statics(t.view, RasterConfig{8, 4, 0.3f, 8});
  std::vector<float> global(4 * 8 * 8), local(4 * 4 * 4);
  CHECK_THROWS_WITH(build_raster_observation(t.view, statics, Vec2{0.2f, 0.2f}, Vec2{0.8f, 0.8f},
                                             RasterConfig{8, 4, 0.3f, 16}, TaskConfig{}, global.data(), local.data(),
                                             nav.data()),
                    Catch::Contains("do not match the RasterConfig"));
  CHECK_THROWS_AS(compute_raster_statics(t.view, RasterConfig{0, 4, 0.3f, 8}), Error);
}

TEST_CASE("padding is zero after a dense observation in the same buffer", "[obs]") {
  const auto& maps = shared_test_maps();
  // the densest map and, in it, the state with the most kept triangles
  const TestMap* dense = &maps[0];
  for (const TestMap& t : maps) {
    if (t.prepared.triangles.size() > dense->prepared.triangles.size()) dense = &t;
  }
  const HexConfig c{0.3f, 3, 24, 64};
  const std::size_t e_size = std::size_t(c.M) * c.K_cell * 12;
  HexScratch scratch;
  std::vector<float> E(e_size), centers(2 * std::size_t(c.M)), nav(7);
  std::vector<uint8_t> tri_mask(std::size_t(c.M) * c.K_cell), cell_mask(std::size_t(c.M));
  const auto kept = [&] { return std::count(tri_mask.begin(), tri_mask.end(), uint8_t(1)); };
  build_hex_observation(dense->view, Vec2{0.5f, 0.5f}, Vec2{0.9f, 0.5f}, c, scratch, E.data(), tri_mask.data(),
                        centers.data(), cell_mask.data(), nav.data());
  const auto dense_count = kept();
  REQUIRE(dense_count > 100);
  // now a sparse one: small cells far in a corner, in the same buffers
  const HexConfig sparse{0.02f, 1, 24, 64};
  build_hex_observation(dense->view, Vec2{0.01f, 0.01f}, Vec2{0.2f, 0.3f}, sparse, scratch, E.data(),
                        tri_mask.data(), centers.data(), cell_mask.data(), nav.data());
  REQUIRE(kept() < dense_count);
  const ref::HexOut r = ref::hex(dense->obstacles, 0.01f, 0.01f, 0.2f, 0.3f, sparse);
  REQUIRE(same_bits(r.E, E.data()));
  REQUIRE(same_bits(r.tri_mask, tri_mask.data()));
  REQUIRE(same_bits(r.centers, centers.data()));
  REQUIRE(same_bits(r.cell_mask, cell_mask.data()));
  for (std::size_t k = 0; k < e_size; ++k) {
    if (!tri_mask[k / 12]) REQUIRE(E[k] == 0.0f);
  }

  TrisScratch ts;
  std::vector<float> T(256 * 12);
  std::vector<uint8_t> mask(256);
  build_tris_observation(dense->view, Vec2{0.5f, 0.5f}, Vec2{0.9f, 0.5f}, TrisConfig{}, ts, T.data(), mask.data(),
                         nav.data());
  const MapView few = maps[0].view;  // the small lattice map
  build_tris_observation(few, Vec2{0.5f, 0.5f}, Vec2{0.9f, 0.5f}, TrisConfig{}, ts, T.data(), mask.data(),
                         nav.data());
  const ref::TrisOut rt = ref::tris_obs(maps[0].obstacles, 0.5f, 0.5f, 0.9f, 0.5f, TrisConfig{});
  REQUIRE(same_bits(rt.T, T.data()));
  REQUIRE(same_bits(rt.mask, mask.data()));
}
