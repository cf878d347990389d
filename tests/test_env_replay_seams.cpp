// The unbounded regime's correctness and the seams a replay needs (map
// store, observe_states, outcomes): DESIGN sections 2 to 5 and 7.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cstring>
#include <map>
#include <memory>
#include <set>
#include <vector>

#include "core/error.h"
#include "core/predicates.h"
#include "env/batch_env.h"
#include "maps/map_view.h"
#include "env/random_policy.h"
#include "env/step_logic.h"
#include "env_test_util.h"
#include "maps/generators.h"
#include "maps/map.h"
#include "maps/prepared.h"

using namespace hexnav;

namespace {

template <class T>
T* data_of(BatchEnv& env, const char* name) {
  return static_cast<T*>(env.buffer(name).data);
}

std::vector<float> random_actions(int32_t B, uint64_t seed, uint32_t step) {
  std::vector<float> a(size_t(B) * 2);
  for (int32_t e = 0; e < B; ++e) {
    const Vec2 v = random_action(seed, uint32_t(e), step);
    a[size_t(2 * e)] = v.x;
    a[size_t(2 * e + 1)] = v.y;
  }
  return a;
}

// FNV-1a of row `e` of every observation buffer.
uint64_t row_hash(const std::vector<BufferView>& obs, int64_t e) {
  uint64_t h = 1469598103934665603ull;
  for (const BufferView& v : obs) {
    const int64_t row_bytes = v.bytes() / v.shape[0];
    h = test::fnv1a(static_cast<const uint8_t*>(v.data) + e * row_bytes, size_t(row_bytes), h);
  }
  return h;
}

std::vector<BufferView> observation_buffers_of(BatchEnv& env) {
  std::vector<BufferView> out;
  for (const BufferView& v : env.buffers()) {
    if (v.name.rfind("obs/", 0) == 0) out.push_back(v);
  }
  return out;
}

// A wall across D from border to border: the free space is two components.
std::shared_ptr<const Map> split_map() {
  Polygon wall;
  wall.outer = {{0.0, 0.48}, {1.0, 0.48}, {1.0, 0.52}, {0.0, 0.52}};
  return std::make_shared<const Map>(make_map({wall}, "split test map"));
}

// The test's own flood fill over the free triangles of the stored
// triangulation: triangles sharing two exactly equal vertices are
// neighbours (written independently of maps/components.cpp).
struct FloodFill {
  std::vector<Triangle> tris;
  std::vector<int> label;
  explicit FloodFill(const std::vector<Triangle>& free) : tris(free), label(free.size(), -1) {
    auto shared_vertices = [](const Triangle& a, const Triangle& b) {
      const Vec2 va[3] = {a.a, a.b, a.c}, vb[3] = {b.a, b.b, b.c};
      int n = 0;
      for (const Vec2& p : va) {
        for (const Vec2& q : vb) n += p.x == q.x && p.y == q.y;
      }
      return n;
    };
    int next = 0;
    for (size_t s = 0; s < tris.size(); ++s) {
      if (label[s] >= 0) continue;
      std::vector<size_t> stack = {s};
      label[s] = next;
      while (!stack.empty()) {
        const size_t t = stack.back();
        stack.pop_back();
        for (size_t u = 0; u < tris.size(); ++u) {
          if (label[u] < 0 && shared_vertices(tris[t], tris[u]) >= 2) {
            label[u] = next;
            stack.push_back(u);
          }
        }
      }
      ++next;
    }
  }
  int component_of(Vec2 p) const {
    for (size_t t = 0; t < tris.size(); ++t) {
      const Triangle& q = tris[t];
      if (orient2d(q.a, q.b, p) >= 0 && orient2d(q.b, q.c, p) >= 0 && orient2d(q.c, q.a, p) >= 0) return label[t];
    }
    return -1;
  }
};

EnvConfig unbounded_config(int32_t B, int32_t pool, int32_t refresh) {
  EnvConfig c;
  c.num_envs = B;
  c.regime = Regime::unbounded;
  c.pool_size = pool;
  c.refresh_steps = refresh;
  c.obs = ObsKind::none;
  c.seed = 1;
  return c;
}

}  // namespace

