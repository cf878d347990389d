// Prints one trajectory hash per environment (one line each) for a seeded
// random-policy rollout: run by the determinism test in separate processes
// with different thread counts.
//   hexnav_trajectory_hashes ENVS THREADS STEPS SEED [OBS]
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>
#include <vector>

#include "env/batch_env.h"
#include "env/random_policy.h"
#include "env_test_util.h"

int main(int argc, char** argv) {
  using namespace hexnav;
  if (argc < 5) {
    std::fprintf(stderr, "usage: %s ENVS THREADS STEPS SEED [hex|none]\n", argv[0]);
    return 2;
  }
  try {
    EnvConfig c;
    c.num_envs = std::atoi(argv[1]);
    c.num_threads = std::atoi(argv[2]);
    const int steps = std::atoi(argv[3]);
    c.seed = std::strtoull(argv[4], nullptr, 10);
    c.obs = argc > 5 && std::string(argv[5]) == "hex" ? ObsKind::hex : ObsKind::none;
    c.regime = Regime::unbounded;
    c.pool_size = 6;
    c.refresh_steps = 8;
    c.generator_threads = 2;
    c.task.t_max = 24;  // many episodes end in a short run
    auto env = make_batch_env(c);
    std::vector<uint64_t> h(size_t(c.num_envs), 1469598103934665603ull);
    std::vector<float> actions(size_t(c.num_envs) * 2);
    for (int t = 0; t < steps; ++t) {
      for (int e = 0; e < c.num_envs; ++e) {
        const Vec2 a = random_action(c.seed, uint32_t(e), uint32_t(t));
        actions[size_t(2 * e)] = a.x;
        actions[size_t(2 * e + 1)] = a.y;
      }
      env->step(actions.data());
      const test::StateSnapshot s = test::snapshot(*env);
      for (int e = 0; e < c.num_envs; ++e) h[size_t(e)] = s.env_hash(e, h[size_t(e)]);
      if (c.obs == ObsKind::hex) {
        const BufferView E = env->buffer("obs/E");
        const int64_t row = E.bytes() / c.num_envs;
        for (int e = 0; e < c.num_envs; ++e) {
          h[size_t(e)] = test::fnv1a(static_cast<const uint8_t*>(E.data) + e * row, size_t(row), h[size_t(e)]);
        }
      }
    }
    const Curriculum cur = env->curriculum();
    std::printf("curriculum %.9g %.9g\n", double(cur.ema), double(cur.mean));
    for (int e = 0; e < c.num_envs; ++e) std::printf("%d %016llx\n", e, static_cast<unsigned long long>(h[size_t(e)]));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
  return 0;
}
