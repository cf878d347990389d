// The CUDA backend against the CPU backend: same seed, same random maps of
// all eight families, same random action stream. DESIGN section 7 promises
// bit-identical episodes and observations, so every comparison is exact; a
// difference would be a bug, not a tolerance to widen.
#include <cstdlib>
#include <cstring>
#include <sstream>

#include "env/random_policy.h"
#include "gpu_test_util.h"
#include "maps/generators.h"

using namespace hexnav;

namespace {

EnvConfig parity_config(int32_t B, ObsKind obs, Backend backend, float fixed_difficulty = -1.0f) {
  EnvConfig c;
  c.reset.fixed_difficulty = fixed_difficulty;
  c.num_envs = B;
  c.backend = backend;
  c.obs = obs;
  c.seed = 20261213;
  c.generators = generator_names();  // all eight families
  c.regime = Regime::bounded;
  c.bounded_seeds = 2;
  c.task.t_max = 64;  // many episodes, so resets and the curriculum are exercised
  c.observe_on_step = false;  // observations are built (and compared) every obs_every steps
  return c;
}

void random_actions(uint64_t seed, int32_t B, int32_t step, std::vector<float>& out) {
  for (int32_t e = 0; e < B; ++e) {
    const Vec2 a = random_action(seed, uint32_t(e), uint32_t(step));
    out[size_t(2 * e)] = a.x;
    out[size_t(2 * e + 1)] = a.y;
  }
}

// First differing element of two byte ranges, as a readable message.
std::string first_difference(const std::string& name, const void* a, const void* b, size_t bytes, size_t row) {
  const auto* x = static_cast<const uint8_t*>(a);
  const auto* y = static_cast<const uint8_t*>(b);
  for (size_t i = 0; i < bytes; ++i) {
    if (x[i] != y[i]) {
      std::ostringstream s;
      s << name << ": first difference at byte " << i << " (environment " << i / row << ")";
      return s.str();
    }
  }
  return "";
}

void compare_observations(BatchEnv& cpu, BatchEnv& gpu) {
  cpu.observe();
  gpu.observe();
  gpu.synchronize();
  for (const BufferView& v : cpu.buffers()) {
    if (v.name.rfind("obs/", 0) != 0) continue;
    const BufferView g = gpu.buffer(v.name);
    REQUIRE(g.bytes() == v.bytes());
    std::vector<uint8_t> host(size_t(g.bytes()));
    test::copy_from_device(host.data(), g.data, host.size());
    const std::string diff = first_difference(v.name, v.data, host.data(), host.size(),
                                              size_t(v.bytes() / v.shape[0]));
    INFO(diff);
    CHECK(diff.empty());
  }
}

void compare_rollouts(int32_t B, int32_t steps, ObsKind obs, int32_t obs_every, float fixed_difficulty = -1.0f) {
  auto cpu = make_batch_env(parity_config(B, obs, Backend::cpu, fixed_difficulty));
  auto gpu = make_batch_env(parity_config(B, obs, Backend::cuda, fixed_difficulty));
  std::vector<float> a(size_t(B) * 2);
  test::DeviceFloats d_a(a.size());
  auto same_state = [&](int32_t step) {
    const test::StateSnapshot s = test::snapshot(*cpu), g = test::device_snapshot(*gpu);
    if (s.batch_hash() == g.batch_hash()) return true;
    for (int32_t e = 0; e < B; ++e) {
      if (s.env_hash(e, 0) != g.env_hash(e, 0)) {
        FAIL_CHECK("B = " << B << ", step " << step << ": environment " << e << " differs: cpu position ("
                          << s.position[size_t(2 * e)] << ", " << s.position[size_t(2 * e + 1)] << ") gpu ("
                          << g.position[size_t(2 * e)] << ", " << g.position[size_t(2 * e + 1)] << "), map "
                          << s.map_id[size_t(e)] << " / " << g.map_id[size_t(e)]);
        return false;
      }
    }
    FAIL_CHECK("B = " << B << ", step " << step << ": curriculum differs: cpu " << s.curriculum.mean << " gpu "
                      << g.curriculum.mean);
    return false;
  };
  REQUIRE(same_state(0));
  if (obs != ObsKind::none) compare_observations(*cpu, *gpu);
  for (int32_t t = 0; t < steps; ++t) {
    random_actions(7, B, t, a);
    cpu->step(a.data());
    d_a.upload(a);
    gpu->step(d_a.ptr);
    if (!same_state(t + 1)) return;
    if (obs != ObsKind::none && (t + 1) % obs_every == 0) compare_observations(*cpu, *gpu);
  }
  const EnvStats sc = cpu->stats(), sg = gpu->stats();
  CHECK(sc.resets == sg.resets);
  CHECK(sc.collisions == sg.collisions);
  CHECK(sc.successes == sg.successes);
  CHECK(sc.truncations == sg.truncations);
  CHECK(sc.resets > 0);
}

// HEXNAV_RESET_GROUP_WARPS set for a scope (unset again if a check fails).
struct ScopedGroupWarps {
  explicit ScopedGroupWarps(const char* warps) { setenv("HEXNAV_RESET_GROUP_WARPS", warps, 1); }
  ~ScopedGroupWarps() { unsetenv("HEXNAV_RESET_GROUP_WARPS"); }
};

}  // namespace