TEST_CASE("zero-action agents never collide across 20 refreshes of the unbounded pool", "[env][cpu][seams]") {
  EnvConfig c = unbounded_config(512, 64, 16);
  c.obs = ObsKind::hex;
  auto env = make_batch_env(c);
  const std::vector<float> zero(size_t(c.num_envs) * 2, 0.0f);
  const uint8_t* outcome = data_of<uint8_t>(*env, "outcome");
  int64_t collisions = 0;
  for (int t = 0; t < 20 * 16 + 1; ++t) {
    env->step(zero.data());
    for (int32_t e = 0; e < c.num_envs; ++e) collisions += outcome[e] == uint8_t(Outcome::collision);
    if (t % 40 == 0) {
      // the observation still matches the map id the state names
      const int32_t* ids = data_of<int32_t>(*env, "state/map_id");
      const float* x = data_of<float>(*env, "state/position");
      const float* g = data_of<float>(*env, "state/goal");
      const std::vector<BufferView> rebuilt = env->state_observation_buffers(c.num_envs);
      env->observe_states(ids, x, g, c.num_envs, rebuilt);
      const std::vector<BufferView> own = observation_buffers_of(*env);
      for (int32_t e = 0; e < c.num_envs; ++e) REQUIRE(row_hash(own, e) == row_hash(rebuilt, e));
    }
  }
  CHECK(collisions == 0);
  CHECK(env->stats().collisions == 0);
}

TEST_CASE("reset(seed) replays the same map ids and observations after other steps", "[env][cpu][seams]") {
  EnvConfig c = unbounded_config(16, 8, 4);
  c.obs = ObsKind::tris;
  c.tris.n_max = 32;
  auto env = make_batch_env(c);
  auto record = [&](uint64_t seed) {
    env->reset(seed);
    std::vector<uint64_t> trace;
    for (uint32_t t = 0; t < 30; ++t) {
      env->step(random_actions(c.num_envs, 5, t).data());
      const int32_t* ids = data_of<int32_t>(*env, "state/map_id");
      trace.insert(trace.end(), ids, ids + c.num_envs);
      trace.push_back(test::snapshot(*env).batch_hash());
      trace.push_back(row_hash(observation_buffers_of(*env), 0));
    }
    return trace;
  };
  const auto first = record(3);
  for (uint32_t t = 0; t < 50; ++t) env->step(random_actions(c.num_envs, 9, t).data());
  const auto other = record(4);
  const auto again = record(3);
  CHECK(first == again);
  CHECK(first != other);
}

TEST_CASE("sampled starts and goals lie in one component of the free space", "[env][cpu][seams]") {
  std::vector<std::pair<std::string, std::shared_ptr<const Map>>> maps = {{"split", split_map()}};
  for (uint64_t seed : {0, 1, 2}) {
    maps.emplace_back("dungeon " + std::to_string(seed),
                      std::make_shared<const Map>(generate_map("dungeon", seed, Budget{})));
  }
  int multi_component = 0;
  for (const auto& [name, map] : maps) {
    INFO(name);
    const PreparedMap p = prepare_map(*map);
    const MapView v = view_of(p);
    multi_component += v.num_components > 1;
    const FloodFill fill(map->geometry.free_triangles);
    StepParams sp;
    const auto blocked = [&](Vec2 a, Vec2 b) { return segment_blocked_grid(v, a, b); };
    const int episodes = name == "split" ? 10000 : 3400;
    for (int i = 0; i < episodes; ++i) {
      const RngStream rng{7, uint32_t(i % 97)};
      const float t = float(i % 11) / 10.0f;
      const StartGoal sg = sample_start_goal(v, rng, uint32_t(i), t, sp, blocked);
      const int a = fill.component_of(sg.start), b = fill.component_of(sg.goal);
      REQUIRE(a >= 0);
      REQUIRE(a == b);
    }
  }
  CHECK(multi_component >= 1);  // the split map at least
}

