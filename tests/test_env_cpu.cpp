#include <catch2/catch.hpp>

#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "core/error.h"
#include "env/batch_env.h"
#include "env/random_policy.h"
#include "env_test_util.h"
#include "maps/map.h"

using namespace hexnav;

namespace {

std::string run_command(const std::string& cmd) {
  std::string out;
  FILE* p = popen(cmd.c_str(), "r");
  REQUIRE(p != nullptr);
  char buf[4096];
  while (size_t n = fread(buf, 1, sizeof(buf), p)) out.append(buf, n);
  const int status = pclose(p);
  INFO(cmd);
  REQUIRE(status == 0);
  return out;
}

// A map with one small square obstacle in a corner: most of D is open.
std::shared_ptr<const Map> open_map() {
  Polygon square;
  square.outer = {{0.9, 0.9}, {0.95, 0.9}, {0.95, 0.95}, {0.9, 0.95}};
  return std::make_shared<const Map>(make_map({square}, "open test map"));
}

EnvConfig open_config(int32_t B) {
  EnvConfig c;
  c.num_envs = B;
  c.maps = {open_map()};
  c.obs = ObsKind::none;
  c.reset.fixed_difficulty = 0.0f;
  c.seed = 11;
  return c;
}

}  // namespace

TEST_CASE("trajectories are identical with one thread and with all threads, in separate processes",
          "[env][cpu][determinism]") {
  for (int B : {1, 255, 256, 257, 4097}) {
    const std::string tool = HEXNAV_TRAJECTORY_HASHES;
    const std::string obs = B <= 257 ? "hex" : "none";
    const std::string args = " " + std::to_string(B) + " %d 40 7 " + obs;
    char one[512], all[512];
    std::snprintf(one, sizeof(one), (tool + args).c_str(), 1);
    std::snprintf(all, sizeof(all), (tool + args).c_str(), 0);
    const std::string a = run_command(one), b = run_command(all);
    INFO("B = " << B);
    CHECK(a.size() > size_t(B) * 10);
    CHECK(a == b);
  }
}

TEST_CASE("the same seed gives the same episodes and another seed other ones", "[env][cpu][determinism]") {
  auto run = [](uint64_t seed) {
    EnvConfig c = open_config(64);
    c.seed = seed;
    c.reset.fixed_difficulty = -1.0f;
    auto env = make_batch_env(c);
    std::vector<float> a(128);
    for (int t = 0; t < 50; ++t) {
      for (int e = 0; e < 64; ++e) {
        const Vec2 v = random_action(seed, uint32_t(e), uint32_t(t));
        a[size_t(2 * e)] = v.x;
        a[size_t(2 * e + 1)] = v.y;
      }
      env->step(a.data());
    }
    return test::snapshot(*env).batch_hash();
  };
  CHECK(run(5) == run(5));
  CHECK(run(5) != run(6));
}