TEST_CASE("CUDA and CPU backends produce identical episodes and HEX observations", "[gpu][parity]") {
  HEXNAV_REQUIRE_GPU();
  for (int32_t B : {1, 255, 256, 257, 4097}) {
    INFO("B = " << B);
    compare_rollouts(B, 10000, ObsKind::hex, 100);
  }
}

TEST_CASE("CUDA and CPU backends agree at B = 65536 for 200 steps", "[gpu][parity][large]") {
  HEXNAV_REQUIRE_GPU();
  compare_rollouts(65536, 200, ObsKind::hex, 100);
}

TEST_CASE("CUDA and CPU resets agree at the hardest difficulty", "[gpu][parity]") {
  // Under random actions the curriculum stays near t = 0, where most resets
  // pass within one round of 32 tries. At t = 1 half the resets ask for no
  // line of sight and a quarter for a periphery start, the distance band is
  // [0.35, 1.2], and the warp sampler's later rounds and levels run often.
  HEXNAV_REQUIRE_GPU();
  compare_rollouts(257, 2000, ObsKind::hex, 100, /*fixed_difficulty=*/1.0f);
}

TEST_CASE("CUDA resets give the same episodes with 1, 2 or 4 warps per reset", "[gpu][parity]") {
  // The group width only changes how many tries run at once, never which
  // try is taken. At t = 1 the later rounds, levels and the group line of
  // sight all run; B = 257 gets 4 warps per reset when the width is free.
  HEXNAV_REQUIRE_GPU();
  for (const char* warps : {"1", "2", "4"}) {
    INFO("HEXNAV_RESET_GROUP_WARPS = " << warps);
    const ScopedGroupWarps fixed(warps);
    compare_rollouts(257, 500, ObsKind::none, 100, /*fixed_difficulty=*/1.0f);
  }
}

TEST_CASE("HEXNAV_RESET_GROUP_WARPS other than 1, 2 or 4 is refused with its value", "[gpu][errors]") {
  HEXNAV_REQUIRE_GPU();
  const ScopedGroupWarps fixed("3");
  CHECK_THROWS_WITH(make_batch_env(parity_config(8, ObsKind::none, Backend::cuda)),
                    Catch::Contains("HEXNAV_RESET_GROUP_WARPS = '3'"));
}

TEST_CASE("CUDA and CPU TRIS and RASTER observations are identical", "[gpu][parity]") {
  HEXNAV_REQUIRE_GPU();
  compare_rollouts(257, 300, ObsKind::tris, 100);
  compare_rollouts(257, 300, ObsKind::raster, 100);
}

TEST_CASE("the unbounded regime's pool refresh gives the same episodes on both backends", "[gpu][parity]") {
  HEXNAV_REQUIRE_GPU();
  const int32_t B = 300;
  auto config = [&](Backend b) {
    EnvConfig c = parity_config(B, ObsKind::hex, b);
    c.regime = Regime::unbounded;
    c.seed = 1213;  // the unbounded regime takes seeds below 2^23 (its map seed stream)
    c.generators = {"forest", "ruins"};
    c.pool_size = 16;
    c.refresh_steps = 16;
    c.task.t_max = 32;
    return c;
  };
  auto cpu = make_batch_env(config(Backend::cpu));
  auto gpu = make_batch_env(config(Backend::cuda));
  std::vector<float> a(size_t(B) * 2);
  test::DeviceFloats d_a(a.size());
  for (int32_t t = 0; t < 200; ++t) {
    random_actions(3, B, t, a);
    cpu->step(a.data());
    d_a.upload(a);
    gpu->step(d_a.ptr);
    const test::StateSnapshot s = test::snapshot(*cpu), g = test::device_snapshot(*gpu);
    INFO("step " << t);
    REQUIRE(s.batch_hash() == g.batch_hash());
  }
  compare_observations(*cpu, *gpu);
  CHECK(cpu->stats().fresh_resets == gpu->stats().fresh_resets);
  CHECK(gpu->stats().maps_generated > 16);
}