TEST_CASE("free-space components are labelled and reported", "[maps][seams]") {
  const PreparedMap p = prepare_map(*split_map());
  REQUIRE(p.component_area.size() == 2);
  CHECK(p.component_area[0] == Approx(0.48).epsilon(1e-6));
  CHECK(p.component_area[1] == Approx(0.48).epsilon(1e-6));
  for (size_t c = 0; c < 2; ++c) {
    CHECK(p.component_cdf[size_t(p.component_first[c + 1] - 1)] == 1.0f);
  }
  CHECK(std::is_sorted(p.free_component.begin(), p.free_component.end()));
}

TEST_CASE("two training seeds, and two ranks of one seed, see disjoint map streams", "[env][cpu][seams]") {
  EnvConfig c = unbounded_config(1, 4, 64);
  std::set<uint64_t> seen;
  for (uint64_t seed : {0, 1}) {
    for (int32_t rank : {0, 1}) {
      c.rank = rank;
      for (int64_t n = 0; n < 5000; ++n) CHECK(seen.insert(stream_map_seed(c, seed, n)).second);
    }
  }
  c.map_stream = MapStream::held_out;
  for (int64_t n = 0; n < 5000; ++n) CHECK(seen.insert(stream_map_seed(c, 0, n)).second);
  CHECK(stream_map_seed(c, 0, 0) == (uint64_t(1) << 63));
  c.map_stream = MapStream::training;
  CHECK_THROWS_WITH(stream_map_seed(c, uint64_t(1) << 23, 0), Catch::Contains("must be < 2^23"));

  // and the environments' pools hold different maps
  auto triangles_of_map0 = [&](uint64_t seed, int32_t rank) {
    EnvConfig e = unbounded_config(1, 2, 64);
    e.seed = seed;
    e.rank = rank;
    auto env = make_batch_env(e);
    return env->map_store().find(0).map->triangles.size() * 1000003 + env->map_store().find(1).map->triangles.size();
  };
  const auto a = triangles_of_map0(0, 0), b = triangles_of_map0(1, 0), d = triangles_of_map0(0, 1);
  CHECK((a != b || a != d));
}

TEST_CASE("observations of stored states equal the environment's own, bit for bit, in every regime",
          "[env][cpu][seams]") {
  for (ObsKind kind : {ObsKind::hex, ObsKind::tris, ObsKind::raster}) {
    for (int regime = 0; regime < 3; ++regime) {
      EnvConfig c;
      c.num_envs = 64;
      c.seed = 5;
      c.obs = kind;
      c.hex.M = 12;
      c.hex.K_cell = 16;
      c.tris.n_max = 64;
      c.raster.G = 32;
      c.raster.P = 24;
      c.task.t_max = 40;
      if (regime == 0) {
        c.maps = {split_map(), std::make_shared<const Map>(generate_map("forest", 4, Budget{}))};
      } else if (regime == 1) {
        c.regime = Regime::bounded;
        c.bounded_seeds = 8;
      } else {
        c.regime = Regime::unbounded;
        c.pool_size = 24;
        c.refresh_steps = 20;
      }
      INFO("kind " << int(kind) << " regime " << regime);
      auto env = make_batch_env(c);
      std::vector<int32_t> ids;
      std::vector<float> x, g;
      std::vector<uint64_t> hashes;
      const std::vector<BufferView> own = observation_buffers_of(*env);
      for (uint32_t t = 0; t < 160; ++t) {  // 10240 states, 8 refreshes when unbounded
        env->step(random_actions(c.num_envs, 3, t).data());
        const int32_t* id = data_of<int32_t>(*env, "state/map_id");
        const float* p = data_of<float>(*env, "state/position");
        const float* q = data_of<float>(*env, "state/goal");
        env->map_store().pin(id, c.num_envs);  // the test is the replay: it pins what it stores
        ids.insert(ids.end(), id, id + c.num_envs);
        x.insert(x.end(), p, p + 2 * c.num_envs);
        g.insert(g.end(), q, q + 2 * c.num_envs);
        for (int32_t e = 0; e < c.num_envs; ++e) hashes.push_back(row_hash(own, e));
      }
      const int64_t n = int64_t(ids.size());
      const std::vector<BufferView> rebuilt = env->state_observation_buffers(n);
      env->observe_states(ids.data(), x.data(), g.data(), n, rebuilt);
      int64_t equal = 0;
      for (int64_t i = 0; i < n; ++i) equal += row_hash(rebuilt, i) == hashes[size_t(i)];
      CHECK(equal == n);
      if (regime == 2) CHECK(env->stats().maps_generated > c.pool_size + 5);
      env->map_store().unpin(ids.data(), n);
    }
  }
}

