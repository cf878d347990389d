// Steps a small batch of environments on the CPU through an installed hexnav
// and prints what it saw: the outcome counters, and whether a second batch
// with the same seed stepped to the same states (it must).
#include <hexnav/env/batch_env.h>
#include <hexnav/env/config.h>
#include <hexnav/env/settings.h>

#include <cstdint>
#include <cstring>
#include <iostream>
#include <memory>
#include <vector>

namespace {

// The positions after `steps` steps of a constant action.
std::vector<float> positions_after(const hexnav::EnvConfig& config, int steps) {
  const std::unique_ptr<hexnav::BatchEnv> env = hexnav::make_batch_env(config);
  const std::vector<float> actions(size_t(config.num_envs) * 2, 0.5f);  // [B, 2] ego frame
  for (int t = 0; t < steps; ++t) env->step(actions.data());
  const hexnav::BufferView position = env->buffer("state/position");  // [B, 2] world units
  const float* p = static_cast<const float*>(position.data);
  return std::vector<float>(p, p + size_t(config.num_envs) * 2);
}

}  // namespace

int main() {
  hexnav::EnvConfig config;
  config.num_envs = 4;
  config.num_threads = 1;
  config.backend = hexnav::Backend::cpu;
  config.seed = 7;
  config.generators = {"forest"};
  config.budget = hexnav::parse_budget("simple");
  config.regime = hexnav::Regime::bounded;
  config.bounded_seeds = 2;
  config.hex.M = 6;
  config.hex.K_cell = 8;

  const int steps = 10;
  const std::unique_ptr<hexnav::BatchEnv> env = hexnav::make_batch_env(config);
  const std::vector<float> actions(size_t(config.num_envs) * 2, 0.5f);
  for (int t = 0; t < steps; ++t) env->step(actions.data());
  const hexnav::EnvStats stats = env->stats();

  const std::vector<float> a = positions_after(config, steps), b = positions_after(config, steps);
  const bool same = std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
  std::cout << "hexnav consumer: " << steps << " steps of " << config.num_envs << " environments, " << stats.steps
            << " env-steps, "
            << stats.successes << " successes, " << stats.collisions << " collisions, " << stats.truncations
            << " truncations; settings described: " << hexnav::env_settings().size()
            << "; deterministic: " << (same ? "yes" : "no") << "\n";
  return same && stats.steps == int64_t(steps) * config.num_envs ? 0 : 1;
}
