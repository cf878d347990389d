// hexnav_bench_oracle: what the oracle planner costs (issue 16): per family,
// the time to build a map's visibility graph and the time of one query (one
// A* search to the goal disc, epsilon 0.03), with the work beside it
// (vertices, corners, edges, queries). Maps of each family at a budget
// (default complex), seeds 0..maps-1; queries between points drawn uniformly
// from the free space (area-weighted free triangle, uniform barycentric).
// Prints JSON.
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <iostream>
#include <random>
#include <string>
#include <vector>

#include "core/parallel.h"
#include "core/predicates.h"
#include "eval/oracle.h"
#include "maps/generators.h"

using namespace hexnav;
using json = nlohmann::json;

namespace {

double now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

Vec2d sample_free_point(const ProcessedGeometry& g, const std::vector<double>& cumulative, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0, 1);
  const double pick = u(rng) * cumulative.back();
  const size_t k = size_t(std::lower_bound(cumulative.begin(), cumulative.end(), pick) - cumulative.begin());
  const Triangle& t = g.free_triangles[std::min(k, g.free_triangles.size() - 1)];
  double r1 = u(rng), r2 = u(rng);
  if (r1 + r2 > 1) r1 = 1 - r1, r2 = 1 - r2;
  r1 = 1.0 / 3 + 0.98 * (r1 - 1.0 / 3), r2 = 1.0 / 3 + 0.98 * (r2 - 1.0 / 3);  // off the edges
  const double r0 = 1 - r1 - r2;
  return {r0 * t.a.x + r1 * t.b.x + r2 * t.c.x, r0 * t.a.y + r1 * t.b.y + r2 * t.c.y};
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"hexnav_bench_oracle: build and query times of the oracle planner per family"};
  int maps = 10, queries = 200, build_threads = 1;
  std::string budget_text = "complex";
  app.add_option("--maps", maps, "maps per family (seeds 0..maps-1)")->check(CLI::Range(1, 100000));
  app.add_option("--queries", queries, "queries per map")->check(CLI::Range(1, 1000000));
  app.add_option("--budget", budget_text, "simple, complex or PxT");
  app.add_option("--build-threads", build_threads, "threads building a graph (0 = all cores)")->check(CLI::Range(0, 4096));
  CLI11_PARSE(app, argc, argv);
  const Budget budget = parse_budget(budget_text);

  json families = json::array();
  for (const std::string& family : generator_names()) {
    double build_s = 0, build_max_s = 0, query_s = 0;
    int64_t vertices = 0, corners = 0, edges = 0, answered = 0, unreachable = 0, nq = 0;
    for (int seed = 0; seed < maps; ++seed) {
      const Map map = generate_map(family, uint64_t(seed), budget);
      const double t0 = now();
      const OraclePlanner oracle(map.geometry, {}, build_threads);
      const double dt = now() - t0;
      build_s += dt, build_max_s = std::max(build_max_s, dt);
      vertices += oracle.vertex_count(), corners += oracle.corner_count(), edges += oracle.edge_count();
      std::vector<double> cumulative;
      double area = 0;
      for (const Triangle& t : map.geometry.free_triangles)
        cumulative.push_back(area += std::max(0.0f, triangle_signed_area(t.a, t.b, t.c)));
      std::mt19937_64 rng(uint64_t(seed) * 7919 + 1);
      std::vector<OracleQuery> qs;
      for (int k = 0; k < queries; ++k)
        qs.push_back({sample_free_point(map.geometry, cumulative, rng), sample_free_point(map.geometry, cumulative, rng)});
      const double q0 = now();
      const std::vector<std::optional<double>> lengths = oracle.lengths(qs, {}, 1);
      query_s += now() - q0;
      nq += int64_t(qs.size());
      for (const auto& l : lengths) (l ? answered : unreachable) += 1;
    }
    families.push_back({{"family", family},
                        {"maps", maps},
                        {"mean_vertices", double(vertices) / maps},
                        {"mean_corners", double(corners) / maps},
                        {"mean_edges", double(edges) / maps},
                        {"build_ms_mean", 1e3 * build_s / maps},
                        {"build_ms_max", 1e3 * build_max_s},
                        {"queries", nq},
                        {"unreachable", unreachable},
                        {"query_us_mean", 1e6 * query_s / double(nq)}});
    std::cerr << family << " done\n";
  }
  json out{{"budget", budget_name(budget)},
           {"build_threads", resolve_threads(build_threads)},
           {"query_threads", 1},
           {"families", families}};
  std::cout << out.dump(2) << "\n";
  return 0;
}
