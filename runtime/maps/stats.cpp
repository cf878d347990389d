#include "maps/stats.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/hex.h"
#include "core/predicates.h"
#include "core/rng.h"
#include "core/sampling.h"
#include "core/vec2.h"

namespace hexnav {

namespace {

MeanStd mean_std_of(const std::vector<double>& v) {
  MeanStd m;
  if (v.empty()) return m;
  double sum = 0;
  for (double x : v) sum += x;
  m.mean = sum / double(v.size());
  double sq = 0;
  for (double x : v) sq += (x - m.mean) * (x - m.mean);
  m.std = std::sqrt(sq / double(v.size()));  // population standard deviation
  return m;
}

// Nearest rank: the smallest value with at least p% of the values at or below it.
int64_t nearest_rank(const std::vector<int64_t>& sorted, double p) {
  if (sorted.empty()) return 0;
  const double n = double(sorted.size());
  size_t rank = size_t(std::ceil(p / 100.0 * n));
  rank = std::max<size_t>(1, std::min(rank, sorted.size()));
  return sorted[rank - 1];
}

// The free-triangle area table as the reset sampler builds it (prepared.cpp):
// double areas summed in order, one division each, the last entry 1.
std::vector<float> free_area_cdf(const std::vector<Triangle>& free) {
  std::vector<double> running(free.size());
  double total = 0;
  for (size_t f = 0; f < free.size(); ++f) {
    total += std::max(0.0, 0.5 * orient2d(free[f].a, free[f].b, free[f].c));
    running[f] = total;
  }
  std::vector<float> cdf(free.size());
  for (size_t f = 0; f < free.size(); ++f) cdf[f] = float(running[f] / total);
  if (!cdf.empty()) cdf.back() = 1.0f;
  return cdf;
}

Vec2 free_point(const std::vector<Triangle>& free, const std::vector<float>& cdf, const RngWords& w) {
  const int32_t t = pick_by_cdf(cdf.data(), int32_t(cdf.size()), uniform01(w.w[0]));
  const Triangle& tri = free[size_t(t)];
  return point_in_triangle_at(tri.a, tri.b, tri.c, uniform01(w.w[1]), uniform01(w.w[2]));
}

// Appends the per-cell triangle counts of every occupied cell of the ring
// around each sampled agent of `map`.
void measure_cell_density(const Map& map, uint64_t seed, const HexDensitySettings& hex,
                          std::vector<int64_t>& counts, int64_t& samples) {
  const ProcessedGeometry& g = map.geometry;
  const std::vector<float> cdf = free_area_cdf(g.free_triangles);
  std::vector<Vec2> centroid(g.obstacle_triangles.size());
  for (size_t t = 0; t < centroid.size(); ++t) {
    const Triangle& tri = g.obstacle_triangles[t];
    centroid[t] = triangle_centroid(tri.a, tri.b, tri.c);
  }
  const RngStream stream{seed, 0};
  std::vector<int64_t> per_cell(static_cast<size_t>(hex_cell_count(hex.rings)));
  for (int k = 0; k < hex.samples_per_map; ++k) {
    const Vec2 x = free_point(g.free_triangles, cdf, stream.draw(RngPurpose::stats_sample, uint32_t(seed), uint32_t(2 * k)));
    const Vec2 goal = free_point(g.free_triangles, cdf, stream.draw(RngPurpose::stats_sample, uint32_t(seed), uint32_t(2 * k + 1)));
    if (goal == x) continue;
    const float dx = goal.x - x.x, dy = goal.y - x.y;
    const float L = std::sqrt(dx * dx + dy * dy);
    if (!(L > 0)) continue;
    EgoFrame frame;
    frame.origin = x;
    frame.cos_theta = dx / L;
    frame.sin_theta = dy / L;
    std::fill(per_cell.begin(), per_cell.end(), 0);
    for (const Vec2& c : centroid) {
      const Axial h = hex_cell_of(to_ego(frame, c), hex.cell_radius);
      if (hex_distance(h) <= hex.rings) ++per_cell[size_t(hex_cell_index(h, hex.rings))];
    }
    for (int64_t n : per_cell)
      if (n > 0) counts.push_back(n);
    ++samples;
  }
}

// A double with 9 significant digits, as the command line prints floats.
double nine_digits(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return std::strtod(buf, nullptr);
}

}  // namespace

GeneratorStats compute_generator_stats(const std::string& generator, int count, const Budget& budget,
                                       const HexDensitySettings& hex) {
  if (!is_generator(generator)) {
    std::string known;
    for (const std::string& n : generator_names()) known += (known.empty() ? "" : ", ") + n;
    throw Error("maps stats: unknown generator \"" + generator + "\" (known: " + known + ")");
  }
  if (count < 1) throw Error("maps stats: count = " + std::to_string(count) + " must be >= 1");
  if (!(hex.cell_radius > 0) || hex.rings < 0 || hex.cell_capacity < 1 || hex.samples_per_map < 0)
    throw Error("maps stats: HEX settings need s > 0, R >= 0, K_cell >= 1, samples >= 0");

  GeneratorStats s;
  s.generator = generator;
  s.budget = budget;
  s.count = count;
  std::vector<double> obstacle_tris, free_tris, polygons;
  std::vector<int64_t> counts;
  int64_t samples = 0;
  for (int seed = 0; seed < count; ++seed) {
    const Map map = generate_map(generator, uint64_t(seed), budget);
    obstacle_tris.push_back(double(map.geometry.obstacle_triangles.size()));
    free_tris.push_back(double(map.geometry.free_triangles.size()));
    polygons.push_back(double(map.geometry.obstacles.size()));
    measure_cell_density(map, uint64_t(seed), hex, counts, samples);
  }
  s.obstacle_triangles = mean_std_of(obstacle_tris);
  s.free_triangles = mean_std_of(free_tris);
  s.obstacle_polygons = mean_std_of(polygons);

  std::sort(counts.begin(), counts.end());
  CellDensity& d = s.cell_density;
  d.p50 = nearest_rank(counts, 50);
  d.p90 = nearest_rank(counts, 90);
  d.p95 = nearest_rank(counts, 95);
  d.p99 = nearest_rank(counts, 99);
  d.max = counts.empty() ? 0 : counts.back();
  int64_t over = 0;
  for (int64_t n : counts) over += n > hex.cell_capacity;
  d.over_k_share = counts.empty() ? 0.0 : double(over) / double(counts.size());
  d.max_overflow_pct = 100.0 * double(d.max - hex.cell_capacity) / double(hex.cell_capacity);
  d.occupied_cells = int64_t(counts.size());
  d.samples = samples;
  return s;
}

std::string generator_stats_to_json(const GeneratorStats& s) {
  auto ms = [](const MeanStd& m) {
    return nlohmann::ordered_json{{"mean", nine_digits(m.mean)}, {"std", nine_digits(m.std)}};
  };
  const CellDensity& d = s.cell_density;
  nlohmann::ordered_json j;
  j["generator"] = s.generator;
  j["budget"] = budget_name(s.budget);
  j["count"] = s.count;
  j["obstacle_triangles"] = ms(s.obstacle_triangles);
  j["free_triangles"] = ms(s.free_triangles);
  j["obstacle_polygons"] = ms(s.obstacle_polygons);
  j["cell_density"] = nlohmann::ordered_json{{"p50", d.p50},
                                             {"p90", d.p90},
                                             {"p95", d.p95},
                                             {"p99", d.p99},
                                             {"max", d.max},
                                             {"over_k_share", nine_digits(d.over_k_share)},
                                             {"max_overflow_pct", nine_digits(d.max_overflow_pct)}};
  return j.dump();
}

}  // namespace hexnav