TEST_CASE("an unbounded run whose holder releases old maps stays within the map store's bound", "[env][cpu][seams]") {
  EnvConfig c = unbounded_config(64, 32, 8);
  c.task.t_max = 24;
  // the pool, plus the maps a window of 16 steps references, with room to spare
  c.map_store_bytes = 0;
  auto probe = make_batch_env(c);
  const int64_t per_map = probe->map_store().stats().bytes / probe->map_store().stats().maps;
  probe.reset();
  c.map_store_bytes = per_map * 4 * (32 + 2 * 64);
  auto env = make_batch_env(c);
  std::vector<std::vector<int32_t>> window;
  int64_t most = 0;
  for (uint32_t t = 0; t < 20 * 8; ++t) {
    env->step(random_actions(c.num_envs, 2, t).data());
    const int32_t* id = data_of<int32_t>(*env, "state/map_id");
    env->map_store().pin(id, c.num_envs);
    window.emplace_back(id, id + c.num_envs);
    if (window.size() > 16) {
      env->map_store().unpin(window.front().data(), int64_t(window.front().size()));
      window.erase(window.begin());
    }
    const MapStoreStats s = env->map_store().stats();
    REQUIRE(s.bytes <= c.map_store_bytes);
    most = std::max(most, s.maps);
  }
  CHECK(most <= 32 + 16 * 64);
  CHECK(env->stats().maps_generated >= 32 + 20);
  // a holder that never releases runs into the bound with a clear error
  EnvConfig tight = c;
  tight.map_store_bytes = per_map * 34;
  auto small = make_batch_env(tight);
  bool failed = false;
  try {
    for (uint32_t t = 0; t < 200; ++t) {
      small->step(random_actions(c.num_envs, 2, t).data());
      small->map_store().pin(data_of<int32_t>(*small, "state/map_id"), c.num_envs);
    }
  } catch (const Error& e) {
    failed = true;
    CHECK_THAT(e.what(), Catch::Contains("map_store_bytes") && Catch::Contains("pins"));
  }
  CHECK(failed);
}

