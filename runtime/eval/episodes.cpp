#include "eval/episodes.h"

#include <cmath>
#include <limits>
#include <sstream>

#include "core/error.h"
#include "core/parallel.h"
#include "env/random_policy.h"
#include "eval/device_copy.h"

namespace hexnav::eval {
namespace {

DeviceKind device_of(const BatchEnv& env) {
  return env.config().backend == Backend::cuda ? DeviceKind::cuda : DeviceKind::cpu;
}

// A policy whose actions the host computes: written to a host array, then
// to the env's device. run_episodes synchronises the env after every step,
// so the buffer is free to overwrite at the next one.
class HostActionPolicy : public Policy {
 public:
  void step(BatchEnv& env, int32_t step) override {
    const int32_t B = env.num_envs();
    if (!m_buffer || m_host.size() != size_t(2 * B) || m_device != device_of(env)) {
      m_host.assign(size_t(2 * B), 0.0f);
      m_device = device_of(env);
      m_buffer = std::make_unique<DeviceFloats>(m_host.size(), m_device);
    }
    fill(B, step, m_host.data());
    m_buffer->upload(m_host.data());
    env.step(m_buffer->data());
  }

 protected:
  virtual void fill(int32_t B, int32_t step, float* actions) = 0;  // [B, 2], ego frame

 private:
  std::vector<float> m_host;
  DeviceKind m_device = DeviceKind::cpu;
  std::unique_ptr<DeviceFloats> m_buffer;
};

class StraightPolicy final : public HostActionPolicy {
 protected:
  void fill(int32_t B, int32_t, float* a) override {
    const Vec2 v = straight_action();
    for (int32_t e = 0; e < B; ++e) {
      a[2 * e] = v.x;
      a[2 * e + 1] = v.y;
    }
  }
};

class RandomPolicy final : public HostActionPolicy {
 public:
  explicit RandomPolicy(uint64_t seed) : m_seed(seed) {}

 protected:
  void fill(int32_t B, int32_t step, float* a) override {
    for (int32_t e = 0; e < B; ++e) {
      const Vec2 v = random_action(m_seed, uint32_t(e), uint32_t(step));
      a[2 * e] = v.x;
      a[2 * e + 1] = v.y;
    }
  }

