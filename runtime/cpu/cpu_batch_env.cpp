// The CPU backend of BatchEnv.
#include <chrono>
#include <cmath>
#include <sstream>

#include "core/error.h"
#include "core/parallel.h"
#include "cpu/cpu_backend.h"
#include "cpu/embree_collider.h"
#include "env/batch_logic.h"
#include "env/map_pool.h"
#include "obs/cpu_obs.h"
#include "obs/features.h"

namespace hexnav {
namespace {

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// Rejects a non-finite action before any state changes.
void check_actions(const float* actions, int32_t B) {
  if (!actions) throw Error("step: actions is a null pointer");
  for (int64_t i = 0; i < int64_t(B) * 2; ++i) {
    if (!std::isfinite(actions[i])) {
      std::ostringstream msg;
      msg << "step: actions[" << i / 2 << "][" << i % 2 << "] = " << actions[i]
          << " is not finite (actions must be finite; values outside [-1, 1] are clipped)";
      throw Error(msg.str());
    }
  }
}

class CpuBatchEnv final : public BatchEnv {
 public:
  explicit CpuBatchEnv(const EnvConfig& config)
      : m_config(config), m_threads(resolve_threads(config.num_threads)), m_pool(config) {
    const size_t B = size_t(config.num_envs);
    m_position.resize(B);
    m_goal.resize(B);
    m_map_slot.resize(B);
    m_map_id.resize(B);
    m_step_count.resize(B);
    m_episode.resize(B);
    m_difficulty.resize(B);
    m_reward.resize(B);
    m_terminated.resize(B);
    m_truncated.resize(B);
    m_final_position.resize(B);
    m_final_goal.resize(B);
    m_final_map_id.resize(B);
    m_done.resize(B);
    m_obs_layout = observation_layout(config);
    m_obs_storage.resize(m_obs_layout.size());
    for (size_t i = 0; i < m_obs_layout.size(); ++i) {
      m_obs_storage[i].assign(size_t(m_obs_layout[i].bytes()), 0);
      m_obs_layout[i].data = m_obs_storage[i].data();
    }
    m_colliders.resize(size_t(m_pool.size()));
    m_views.resize(size_t(m_pool.size()));
    m_map_ids.resize(size_t(m_pool.size()));
    if (config.obs == ObsKind::raster) m_raster.resize(size_t(m_pool.size()));
    std::vector<int32_t> all(size_t(m_pool.size()));
    for (int32_t s = 0; s < m_pool.size(); ++s) all[size_t(s)] = s;
    attach_slots(all);
    reset(config.seed);
  }

  const EnvConfig& config() const override { return m_config; }

  void reset(uint64_t seed) override {
    m_seed = seed;
    m_curriculum = Curriculum{};
    m_stats = EnvStats{};
    m_step_calls = 0;
    m_pool.mark_all_unused();
    const int32_t B = m_config.num_envs;
    for (int32_t e = 0; e < B; ++e) m_done[size_t(e)] = 1;
    std::fill(m_reward.begin(), m_reward.end(), 0.0f);
    std::fill(m_terminated.begin(), m_terminated.end(), uint8_t(0));
    std::fill(m_truncated.begin(), m_truncated.end(), uint8_t(0));
    reset_finished(/*first=*/true);
    if (m_config.obs != ObsKind::none && m_config.observe_on_step) observe();
  }

  void step(const float* actions) override {
    const int32_t B = m_config.num_envs;
    check_actions(actions, B);
    const EnvArrays s = arrays();
    const StepParams sp = step_params_of(m_config, m_seed);
    const auto blocked = [this](int32_t slot, Vec2 p, Vec2 q) { return m_colliders[size_t(slot)]->blocked(p, q); };
    const Vec2* a = reinterpret_cast<const Vec2*>(actions);
    parallel_for(B, m_threads, [&](int64_t e) { m_done[size_t(e)] = step_env(s, int32_t(e), a[e], sp, blocked); });

    int32_t n = 0, k = 0, collisions = 0, truncations = 0;
    for (int32_t e = 0; e < B; ++e) {
      if (!m_done[size_t(e)]) continue;
      ++n;
      k += m_reward[size_t(e)] > 0.0f;
      collisions += m_terminated[size_t(e)] && m_reward[size_t(e)] == 0.0f;
      truncations += m_truncated[size_t(e)];
    }
    m_curriculum = curriculum_update(m_curriculum, n, k);
    m_stats.steps += B;
    m_stats.resets += n;
    m_stats.successes += k;
    m_stats.collisions += collisions;
    m_stats.truncations += truncations;

    reset_finished(/*first=*/false);
    ++m_step_calls;
    if (m_pool.streaming() && m_step_calls % m_config.refresh_steps == 0) {
      attach_slots(m_pool.refresh());
    }
    if (m_config.obs != ObsKind::none && m_config.observe_on_step) observe();
  }

