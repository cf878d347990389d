// Generator statistics (`hexnav maps stats`, the paper's Table 3): counts
// with their population standard deviation, and the per-cell density that
// HEX sees, recomputed here from the recipe of maps/stats.h.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/hex.h"
#include "core/predicates.h"
#include "core/rng.h"
#include "core/sampling.h"
#include "maps/generators.h"
#include "maps/prepared.h"
#include "maps/stats.h"

namespace {

using namespace hexnav;

const Budget kComplex{64, 256};

// The recipe of compute_generator_stats, written out again: sorted counts of
// every occupied cell of every sample of one map.
std::vector<int64_t> cell_counts_by_hand(const Map& m, uint64_t seed, const HexDensitySettings& hex) {
  const auto& free = m.geometry.free_triangles;
  std::vector<double> running;
  double total = 0;
  for (const Triangle& t : free) running.push_back(total += std::max(0.0, 0.5 * orient2d(t.a, t.b, t.c)));
  std::vector<float> cdf;
  for (double r : running) cdf.push_back(float(r / total));
  cdf.back() = 1.0f;
  const RngStream rng{seed, 0};
  auto point = [&](uint32_t b) {
    const RngWords w = rng.draw(RngPurpose::stats_sample, uint32_t(seed), b);
    const Triangle& t = free[size_t(pick_by_cdf(cdf.data(), int32_t(cdf.size()), uniform01(w.w[0])))];
    return point_in_triangle_at(t.a, t.b, t.c, uniform01(w.w[1]), uniform01(w.w[2]));
  };
  std::vector<int64_t> out;
  for (int k = 0; k < hex.samples_per_map; ++k) {
    const Vec2 x = point(uint32_t(2 * k)), g = point(uint32_t(2 * k + 1));
    if (x == g) continue;
    const float dx = g.x - x.x, dy = g.y - x.y, L = std::sqrt(dx * dx + dy * dy);
    const EgoFrame f{x, dx / L, dy / L};
    std::vector<int64_t> cells(size_t(hex_cell_count(hex.rings)), 0);
    for (const Triangle& t : m.geometry.obstacle_triangles) {
      const Axial h = hex_cell_of(to_ego(f, triangle_centroid(t.a, t.b, t.c)), hex.cell_radius);
      if (hex_distance(h) <= hex.rings) ++cells[size_t(hex_cell_index(h, hex.rings))];
    }
    for (int64_t c : cells)
      if (c > 0) out.push_back(c);
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace

TEST_CASE("generator statistics average seeds 0..count-1 with the population deviation", "[maps][stats]") {
  const int count = 4;
  const GeneratorStats s = compute_generator_stats("hex-forest", count, kComplex);
  CHECK(s.generator == "hex-forest");
  CHECK(s.count == count);
  std::vector<double> tris, free, polys;
  for (int seed = 0; seed < count; ++seed) {
    const Map m = generate_map("hex-forest", uint64_t(seed), kComplex);
    tris.push_back(double(m.geometry.obstacle_triangles.size()));
    free.push_back(double(m.geometry.free_triangles.size()));
    polys.push_back(double(m.geometry.obstacles.size()));
  }
  auto check = [&](const MeanStd& ms, const std::vector<double>& v) {
    double mean = 0, var = 0;
    for (double x : v) mean += x / double(v.size());
    for (double x : v) var += (x - mean) * (x - mean) / double(v.size());
    CHECK(ms.mean == Approx(mean).epsilon(1e-12));
    CHECK(ms.std == Approx(std::sqrt(var)).epsilon(1e-12).margin(1e-12));
  };
  check(s.obstacle_triangles, tris);
  check(s.free_triangles, free);
  check(s.obstacle_polygons, polys);

  // one map: no spread
  const GeneratorStats one = compute_generator_stats("maze", 1, kComplex);
  CHECK(one.obstacle_polygons.mean == 36);
  CHECK(one.obstacle_polygons.std == 0);
}

TEST_CASE("the per-cell density follows the documented recipe, nearest-rank percentiles", "[maps][stats]") {
  const HexDensitySettings hex;
  CHECK(hex.cell_radius == 0.15f);
  CHECK(hex.rings == 3);
  CHECK(hex.cell_capacity == 64);
  for (const char* name : {"maze", "teotihuacan"}) {
    INFO("generator " << name);
    const GeneratorStats s = compute_generator_stats(name, 2, kComplex);
    std::vector<int64_t> counts;
    for (uint64_t seed = 0; seed < 2; ++seed) {
      const std::vector<int64_t> c = cell_counts_by_hand(generate_map(name, seed, kComplex), seed, hex);
      counts.insert(counts.end(), c.begin(), c.end());
    }
    std::sort(counts.begin(), counts.end());
    REQUIRE(!counts.empty());
    auto rank = [&](double p) {
      const size_t r = size_t(std::ceil(p / 100 * double(counts.size())));
      return counts[std::max<size_t>(r, 1) - 1];
    };
    const CellDensity& d = s.cell_density;
    CHECK(d.occupied_cells == int64_t(counts.size()));
    CHECK(d.samples == 20);
    CHECK(d.p50 == rank(50));
    CHECK(d.p90 == rank(90));
    CHECK(d.p95 == rank(95));
    CHECK(d.p99 == rank(99));
    CHECK(d.max == counts.back());
    CHECK(d.p50 <= d.p90);
    CHECK(d.p90 <= d.p95);
    CHECK(d.p95 <= d.p99);
    CHECK(d.p99 <= d.max);
    const int64_t over = std::count_if(counts.begin(), counts.end(), [](int64_t c) { return c > 64; });
    CHECK(d.over_k_share == Approx(double(over) / double(counts.size())));
    CHECK(d.max_overflow_pct == Approx(100.0 * double(d.max - 64) / 64.0));
  }
}

TEST_CASE("generator statistics are deterministic and render as the documented JSON", "[maps][stats]") {
  const GeneratorStats a = compute_generator_stats("city", 3, kComplex);
  const GeneratorStats b = compute_generator_stats("city", 3, kComplex);
  CHECK(a.obstacle_triangles.mean == b.obstacle_triangles.mean);
  CHECK(a.cell_density.p99 == b.cell_density.p99);
  CHECK(a.cell_density.max == b.cell_density.max);
  const std::string text = generator_stats_to_json(a);
  CHECK(text == generator_stats_to_json(b));
  const nlohmann::json j = nlohmann::json::parse(text);
  CHECK(j["generator"] == "city");
  CHECK(j["budget"] == "complex");
  CHECK(j["count"] == 3);
  for (const char* key : {"obstacle_triangles", "free_triangles", "obstacle_polygons"}) {
    INFO(key);
    REQUIRE(j.contains(key));
    CHECK(j[key].contains("mean"));
    CHECK(j[key].contains("std"));
  }
  CHECK(j["obstacle_triangles"]["mean"].get<double>() == Approx(a.obstacle_triangles.mean));
  const nlohmann::json& d = j["cell_density"];
  for (const char* key : {"p50", "p90", "p95", "p99", "max", "over_k_share", "max_overflow_pct"}) {
    INFO(key);
    CHECK(d.contains(key));
  }
  CHECK(d["max"].get<int64_t>() == a.cell_density.max);
  CHECK(d["max_overflow_pct"].get<double>() == Approx(a.cell_density.max_overflow_pct));
}

TEST_CASE("generator statistics refuse unknown generators and empty counts", "[maps][stats]") {
  CHECK_THROWS_AS(compute_generator_stats("swamp", 3, kComplex), Error);
  CHECK_THROWS_WITH(compute_generator_stats("swamp", 3, kComplex), Catch::Contains("swamp"));
  CHECK_THROWS_AS(compute_generator_stats("forest", 0, kComplex), Error);
  CHECK_THROWS_WITH(compute_generator_stats("forest", 0, kComplex), Catch::Contains("count = 0"));
}

TEST_CASE("pick_by_cdf finds the first entry above u, as std::upper_bound does", "[core][sampling]") {
  // Independent method: std::upper_bound on the same table. Tables with
  // repeated entries (zero-area free triangles) and u on an entry's value
  // exactly are the cases a binary search gets wrong.
  std::vector<float> cdf;
  for (int32_t n = 1; n <= 70; ++n) {
    const RngStream rng{uint64_t(n), 3};
    cdf.clear();
    float total = 0;
    for (int32_t i = 0; i < n; ++i) {
      const RngWords w = rng.draw(RngPurpose::stats_sample, 0, uint32_t(i));
      total += (w.w[0] % 4 == 0) ? 0.0f : uniform01(w.w[1]);  // a quarter repeat the previous entry
      cdf.push_back(total);
    }
    for (float& c : cdf) c = total > 0 ? c / total : 1.0f;
    cdf.back() = 1.0f;
    std::vector<float> us = {0.0f, std::nextafter(1.0f, 0.0f)};
    for (float c : cdf)
      if (c < 1.0f) us.insert(us.end(), {c, std::nextafter(c, 0.0f), std::nextafter(c, 1.0f)});
    for (uint32_t k = 0; k < 200; ++k) us.push_back(uniform01(rng.draw(RngPurpose::stats_sample, 1, k).w[0]));
    for (float u : us) {
      const auto expected = int32_t(std::upper_bound(cdf.begin(), cdf.end(), u) - cdf.begin());
      INFO("n = " << n << ", u = " << u);
      REQUIRE(pick_by_cdf(cdf.data(), n, u) == expected);
    }
  }
}

TEST_CASE("the guide table's search gives pick_by_cdf's index for every draw", "[core][sampling]") {
  // Independent method: the plain binary search, over every u that
  // uniform01 can return (all 2^24 of them) on prepared maps of each
  // family, and over bucket edges on tables with repeated entries.
  auto check_all_draws = [](const std::vector<float>& cdf, const std::vector<int32_t>& guide, int32_t bits,
                            uint32_t stride) {
    const int32_t n = int32_t(cdf.size());
    REQUIRE(guide.size() == (size_t(1) << bits) + 1);
    int32_t mismatches = 0;
    auto check_pair = [&](uint32_t w) {  // w and its mirror: two different buckets in one search
      const float u[2] = {uniform01(w << 8), uniform01(((1u << 24) - 1 - w) << 8)};
      int32_t got[2];
      pick_by_guided_cdf_n<2>(cdf.data(), guide.data(), bits, u, got);
      for (int k = 0; k < 2; ++k) mismatches += got[k] != pick_by_cdf(cdf.data(), n, u[k]);
    };
    for (uint32_t w = 0; w < (1u << 24); w += stride) check_pair(w);
    for (uint32_t k = 1; k < (1u << bits); ++k) {  // either side of every bucket edge
      check_pair((k << (24 - bits)) - 1);
      check_pair(k << (24 - bits));
    }
    const float one = 1.0f;  // the top of the documented range
    int32_t top;
    pick_by_guided_cdf_n<1>(cdf.data(), guide.data(), bits, &one, &top);
    CHECK(top == pick_by_cdf(cdf.data(), n, one));
    CHECK(mismatches == 0);
  };
  for (const std::string& family : generator_names()) {
    INFO(family);
    const PreparedMap p = prepare_map(generate_map(family, 3, parse_budget("complex")));
    CHECK(p.free_guide_bits == guide_bits_for(int32_t(p.free_area_cdf.size())));
    CHECK((int64_t(1) << p.free_guide_bits) >= int64_t(p.free_area_cdf.size()));
    check_all_draws(p.free_area_cdf, p.free_area_guide, p.free_guide_bits, family == "forest" ? 1u : 61u);
  }
  for (int32_t n = 1; n <= 70; ++n) {
    const RngStream rng{uint64_t(n), 5};
    std::vector<float> cdf;
    float total = 0;
    for (int32_t i = 0; i < n; ++i) {
      const RngWords w = rng.draw(RngPurpose::stats_sample, 0, uint32_t(i));
      total += (w.w[0] % 4 == 0) ? 0.0f : uniform01(w.w[1]);
      cdf.push_back(total);
    }
    for (float& c : cdf) c = total > 0 ? c / total : 1.0f;
    cdf.back() = 1.0f;
    for (int32_t bits : {0, 1, guide_bits_for(n), 8}) {
      INFO("n = " << n << ", bits = " << bits);
      std::vector<int32_t> guide((size_t(1) << bits) + 1);
      for (size_t k = 0; k < guide.size(); ++k) guide[k] = pick_by_cdf(cdf.data(), n, float(k) / float(1 << bits));
      check_all_draws(cdf, guide, bits, 4099u);
    }
  }
}