TEST_CASE("the outcome buffer agrees with terminated, truncated and reward on every step", "[env][cpu][seams]") {
  EnvConfig c;
  c.num_envs = 256;
  c.regime = Regime::bounded;
  c.bounded_seeds = 4;
  c.obs = ObsKind::none;
  c.task.t_max = 30;
  auto env = make_batch_env(c);
  const uint8_t* outcome = data_of<uint8_t>(*env, "outcome");
  const uint8_t* terminated = data_of<uint8_t>(*env, "terminated");
  const uint8_t* truncated = data_of<uint8_t>(*env, "truncated");
  const float* reward = data_of<float>(*env, "reward");
  int64_t counts[4] = {0, 0, 0, 0};
  for (uint32_t t = 0; t < 200; ++t) {
    std::vector<float> a = random_actions(c.num_envs, 4, t);
    for (int32_t e = 0; e < c.num_envs / 2; ++e) a[size_t(2 * e)] = 1.0f, a[size_t(2 * e + 1)] = 0.0f;  // straight
    env->step(a.data());
    for (int32_t e = 0; e < c.num_envs; ++e) {
      const Outcome o = Outcome(outcome[e]);
      REQUIRE(int(outcome[e]) <= 3);
      ++counts[outcome[e]];
      REQUIRE((reward[e] == 1.0f) == (o == Outcome::success));
      REQUIRE(bool(terminated[e]) == (o == Outcome::success || o == Outcome::collision));
      REQUIRE(bool(truncated[e]) == (o == Outcome::timeout));
    }
  }
  const EnvStats s = env->stats();
  CHECK(s.successes == counts[1]);
  CHECK(s.collisions == counts[2]);
  CHECK(s.truncations == counts[3]);
  CHECK(counts[1] > 0);
  CHECK(counts[2] > 0);
  CHECK(counts[3] > 0);
}

TEST_CASE("observe_states rejects bad input by name and writes nothing", "[env][cpu][seams][errors]") {
  EnvConfig c;
  c.num_envs = 4;
  c.maps = {split_map()};
  c.obs = ObsKind::hex;
  auto env = make_batch_env(c);
  std::vector<BufferView> out = env->state_observation_buffers(2);
  for (const BufferView& v : out) std::memset(v.data, 0xab, size_t(v.bytes()));
  auto untouched = [&] {
    for (const BufferView& v : out) {
      const uint8_t* p = static_cast<const uint8_t*>(v.data);
      for (int64_t i = 0; i < v.bytes(); ++i) {
        if (p[i] != 0xab) return false;
      }
    }
    return true;
  };
  int32_t ids[2] = {0, 0};
  float x[4] = {0.2f, 0.2f, 0.3f, 0.3f}, g[4] = {0.8f, 0.2f, 0.6f, 0.3f};
  int32_t unknown[2] = {0, 7};
  CHECK_THROWS_WITH(env->observe_states(unknown, x, g, 2, out), Catch::Contains("map_ids[1] = 7"));
  float nan_x[4] = {0.2f, 0.2f, std::nanf(""), 0.3f};
  CHECK_THROWS_WITH(env->observe_states(ids, nan_x, g, 2, out), Catch::Contains("positions[1]"));
  float at_goal[4] = {0.8f, 0.2f, 0.3f, 0.3f};
  CHECK_THROWS_WITH(env->observe_states(ids, at_goal, g, 2, out), Catch::Contains("at its goal"));
  std::vector<BufferView> wrong = out;
  wrong[0].dtype = DType::uint8;
  CHECK_THROWS_WITH(env->observe_states(ids, x, g, 2, wrong), Catch::Contains("dtype"));
  wrong = out;
  wrong[1].shape[0] = 3;
  CHECK_THROWS_WITH(env->observe_states(ids, x, g, 2, wrong), Catch::Contains("shape"));
  wrong = out;
  wrong[2].device = DeviceKind::cuda;
  CHECK_THROWS_WITH(env->observe_states(ids, x, g, 2, wrong), Catch::Contains("cuda"));
  CHECK_THROWS_WITH(env->observe_states(ids, x, g, 3, out), Catch::Contains("shape"));
  CHECK(untouched());
  CHECK_NOTHROW(env->observe_states(nullptr, nullptr, nullptr, 0, env->state_observation_buffers(0)));
  CHECK(untouched());
  env->observe_states(ids, x, g, 2, out);
  CHECK_FALSE(untouched());
  // pins of unknown maps are refused, changing nothing
  const MapStoreStats before = env->map_store().stats();
  CHECK_THROWS_WITH(env->map_store().pin(unknown, 2), Catch::Contains("map id 7"));
  CHECK_THROWS_WITH(env->map_store().unpin(unknown, 2), Catch::Contains("map id 7"));
  CHECK(env->map_store().stats().pins == before.pins);
}