// Hand-checked episodes on an open map at difficulty 0: a straight walk ends
// in success at the predicted step, standing still is truncated at t_max, and
// walking away from the goal ends in a collision with D's border. Each
// reports the pre-reset final state and starts a new episode in the same step.
TEST_CASE("auto-reset reports the right final states", "[env][cpu][autoreset]") {
  EnvConfig c = open_config(3);
  c.task.t_max = 400;
  auto env = make_batch_env(c);
  const float alpha = c.task.alpha, eps = c.task.epsilon;

  auto pos = [&](int e) {
    const float* p = static_cast<const float*>(env->buffer("state/position").data);
    return Vec2{p[2 * e], p[2 * e + 1]};
  };
  auto goal = [&](int e) {
    const float* p = static_cast<const float*>(env->buffer("state/goal").data);
    return Vec2{p[2 * e], p[2 * e + 1]};
  };
  const uint8_t* terminated = static_cast<const uint8_t*>(env->buffer("terminated").data);
  const uint8_t* truncated = static_cast<const uint8_t*>(env->buffer("truncated").data);
  const float* reward = static_cast<const float*>(env->buffer("reward").data);
  const float* final_pos = static_cast<const float*>(env->buffer("final/position").data);
  const float* final_goal = static_cast<const float*>(env->buffer("final/goal").data);
  const int32_t* step_count = static_cast<const int32_t*>(env->buffer("state/step_count").data);
  const uint32_t* episode = static_cast<const uint32_t*>(env->buffer("state/episode").data);

  // env 0 walks straight at the goal: predicted steps from the start distance
  const Vec2 start0 = pos(0), goal0 = goal(0);
  const double L0 = std::hypot(double(goal0.x) - start0.x, double(goal0.y) - start0.y);
  const int predicted = int(std::ceil((L0 - eps) / alpha));
  const double margin = std::fabs((L0 - eps) / alpha - std::round((L0 - eps) / alpha));

  struct Row {
    int steps = -1;
    bool success = false, collision = false, truncation = false;
    Vec2 final_position, final_goal, before;
    uint32_t next_episode = 0;
    int32_t next_step_count = -1;
  } rows[3];
  const float actions_template[6] = {1.0f, 0.0f, 0.0f, 0.0f, -1.0f, 0.0f};
  for (int t = 1; t <= 400; ++t) {
    Vec2 before[3] = {pos(0), pos(1), pos(2)};
    env->step(actions_template);
    for (int e = 0; e < 3; ++e) {
      if (rows[e].steps >= 0) continue;
      if (terminated[e] || truncated[e]) {
        rows[e].steps = t;
        rows[e].success = reward[e] == 1.0f;
        rows[e].collision = terminated[e] && reward[e] == 0.0f;
        rows[e].truncation = truncated[e] != 0;
        rows[e].final_position = {final_pos[2 * e], final_pos[2 * e + 1]};
        rows[e].final_goal = {final_goal[2 * e], final_goal[2 * e + 1]};
        rows[e].before = before[e];
        rows[e].next_episode = episode[e];
        rows[e].next_step_count = step_count[e];
      }
    }
  }
  // the golden table
  //   env 0: success after ceil((L - eps) / alpha) steps, final position within eps of the goal
  //   env 1: truncation after exactly t_max steps, final position = start
  //   env 2: collision with the border of D, final position = the position before the refused move
  const Row& r0 = rows[0];
  CHECK(r0.success);
  CHECK_FALSE(r0.truncation);
  if (margin > 1e-4) CHECK(r0.steps == predicted);
  CHECK(std::hypot(double(r0.final_position.x) - goal0.x, double(r0.final_position.y) - goal0.y) < eps);
  CHECK(r0.final_goal == goal0);
  CHECK(r0.next_episode == 1);
  CHECK(r0.next_step_count == 0);

  const Row& r1 = rows[1];
  CHECK(r1.truncation);
  CHECK_FALSE(r1.success);
  CHECK_FALSE(r1.collision);
  CHECK(r1.steps == c.task.t_max);
  CHECK(r1.next_episode == 1);

  const Row& r2 = rows[2];
  CHECK(r2.collision);
  CHECK_FALSE(r2.truncation);
  CHECK(r2.final_position == r2.before);
  const Vec2 g2 = r2.final_goal;
  const float dx = g2.x - r2.before.x, dy = g2.y - r2.before.y, L = std::sqrt(dx * dx + dy * dy);
  const Vec2 refused{r2.before.x - alpha * dx / L, r2.before.y - alpha * dy / L};
  CHECK_FALSE(point_inside_domain(refused));
  CHECK(r2.next_episode == 1);
}

TEST_CASE("a non-finite action is rejected and changes no state", "[env][cpu][errors]") {
  auto env = make_batch_env(open_config(4));
  const uint64_t before = test::snapshot(*env).batch_hash();
  for (float bad : {std::nanf(""), INFINITY, -INFINITY}) {
    std::vector<float> a(8, 0.5f);
    a[5] = bad;
    try {
      env->step(a.data());
      FAIL("no error");
    } catch (const Error& e) {
      CHECK_THAT(e.what(), Catch::Contains("actions[2][1]"));
      CHECK_THAT(e.what(), Catch::Contains("not finite"));
    }
    CHECK(test::snapshot(*env).batch_hash() == before);
  }
  // out-of-box actions are clipped, not rejected
  std::vector<float> big(8, 40.0f);
  CHECK_NOTHROW(env->step(big.data()));
}

TEST_CASE("impossible settings are rejected with the setting's name", "[env][cpu][errors]") {
  struct Case {
    const char* name;
    void (*apply)(EnvConfig&);
  };
  const Case cases[] = {
      {"M = 0", [](EnvConfig& c) { c.hex.M = 0; }},
      {"s = 0", [](EnvConfig& c) { c.hex.s = 0.0f; }},
      {"s = -1", [](EnvConfig& c) { c.hex.s = -1.0f; }},
      {"K_cell = 0", [](EnvConfig& c) { c.hex.K_cell = 0; }},
      {"R = -1", [](EnvConfig& c) { c.hex.R = -1; }},
      {"empty", [](EnvConfig& c) { c.generators.clear(); }},
      {"unknown generator \"nope\"", [](EnvConfig& c) { c.generators = {"forest", "nope"}; }},
      {"num_envs = 0", [](EnvConfig& c) { c.num_envs = 0; }},
      {"alpha = nan", [](EnvConfig& c) { c.task.alpha = std::nanf(""); }},
      {"fixed_difficulty = 2", [](EnvConfig& c) { c.reset.fixed_difficulty = 2.0f; }},
  };
  for (const Case& k : cases) {
    EnvConfig c;
    c.num_envs = 2;
    c.regime = Regime::bounded;
    c.bounded_seeds = 1;
    k.apply(c);
    INFO(k.name);
    CHECK_THROWS_WITH(make_batch_env(c), Catch::Contains(k.name));
  }
}