  void observe() override {
    const int32_t B = m_config.num_envs;
    switch (m_config.obs) {
      case ObsKind::none:
        return;
      case ObsKind::hex: {
        const HexConfig& c = m_config.hex;
        float* E = obs_f32(0);
        uint8_t* tri_mask = obs_u8(1);
        float* centers = obs_f32(2);
        uint8_t* cell_mask = obs_u8(3);
        float* nav = obs_f32(4);
        const int64_t MK = int64_t(c.M) * c.K_cell;
        parallel_for(B, m_threads, [&](int64_t e) {
          thread_local HexScratch scratch;
          build_hex_observation(m_views[size_t(m_map_slot[size_t(e)])], m_position[size_t(e)], m_goal[size_t(e)], c,
                                scratch, E + e * MK * kTriangleFeatures, tri_mask + e * MK, centers + e * c.M * 2,
                                cell_mask + e * c.M, nav + e * kNavFeatures);
        });
        return;
      }
      case ObsKind::tris: {
        const TrisConfig& c = m_config.tris;
        float* T = obs_f32(0);
        uint8_t* mask = obs_u8(1);
        float* nav = obs_f32(2);
        parallel_for(B, m_threads, [&](int64_t e) {
          thread_local TrisScratch scratch;
          build_tris_observation(m_views[size_t(m_map_slot[size_t(e)])], m_position[size_t(e)], m_goal[size_t(e)], c,
                                 scratch, T + e * int64_t(c.n_max) * kTriangleFeatures, mask + e * c.n_max,
                                 nav + e * kNavFeatures);
        });
        return;
      }
      case ObsKind::raster: {
        const RasterConfig& c = m_config.raster;
        float* global = obs_f32(0);
        float* local = obs_f32(1);
        float* nav = obs_f32(2);
        parallel_for(B, m_threads, [&](int64_t e) {
          const int32_t slot = m_map_slot[size_t(e)];
          build_raster_observation(m_views[size_t(slot)], m_raster[size_t(slot)], m_position[size_t(e)],
                                   m_goal[size_t(e)], c, m_config.task, global + e * 4 * int64_t(c.G) * c.G,
                                   local + e * 4 * int64_t(c.P) * c.P, nav + e * kNavFeatures);
        });
        return;
      }
    }
  }

  std::vector<BufferView> buffers() override {
    const int64_t B = m_config.num_envs;
    auto view = [](const char* name, void* data, DType t, std::vector<int64_t> shape) {
      return make_buffer_view(name, t, std::move(shape), data);
    };
    std::vector<BufferView> out = {
        view("state/position", m_position.data(), DType::float32, {B, 2}),
        view("state/goal", m_goal.data(), DType::float32, {B, 2}),
        view("state/map_slot", m_map_slot.data(), DType::int32, {B}),
        view("state/map_id", m_map_id.data(), DType::int32, {B}),
        view("state/step_count", m_step_count.data(), DType::int32, {B}),
        view("state/episode", m_episode.data(), DType::uint32, {B}),
        view("state/difficulty", m_difficulty.data(), DType::float32, {B}),
        view("reward", m_reward.data(), DType::float32, {B}),
        view("terminated", m_terminated.data(), DType::uint8, {B}),
        view("truncated", m_truncated.data(), DType::uint8, {B}),
        view("final/position", m_final_position.data(), DType::float32, {B, 2}),
        view("final/goal", m_final_goal.data(), DType::float32, {B, 2}),
        view("final/map_id", m_final_map_id.data(), DType::int32, {B}),
    };
    for (const BufferView& v : m_obs_layout) out.push_back(v);
    return out;
  }

  Curriculum curriculum() const override { return m_curriculum; }

  EnvStats stats() const override {
    EnvStats s = m_stats;
    s.maps_generated = m_pool.maps_generated();
    s.generation_seconds = m_pool.generation_seconds();
    return s;
  }

