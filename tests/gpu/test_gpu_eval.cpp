// The evaluation protocol's episodes on the CUDA backend: for the reference
// policies (actions computed on the host), the same seed gives the same
// episodes as the CPU backend, bit for bit, and the same report.
#include <cstring>

#include "eval/protocol.h"
#include "gpu_test_util.h"
#include "maps/generators.h"

using namespace hexnav;
using namespace hexnav::eval;

namespace {

std::vector<std::shared_ptr<const Map>> some_maps() {
  std::vector<std::shared_ptr<const Map>> maps;
  for (const char* g : {"forest", "ruins", "office", "maze"}) {
    for (uint64_t seed : {0, 7}) maps.push_back(std::make_shared<const Map>(generate_map(g, seed, parse_budget("complex"))));
  }
  return maps;
}

}  // namespace

TEST_CASE("reference-policy episodes are the same on CUDA and the CPU for the same seed", "[gpu][eval]") {
  HEXNAV_REQUIRE_GPU();
  const auto maps = some_maps();
  for (int32_t B : {1, 257, 1024}) {
    for (float t : {0.0f, 0.5f, 1.0f}) {
      for (int which = 0; which < 2; ++which) {
        EpisodeSettings s;
        s.episodes = B;
        s.seed = 21;
        s.difficulty = t;
        s.record_paths = 4;
        s.backend = Backend::cpu;
        std::unique_ptr<Policy> cpu_policy = which ? make_random_policy(3) : make_straight_policy();
        const std::vector<Episode> cpu = run_episodes(maps, s, *cpu_policy);
        s.backend = Backend::cuda;
        std::unique_ptr<Policy> gpu_policy = which ? make_random_policy(3) : make_straight_policy();
        const std::vector<Episode> gpu = run_episodes(maps, s, *gpu_policy);
        REQUIRE(cpu.size() == gpu.size());
        for (size_t e = 0; e < cpu.size(); ++e) {
          INFO("B = " << B << ", t = " << t << ", policy " << (which ? "random" : "straight") << ", episode " << e);
          CHECK(cpu[e].map == gpu[e].map);
          CHECK(std::memcmp(&cpu[e].start, &gpu[e].start, sizeof(Vec2)) == 0);
          CHECK(std::memcmp(&cpu[e].goal, &gpu[e].goal, sizeof(Vec2)) == 0);
          CHECK(cpu[e].outcome == gpu[e].outcome);
          CHECK(cpu[e].length == gpu[e].length);
          CHECK(cpu[e].path_length == gpu[e].path_length);  // sums of the same float positions
          CHECK(cpu[e].path.size() == gpu[e].path.size());
        }
      }
    }
  }
}

TEST_CASE("a protocol run of the references gives the same report on CUDA and the CPU", "[gpu][eval]") {
  HEXNAV_REQUIRE_GPU();
  RunRecord setting;
  setting.regime = "bounded";
  setting.bounded_seeds = 8;
  ProtocolSettings s;
  s.difficulties = {0.2f, 0.8f};
  s.episodes = 300;
  s.maps = 12;
  std::vector<PolicyEntry> entries(2);
  entries[0].label = "straight";
  entries[0].reference = true;
  entries[0].run = setting;
  entries[0].make = [] { return make_straight_policy(); };
  entries[1].label = "random";
  entries[1].reference = true;
  entries[1].run = setting;
  entries[1].make = [] { return make_random_policy(0); };
  s.backend = Backend::cpu;
  EvalReport cpu = evaluate(entries, s);
  s.backend = Backend::cuda;
  EvalReport gpu = evaluate(entries, s);
  REQUIRE(cpu.rows.size() == gpu.rows.size());
  for (size_t i = 0; i < cpu.rows.size(); ++i) {
    const Metrics& a = cpu.rows[i].metrics;
    const Metrics& b = gpu.rows[i].metrics;
    INFO("row " << i << " " << split_name(cpu.rows[i].split) << " " << cpu.rows[i].family);
    CHECK(a.successes == b.successes);
    CHECK(a.collisions == b.collisions);
    CHECK(a.timeouts == b.timeouts);
    CHECK(a.episode_length == b.episode_length);
    CHECK(std::memcmp(&a.efficiency, &b.efficiency, sizeof(double)) == 0);
  }
}
