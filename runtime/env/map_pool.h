#pragma once
// The maps a batch draws from (DESIGN section 2, "Curriculum and regimes"),
// held in the environment's map store (env/map_store.h), one pin per slot.
// Bounded regime: a fixed set, seeds [seed_base, seed_base + bounded_seeds)
// of each training generator (map id g * bounded_seeds + i). Unbounded
// regime: `pool_size` resident maps fed by the map stream of the episode
// seed (stream_map_seed; stream map n uses training generator n mod G and
// has map id n), which host threads generate ahead; refresh() replaces the
// used maps that no running episode is on by the next maps of the stream,
// waiting for any not ready, so a run is deterministic whatever the
// threads' timing. reset(seed) rewinds the stream.
#include <condition_variable>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "env/config.h"
#include "env/map_store.h"
#include "maps/prepared.h"

namespace hexnav {

// What decides a pool's future, for a checkpoint (MapPool::state/restore).
struct MapPoolState {
  uint64_t stream_seed = 0;          // the episode seed whose stream the slots hold
  std::vector<int32_t> slot_ids;     // [size] map id in each slot
  std::vector<uint8_t> used;         // [size] 1 once an episode started on the slot since its map came
  std::vector<int32_t> unused;       // slots no episode has used, slot order (unbounded)
  int32_t unused_head = 0;           // resets took unused[0 .. unused_head)
  int64_t next_to_take = 0;          // the next stream index a refresh takes
  bool refreshed = false;            // a refresh replaced slots since the stream started
};

class MapPool {
 public:
  // Fills the pool for config.seed.
  MapPool(const EnvConfig& config, std::shared_ptr<MapStore> store);
  ~MapPool();
  MapPool(const MapPool&) = delete;
  MapPool& operator=(const MapPool&) = delete;

  int32_t size() const { return int32_t(m_slots.size()); }
  // Whether the pool is fed by the stream (the unbounded regime, no explicit maps).
  bool streaming() const { return m_config.regime == Regime::unbounded; }
  const PreparedMap& map(int32_t slot) const { return *m_slots[size_t(slot)].map.map; }
  // The slot's RASTER static grids (null unless the configuration observes RASTER).
  const RasterStatics* raster(int32_t slot) const { return m_slots[size_t(slot)].map.raster.get(); }
  // Global map id (the map store's key): bounded, g * bounded_seeds + i;
  // explicit maps, their index; unbounded, the stream index n.
  int32_t map_id(int32_t slot) const { return m_slots[size_t(slot)].id; }
  MapStore& store() const { return *m_store; }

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

  // Back to the state after construction for `seed`: every slot unused and,
  // unbounded, the slots holding the first pool_size maps of that seed's
  // stream (regenerated unless the pool holds them already). Throws
  // hexnav::Error, changing nothing, where `seed` is not a valid stream seed.
  // Returns whether the slots' maps changed.
  bool reset(uint64_t seed);

  // Unbounded only: replaces every used slot that no running episode is on
  // (in_use[slot] == 0) by the next stream map, in slot order, and returns
  // the replaced slots; the replaced maps lose the pool's pin. Bounded:
  // returns nothing.
  std::vector<int32_t> refresh(const std::vector<uint8_t>& in_use);

  // The pool's state; `unused_head` as given (the CUDA backend keeps the
  // head on the device).
  MapPoolState state(int32_t unused_head) const;
  // Back to a saved state: the slots' maps regenerated from their ids where
  // the store does not hold them, the stream continued from next_to_take.
  // Throws hexnav::Error, changing nothing, where the state does not fit
  // this pool (another size or regime).
  void restore(const MapPoolState& state);
  // The map behind `id` in this configuration (bounded: generator and seed
  // index; explicit: index; unbounded: stream map `id` of the current
  // stream's seed), made resident in the store and pinned once.
  void pin_regenerating(int32_t id);

  int64_t maps_generated() const;
  double generation_seconds() const;  // summed worker time
  double maps_per_second() const;     // generated maps over wall time since construction

 private:
  struct Slot {
    StoredMap map;
    int32_t id = 0;
    bool used = false;
  };
  StoredMap build_by_id(int32_t id, uint64_t stream_seed) const;
  // The next stream map (its index in *id), waiting until a worker made it.
  StoredMap take_next_stream_map(int32_t* id);
  // Points the workers at the stream of `seed`, from map `first`.
  void restart_stream(uint64_t seed, int64_t first = 0);
  void fill_from_stream();
  void release_slots();
  void worker();
  void rebuild_unused();

  EnvConfig m_config;
  std::shared_ptr<MapStore> m_store;
  std::vector<Slot> m_slots;
  std::vector<int32_t> m_unused;
  int32_t m_unused_head = 0;
  uint64_t m_stream_seed = 0;  // the episode seed whose stream the slots hold
  bool m_refreshed = false;    // a refresh replaced slots since the stream started

  // stream generation (unbounded)
  mutable std::mutex m_mutex;
  std::condition_variable m_ready, m_wanted;
  std::map<int64_t, StoredMap> m_generated;
  std::map<int64_t, std::string> m_failures;
  uint64_t m_epoch = 0;            // restart count: work of an older stream is dropped
  uint64_t m_worker_seed = 0;      // the episode seed the workers generate for
  int64_t m_next_to_generate = 0;  // next stream index a worker claims
  int64_t m_next_to_take = 0;      // next stream index the pool consumes
  int64_t m_lookahead = 0;
  int64_t m_maps_generated = 0;
  double m_generation_seconds = 0;
  double m_start_time = 0;
  bool m_stop = false;
  std::vector<std::thread> m_workers;
};

// The stream's map n: its generator.
std::string stream_generator(const EnvConfig& config, int64_t n);

// Slots of a pool of `pool_size` that a running episode is on: [pool_size]
// 0/1 from the environments' map slots [B].
std::vector<uint8_t> slots_in_use(const int32_t* map_slot, int32_t B, int32_t pool_size);

}  // namespace hexnav
