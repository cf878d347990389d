#pragma once
// Private to the map generators (generators.cpp, generator_<family>.cpp):
// their random numbers, deterministic trigonometry, polygon builders, the
// label-grid tracer and the family entry points.
#include <cstdint>
#include <string>
#include <vector>

#include "core/rng.h"
#include "geom/polygon.h"
#include "maps/generators.h"

namespace hexnav {
namespace gen {

// Sequential draws from one Philox stream: key {seed, family}, counter
// {RngPurpose::generator, attempt, block}. `attempt` is the retry counter of
// generate_polygons, so a rejected layout is redrawn from fresh numbers.
class GenRng {
 public:
  GenRng(uint64_t seed, uint32_t family, uint32_t attempt)
      : m_stream{seed, family}, m_attempt(attempt) {}

  uint32_t next_u32();
  double uniform();                           // [0, 1), 53 bits
  double uniform(double lo, double hi);       // [lo, hi)
  int below(int n);                           // [0, n), n >= 1
  int range(int lo, int hi);                  // [lo, hi] inclusive
  bool coin(double p);                        // true with probability p
  double normal();                            // Irwin-Hall approximation (12 uniforms), unit variance
  template <class T>
  void shuffle(std::vector<T>& v) {
    for (int i = int(v.size()) - 1; i > 0; --i) std::swap(v[size_t(i)], v[size_t(below(i + 1))]);
  }

 private:
  RngStream m_stream;
  uint32_t m_attempt = 0;
  uint32_t m_block = 0;
  RngWords m_words{};
  int m_used = 4;
};

// What a family sees: the budget and its random numbers.
struct GenContext {
  uint64_t seed = 0;
  Budget budget;
  GenRng rng;
};

// sin and cos from + - * / only (range reduction, Taylor series, double
// angles), so generated maps do not depend on the C library's libm.
void det_sincos(double t, double& s, double& c);
constexpr double kPi = 3.14159265358979323846;
// exp(x) for |x| <= 4 the same way (Taylor series of exp(x / 8), squared thrice).
double det_exp(double x);

// Rounds to the nearest float32 (the simulator's precision). Through a
// volatile: GCC 12's SLP vectorizer folds the pair
// {double(float(x)), double(float(y))} to the identity at -O2
// (a miscompilation), which would leave coordinates unrounded.
inline double f32(double x) {
  volatile float f = float(x);
  return double(f);
}
Vec2d round_f32(Vec2d p);

// Polygon builders (outer counter-clockwise).
Ring rect_ring(double x0, double y0, double x1, double y1);
Polygon rect_polygon(double x0, double y0, double x1, double y1);
// Ring through (cx + r_i cos t_i, cy + r_i sin t_i) for the given angles and radii.
Ring radial_ring(double cx, double cy, const std::vector<double>& angles, const std::vector<double>& radii);
// The left unit normal of each segment of a polyline (n points, n - 1 normals).
std::vector<Vec2d> segment_normals(const std::vector<Vec2d>& pts);
// A polyline of half-width hw as a polygon, mitre joins, flat ends.
Ring thick_polyline(const std::vector<Vec2d>& pts, double hw);
// Rotates p about c by (cos a, sin a).
Vec2d rotate_about(Vec2d p, Vec2d c, double ca, double sa);
// Every vertex rounded to float32, repeated vertices and collinear vertices removed.
Ring clean_ring(const Ring& ring);
double ring_area(const Ring& ring);  // signed, positive when counter-clockwise
bool ring_is_simple(const Ring& ring);
// p strictly inside the ring (even-odd); on the boundary counts as outside.
bool point_in_ring(const Ring& ring, Vec2d p);

// A rectangular grid of labels over [x0, x0 + w*cell] x [y0, y0 + h*cell]:
// 0 = free, > 0 = an obstacle label. Cell (i, j) is row i (y), column j (x).
struct LabelGrid {
  int w = 0, h = 0;
  double x0 = 0, y0 = 0, cell = 1;
  std::vector<int32_t> label;  // [h * w]

  LabelGrid(int w_, int h_, double x0_, double y0_, double cell_)
      : w(w_), h(h_), x0(x0_), y0(y0_), cell(cell_), label(size_t(w_) * size_t(h_), 0) {}
  int32_t& at(int i, int j) { return label[size_t(i) * size_t(w) + size_t(j)]; }
  int32_t at(int i, int j) const { return label[size_t(i) * size_t(w) + size_t(j)]; }
  bool inside(int i, int j) const { return i >= 0 && j >= 0 && i < h && j < w; }
  // Sets cells [i0, i1) x [j0, j1) (clamped to the grid) to `value`.
  void fill(int i0, int j0, int i1, int j1, int32_t value);
};

// Removes free/obstacle checkerboards (a 2 x 2 block whose obstacle cells
// touch only diagonally): they would pinch the free space to a point. The
// free cell of the lower row is given the label of a neighbour.
void fill_diagonal_pinches(LabelGrid& grid);

// Each 4-connected component of equal non-zero labels as one polygon (outer
// ring counter-clockwise, holes clockwise, collinear vertices removed).
// Components of fewer than `min_cells` cells are dropped.
std::vector<Polygon> trace_label_grid(const LabelGrid& grid, int min_cells = 1);

// The families, each a function of its context (raw polygons; overlapping
// ones are united by processing, touching ones stay apart).
std::vector<Polygon> generate_forest(GenContext& ctx);
std::vector<Polygon> generate_ruins(GenContext& ctx);
std::vector<Polygon> generate_hex_forest(GenContext& ctx);
std::vector<Polygon> generate_dungeon(GenContext& ctx);
std::vector<Polygon> generate_city(GenContext& ctx);
std::vector<Polygon> generate_office(GenContext& ctx);
std::vector<Polygon> generate_maze(GenContext& ctx);
std::vector<Polygon> generate_teotihuacan(GenContext& ctx);
std::vector<Polygon> generate_wall_gap(GenContext& ctx);  // test family

}  // namespace gen
}  // namespace hexnav