 private:
  EnvArrays arrays() {
    EnvArrays s;
    s.position = m_position.data();
    s.goal = m_goal.data();
    s.map_slot = m_map_slot.data();
    s.map_id = m_map_id.data();
    s.step_count = m_step_count.data();
    s.episode = m_episode.data();
    s.difficulty = m_difficulty.data();
    s.reward = m_reward.data();
    s.terminated = m_terminated.data();
    s.truncated = m_truncated.data();
    s.final_position = m_final_position.data();
    s.final_goal = m_final_goal.data();
    s.final_map_id = m_final_map_id.data();
    return s;
  }

  // (Re)builds what the backend keeps per pool slot.
  void attach_slots(const std::vector<int32_t>& slots) {
    parallel_for(int64_t(slots.size()), m_threads, [&](int64_t i) {
      const int32_t slot = slots[size_t(i)];
      const PreparedMap& map = m_pool.map(slot);
      m_colliders[size_t(slot)] = std::make_unique<EmbreeCollider>(map);
      m_views[size_t(slot)] = view_of(map);
      m_map_ids[size_t(slot)] = m_pool.map_id(slot);
      if (m_config.obs == ObsKind::raster) {
        m_raster[size_t(slot)] = compute_raster_statics(m_views[size_t(slot)], m_config.raster);
      }
    });
  }

  // Resets every environment flagged in m_done, in environment order.
  void reset_finished(bool first) {
    const double t0 = now_seconds();
    const int32_t B = m_config.num_envs;
    m_resetting.clear();
    for (int32_t e = 0; e < B; ++e) {
      if (m_done[size_t(e)]) m_resetting.push_back(e);
    }
    const int32_t count = int32_t(m_resetting.size());
    if (count == 0) return;
    PoolView pool;
    pool.maps = m_views.data();
    pool.map_ids = m_map_ids.data();
    pool.size = m_pool.size();
    pool.unused_slots = m_pool.unused_slots().data();
    pool.unused_head = m_pool.unused_head();
    pool.unused_count = int32_t(m_pool.unused_slots().size());
    const EnvArrays s = arrays();
    const StepParams sp = step_params_of(m_config, m_seed);
    const float mean = m_curriculum.mean;
    const auto blocked = [this](int32_t slot, Vec2 p, Vec2 q) { return m_colliders[size_t(slot)]->blocked(p, q); };
    parallel_for(count, m_threads, [&](int64_t rank) {
      const int32_t e = m_resetting[size_t(rank)];
      const uint32_t episode = first ? 0u : m_episode[size_t(e)] + 1u;
      reset_env(s, e, episode, int32_t(rank), pool, mean, sp, blocked);
    });
    const int32_t fresh = fresh_resets(pool, count);
    m_slots_taken.resize(size_t(count));
    for (int32_t i = 0; i < count; ++i) m_slots_taken[size_t(i)] = m_map_slot[size_t(m_resetting[size_t(i)])];
    m_pool.record_resets(fresh, m_slots_taken.data(), count);
    if (!first) {
      m_stats.fresh_resets += fresh;
      m_stats.reset_seconds += now_seconds() - t0;
    }
  }

  float* obs_f32(size_t i) { return static_cast<float*>(m_obs_layout[i].data); }
  uint8_t* obs_u8(size_t i) { return static_cast<uint8_t*>(m_obs_layout[i].data); }

  EnvConfig m_config;
  int32_t m_threads;
  MapPool m_pool;
  uint64_t m_seed = 0;
  Curriculum m_curriculum;
  EnvStats m_stats;
  int64_t m_step_calls = 0;

  // per pool slot
  std::vector<std::unique_ptr<EmbreeCollider>> m_colliders;
  std::vector<MapView> m_views;
  std::vector<int32_t> m_map_ids;
  std::vector<RasterStatics> m_raster;

  // state and outputs, SoA
  std::vector<Vec2> m_position, m_goal, m_final_position, m_final_goal;
  std::vector<int32_t> m_map_slot, m_map_id, m_step_count, m_final_map_id;
  std::vector<uint32_t> m_episode;
  std::vector<float> m_difficulty, m_reward;
  std::vector<uint8_t> m_terminated, m_truncated, m_done;
  std::vector<int32_t> m_resetting, m_slots_taken;

  std::vector<BufferView> m_obs_layout;
  std::vector<std::vector<uint8_t>> m_obs_storage;
};

}  // namespace

std::unique_ptr<BatchEnv> make_cpu_batch_env(const EnvConfig& config) {
  validate_config(config);
  return std::make_unique<CpuBatchEnv>(config);
}

}  // namespace hexnav
