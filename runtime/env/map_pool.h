#pragma once
// The maps a batch draws from (DESIGN section 2, "Curriculum and regimes").
// Bounded regime: a fixed set, seeds [seed_base, seed_base + bounded_seeds)
// of each training generator. Unbounded regime: `pool_size` resident maps fed
// by the stream of seeds seed_base + 0, 1, 2, ... (stream map n uses training
// generator n mod G), which host threads generate ahead; refresh() replaces
// the used maps by the next maps of the stream, waiting for any not ready,
// so a run is deterministic whatever the threads' timing.
#include <condition_variable>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "env/config.h"
#include "maps/prepared.h"

namespace hexnav {

class MapPool {
 public:
  explicit MapPool(const EnvConfig& config);
  ~MapPool();
  MapPool(const MapPool&) = delete;
  MapPool& operator=(const MapPool&) = delete;

  int32_t size() const { return int32_t(m_slots.size()); }
  // Whether the pool is fed by the stream (the unbounded regime, no explicit maps).
  bool streaming() const { return m_config.regime == Regime::unbounded; }
  const PreparedMap& map(int32_t slot) const { return *m_slots[slot].map; }
  // Global map id: bounded, g * bounded_seeds + i; unbounded, the stream index n.
  int32_t map_id(int32_t slot) const { return m_slots[slot].id; }

  // Slots no episode has used yet, in slot order; resets take them from
  // unused_head() on (step_logic.h choose_map_slot). Always empty when bounded.
  const std::vector<int32_t>& unused_slots() const { return m_unused; }
  int32_t unused_head() const { return m_unused_head; }
  // After a step's resets: `fresh` of them took unused slots; `slots` are
  // every slot an episode started on (now used).
  void record_resets(int32_t fresh, const int32_t* slots, int32_t count);
  // Marks slots used where used[slot] != 0 (the CUDA backend's device-side
  // record, read back once per refresh).
  void mark_used(const std::vector<uint8_t>& used);
  // Back to the state after construction's fill (the stream is not rewound:
  // maps already generated stay as they are).
  void mark_all_unused();

  // Unbounded only: replaces every used slot by the next stream map, in slot
  // order, and returns the replaced slots. Bounded: returns nothing.
  std::vector<int32_t> refresh();

  int64_t maps_generated() const;
  double generation_seconds() const;  // summed worker time
  double maps_per_second() const;     // generated maps over wall time since construction

 private:
  struct Slot {
    std::shared_ptr<const PreparedMap> map;
    int32_t id = 0;
    bool used = false;
  };
  // The next stream map (its index in *id), waiting until a worker made it.
  std::shared_ptr<const PreparedMap> take_next_stream_map(int32_t* id);
  void worker();
  void rebuild_unused();

  EnvConfig m_config;
  std::vector<Slot> m_slots;
  std::vector<int32_t> m_unused;
  int32_t m_unused_head = 0;

  // stream generation (unbounded)
  mutable std::mutex m_mutex;
  std::condition_variable m_ready, m_wanted;
  std::map<int64_t, std::shared_ptr<const PreparedMap>> m_generated;
  std::map<int64_t, std::string> m_failures;
  int64_t m_next_to_generate = 0;  // next stream index a worker claims
  int64_t m_next_to_take = 0;      // next stream index the pool consumes
  int64_t m_lookahead = 0;
  int64_t m_maps_generated = 0;
  double m_generation_seconds = 0;
  double m_start_time = 0;
  bool m_stop = false;
  std::vector<std::thread> m_workers;
};

// The stream's map n: generator and seed.
std::string stream_generator(const EnvConfig& config, int64_t n);

}  // namespace hexnav