TEST_CASE("the curriculum follows the batch-aware update rule", "[env][curriculum]") {
  Curriculum c;
  CHECK(curriculum_update(c, 0, 0).mean == c.mean);
  // n = 10 finished, all successes: w = 1 - 0.99^10
  const double w = 1.0 - std::pow(0.99, 10);
  const Curriculum d = curriculum_update(c, 10, 10);
  CHECK(d.ema == Approx(0.7 + w * (1.0 - 0.7)).epsilon(1e-6));
  CHECK(d.mean == Approx(0.05 * w * (d.ema - 0.7)).epsilon(1e-5));
  // failures push the mean down, clipped at 0
  CHECK(curriculum_update(c, 100, 0).mean == 0.0f);
  CHECK(pow_by_squaring(0.99f, 0) == 1.0f);
  CHECK(pow_by_squaring(2.0f, 10) == 1024.0f);
}

TEST_CASE("difficulty draws have the curriculum's mean and the 5% extremes", "[env][curriculum]") {
  const RngStream rng{3, 0};
  int zeros = 0, ones = 0;
  double sum = 0;
  const int n = 20000;
  for (int i = 0; i < n; ++i) {
    const float t = draw_difficulty(rng, uint32_t(i), 0.5f, -1.0f);
    REQUIRE(t >= 0.0f);
    REQUIRE(t <= 1.0f);
    zeros += t == 0.0f;
    ones += t == 1.0f;
    sum += t;
  }
  CHECK(double(zeros) / n == Approx(0.05).margin(0.01));
  CHECK(double(ones) / n == Approx(0.05).margin(0.01));
  CHECK(sum / n == Approx(0.5).margin(0.01));
  CHECK(draw_difficulty(rng, 1, 0.5f, 0.25f) == 0.25f);
}

TEST_CASE("resets sample starts and goals at clearance, in the distance band", "[env][reset]") {
  EnvConfig c = open_config(512);
  auto env = make_batch_env(c);
  const test::StateSnapshot s = test::snapshot(*env);
  for (int e = 0; e < 512; ++e) {
    const Vec2 p{s.position[size_t(2 * e)], s.position[size_t(2 * e + 1)]};
    const Vec2 g{s.goal[size_t(2 * e)], s.goal[size_t(2 * e + 1)]};
    const float d = std::hypot(g.x - p.x, g.y - p.y);
    INFO("env " << e);
    CHECK(d >= 0.05f);  // difficulty 0: band [0.05, 0.20]
    CHECK(d <= 0.20f);
    CHECK(distance_to_border(p) >= c.task.alpha / 4);
    CHECK(distance_to_border(g) >= c.task.alpha / 4);
  }
}

TEST_CASE("the unbounded regime reports fresh maps and generated maps", "[env][cpu][pool]") {
  EnvConfig c;
  c.num_envs = 32;
  c.obs = ObsKind::none;
  c.regime = Regime::unbounded;
  c.pool_size = 8;
  c.refresh_steps = 4;
  c.budget = parse_budget("simple");
  c.task.t_max = 8;
  auto env = make_batch_env(c);
  std::vector<float> a(64);
  for (int t = 0; t < 40; ++t) {
    for (int e = 0; e < 32; ++e) {
      const Vec2 v = random_action(1, uint32_t(e), uint32_t(t));
      a[size_t(2 * e)] = v.x;
      a[size_t(2 * e + 1)] = v.y;
    }
    env->step(a.data());
  }
  const EnvStats st = env->stats();
  CHECK(st.resets > 0);
  CHECK(st.fresh_resets > 0);
  CHECK(st.fresh_resets <= st.resets);
  CHECK(st.maps_generated > 8);  // refreshes pulled new stream maps
  const test::StateSnapshot s = test::snapshot(*env);
  int32_t max_id = 0;
  for (int32_t id : s.map_id) max_id = std::max(max_id, id);
  CHECK(max_id >= 8);  // episodes run on maps beyond the initial pool
}