 private:
  uint64_t m_seed;
};

double distance(Vec2 a, Vec2 b) {
  const double dx = double(a.x) - double(b.x), dy = double(a.y) - double(b.y);
  return std::sqrt(dx * dx + dy * dy);
}

}  // namespace

std::unique_ptr<Policy> make_straight_policy() { return std::make_unique<StraightPolicy>(); }
std::unique_ptr<Policy> make_random_policy(uint64_t seed) { return std::make_unique<RandomPolicy>(seed); }

std::vector<Episode> run_episodes(const std::vector<std::shared_ptr<const Map>>& maps, const EpisodeSettings& s,
                                  Policy& policy) {
  if (maps.empty()) throw Error("evaluation episodes: no map to run on");
  if (s.episodes < 1) throw Error("evaluation episodes: episodes = " + std::to_string(s.episodes) + " must be >= 1");
  if (!(s.difficulty >= 0.0f && s.difficulty <= 1.0f)) {
    std::ostringstream msg;
    msg << "evaluation episodes: difficulty = " << s.difficulty << " must lie in [0, 1]";
    throw Error(msg.str());
  }
  EnvConfig c;
  c.num_envs = s.episodes;
  c.seed = s.seed;
  c.backend = s.backend;
  c.num_threads = s.threads;
  c.task = s.task;
  c.reset.fixed_difficulty = s.difficulty;
  c.reset.no_sight_probability = s.no_sight_probability;
  c.reset.goal_in_start_component = s.goal_in_start_component;
  c.regime = Regime::bounded;  // ignored with explicit maps: no stream, no refresh
  c.maps = maps;
  policy.configure(c);
  c.observe_on_step = c.obs != ObsKind::none;
  const std::unique_ptr<BatchEnv> env = make_batch_env(c);
  env->synchronize();

  const int32_t B = s.episodes;
  const std::vector<int32_t> ids = host_copy<int32_t>(env->buffer("state/map_id"));
  const std::vector<float> start = host_copy<float>(env->buffer("state/position"));
  const std::vector<float> goal = host_copy<float>(env->buffer("state/goal"));
  std::vector<Episode> episodes(static_cast<size_t>(B));
  std::vector<Vec2> last(static_cast<size_t>(B));
  for (int32_t e = 0; e < B; ++e) {
    Episode& ep = episodes[size_t(e)];
    ep.map = ids[size_t(e)];
    ep.start = {start[size_t(2 * e)], start[size_t(2 * e + 1)]};
    ep.goal = {goal[size_t(2 * e)], goal[size_t(2 * e + 1)]};
    last[size_t(e)] = ep.start;
    if (e < s.record_paths) ep.path.push_back(ep.start);
  }
  int32_t running = B;
  for (int32_t t = 0; running > 0; ++t) {
    if (t >= s.task.t_max) {
      throw Error("evaluation episodes: " + std::to_string(running) + " episodes still running after t_max = " +
                  std::to_string(s.task.t_max) + " steps (the environment did not time them out)");
    }
    policy.step(*env, t);
    env->synchronize();
    const std::vector<uint8_t> outcome = host_copy<uint8_t>(env->buffer("outcome"));
    const std::vector<float> position = host_copy<float>(env->buffer("state/position"));
    const std::vector<float> final_position = host_copy<float>(env->buffer("final/position"));
    for (int32_t e = 0; e < B; ++e) {
      Episode& ep = episodes[size_t(e)];
      if (ep.outcome != Outcome::running) continue;
      const Outcome o = Outcome(outcome[size_t(e)]);
      // a finished episode auto-reset: its last position is the final state's
      const std::vector<float>& p = is_finished(o) ? final_position : position;
      const Vec2 now{p[size_t(2 * e)], p[size_t(2 * e + 1)]};
      ep.path_length += distance(last[size_t(e)], now);
      last[size_t(e)] = now;
      ++ep.length;
      if (e < s.record_paths) ep.path.push_back(now);
      if (is_finished(o)) {
        ep.outcome = o;
        --running;
      }
    }
  }
  return episodes;
}

std::vector<double> oracle_lengths(const std::vector<std::shared_ptr<const Map>>& maps,
                                   const std::vector<Episode>& episodes, float epsilon, const OracleCache& planners,
                                   int32_t threads) {
  std::vector<double> out(episodes.size(), std::numeric_limits<double>::quiet_NaN());
  OracleOptions options;
  options.goal_radius = epsilon;
  parallel_for(int64_t(episodes.size()), resolve_threads(threads), [&](int64_t i) {
    const Episode& ep = episodes[size_t(i)];
    if (ep.map < 0 || size_t(ep.map) >= maps.size()) {
      throw Error("oracle: episode " + std::to_string(i) + " names map " + std::to_string(ep.map) + " of " +
                  std::to_string(maps.size()));
    }
    const std::shared_ptr<const OraclePlanner> planner = planners.get(ep.map, maps[size_t(ep.map)]->geometry);
    const std::optional<double> length =
        planner->length(to_double(ep.start), to_double(ep.goal), options, "episode " + std::to_string(i));
    if (length) out[size_t(i)] = *length;
  });
  return out;
}

double path_efficiency(double oracle_length, double path_length) {
  if (!(path_length > 0) || !std::isfinite(oracle_length)) {
    std::ostringstream msg;
    msg << "path efficiency: oracle length " << oracle_length << " over path length " << path_length
        << " (a successful episode has a path and moved)";
    throw Error(msg.str());
  }
  const double r = oracle_length / path_length;
  if (r > 1.0 + kEfficiencyRounding) {
    std::ostringstream msg;
    msg.precision(12);
    msg << "path efficiency " << r << " > 1: the executed path (" << path_length
        << ") is shorter than the oracle's shortest path (" << oracle_length << ")";
    throw Error(msg.str());
  }
  return r < 1.0 ? r : 1.0;
}

}  // namespace hexnav::eval
