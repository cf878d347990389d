#include "env/map_pool.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <climits>
#include <system_error>

#include "core/error.h"
#include "maps/generators.h"
#include "obs/cpu_obs.h"

namespace hexnav {
namespace {

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

int32_t thread_count(int32_t requested) {
  if (requested > 0) return requested;
  return std::max(1, int32_t(std::thread::hardware_concurrency()));
}

// A prepared map with what the configuration's observation needs beside it.
StoredMap stored_map_of(const Map& map, const EnvConfig& config) {
  StoredMap s;
  s.map = std::make_shared<const PreparedMap>(prepare_map(map, kDefaultGridCells, sampler_clearance(config.task)));
  if (config.obs == ObsKind::raster) {
    s.raster = std::make_shared<const RasterStatics>(compute_raster_statics(view_of(*s.map), config.raster));
  }
  return s;
}

// std::thread's failure to start one (std::system_error) as hexnav::Error.
[[noreturn]] void thread_start_failed(int32_t started, int32_t wanted, const std::system_error& e) {
  throw Error("map generation: could not start generator thread " + std::to_string(started + 1) + " of " +
              std::to_string(wanted) + " (generator_threads): " + e.what() +
              "; lower generator_threads or raise the process's thread and memory limits");
}

StoredMap build_map(const EnvConfig& config, const std::string& generator, uint64_t seed) {
  return stored_map_of(generate_map(generator, seed, config.budget), config);
}

}  // namespace

std::string stream_generator(const EnvConfig& config, int64_t n) {
  return config.generators[size_t(n % int64_t(config.generators.size()))];
}

std::vector<uint8_t> slots_in_use(const int32_t* map_slot, int32_t B, int32_t pool_size) {
  std::vector<uint8_t> in_use(size_t(pool_size), 0);
  for (int32_t e = 0; e < B; ++e) {
    if (map_slot[e] >= 0 && map_slot[e] < pool_size) in_use[size_t(map_slot[e])] = 1;
  }
  return in_use;
}

MapPool::MapPool(const EnvConfig& config, std::shared_ptr<MapStore> store)
    : m_config(config), m_store(std::move(store)), m_start_time(now_seconds()) {
  const int32_t threads = thread_count(config.generator_threads);
  if (!config.maps.empty()) {
    m_config.regime = Regime::bounded;
    m_slots.resize(config.maps.size());
    for (size_t i = 0; i < config.maps.size(); ++i) {
      m_slots[i].map = stored_map_of(*config.maps[i], m_config);
      m_slots[i].id = int32_t(i);
      m_store->insert(m_slots[i].id, m_slots[i].map);
    }
    return;
  }
  if (config.regime == Regime::bounded) {
    const int32_t G = int32_t(config.generators.size()), N = config.bounded_seeds;
    m_slots.resize(size_t(G) * size_t(N));
    std::atomic<int64_t> next{0};
    std::mutex failure_mutex;
    std::string failure;
    auto work = [&] {
      for (int64_t i; (i = next.fetch_add(1)) < int64_t(m_slots.size());) {
        const int32_t g = int32_t(i / N), s = int32_t(i % N);
        try {
          m_slots[size_t(i)].map = build_map(config, config.generators[size_t(g)], config.seed_base + uint64_t(s));
          m_slots[size_t(i)].id = int32_t(i);
        } catch (const std::exception& e) {
          std::lock_guard<std::mutex> lock(failure_mutex);
          if (failure.empty()) failure = e.what();
        }
      }
    };
    std::vector<std::thread> pool;
    try {
      for (int32_t t = 1; t < threads; ++t) pool.emplace_back(work);
    } catch (const std::system_error& e) {
      next.store(int64_t(m_slots.size()));  // the started threads stop at their current map
      for (auto& t : pool) t.join();
      thread_start_failed(int32_t(pool.size()) + 1, threads, e);
    }
    work();
    for (auto& t : pool) t.join();
    if (!failure.empty()) throw Error("bounded map pool: " + failure);
    for (const Slot& s : m_slots) m_store->insert(s.id, s.map);
    m_maps_generated = int64_t(m_slots.size());
    return;
  }

  // Unbounded: workers generate the stream ahead, at most one pool's worth.
  m_lookahead = config.pool_size;
  m_slots.resize(size_t(config.pool_size));
  m_stream_seed = config.seed;
  restart_stream(config.seed);
  try {
    try {
      for (int32_t t = 0; t < threads; ++t) m_workers.emplace_back([this] { worker(); });
    } catch (const std::system_error& e) {
      thread_start_failed(int32_t(m_workers.size()), threads, e);
    }
    fill_from_stream();
  } catch (...) {
    {
      std::lock_guard<std::mutex> lock(m_mutex);
      m_stop = true;
    }
    m_wanted.notify_all();
    for (auto& t : m_workers) t.join();
    throw;
  }
}

MapPool::~MapPool() {
  {
    std::lock_guard<std::mutex> lock(m_mutex);
    m_stop = true;
  }
  m_wanted.notify_all();
  for (auto& t : m_workers) t.join();
}

void MapPool::restart_stream(uint64_t seed, int64_t first) {
  {
    std::lock_guard<std::mutex> lock(m_mutex);
    ++m_epoch;
    m_worker_seed = seed;
    m_generated.clear();
    m_failures.clear();
    m_next_to_generate = first;
    m_next_to_take = first;
  }
  m_wanted.notify_all();
  m_refreshed = false;
}

void MapPool::fill_from_stream() {
  for (Slot& slot : m_slots) {
    slot.map = take_next_stream_map(&slot.id);
    slot.used = false;
    m_store->insert(slot.id, slot.map);
  }
  rebuild_unused();
}

void MapPool::release_slots() {
  std::vector<int32_t> ids;
  for (const Slot& s : m_slots) {
    if (s.map.map) ids.push_back(s.id);
  }
  m_store->unpin(ids.data(), int64_t(ids.size()));
  for (Slot& s : m_slots) s.map = StoredMap{};
}

void MapPool::worker() {
  for (;;) {
    int64_t n;
    uint64_t epoch, seed;
    {
      std::unique_lock<std::mutex> lock(m_mutex);
      m_wanted.wait(lock, [&] { return m_stop || m_next_to_generate < m_next_to_take + m_lookahead; });
      if (m_stop) return;
      n = m_next_to_generate++;
      epoch = m_epoch;
      seed = m_worker_seed;
    }
    const double t0 = now_seconds();
    StoredMap map;
    std::string failure;
    try {
      map = build_map(m_config, stream_generator(m_config, n), stream_map_seed(m_config, seed, n));
    } catch (const std::exception& e) {
      failure = e.what();
    }
    const double dt = now_seconds() - t0;
    {
      std::lock_guard<std::mutex> lock(m_mutex);
      m_generation_seconds += dt;
      if (epoch != m_epoch) continue;  // the stream was rewound meanwhile
      if (map.map) {
        m_generated[n] = std::move(map);
        ++m_maps_generated;
      } else {
        m_failures[n] = failure;
      }
    }
    m_ready.notify_all();
  }
}

StoredMap MapPool::take_next_stream_map(int32_t* id) {
  std::unique_lock<std::mutex> lock(m_mutex);
  const int64_t n = m_next_to_take;
  if (n > INT32_MAX) throw Error("unbounded map stream: map ids beyond 2^31 - 1 (reset the environment)");
  ++m_next_to_take;
  *id = int32_t(n);
  m_wanted.notify_all();
  m_ready.wait(lock, [&] { return m_generated.count(n) || m_failures.count(n); });
  if (m_failures.count(n)) {
    throw Error("unbounded map stream: map " + std::to_string(n) + " (" + stream_generator(m_config, n) +
                " seed " + std::to_string(stream_map_seed(m_config, m_worker_seed, n)) + "): " + m_failures[n]);
  }
  StoredMap map = std::move(m_generated[n]);
  m_generated.erase(n);
  return map;
}

void MapPool::rebuild_unused() {
  m_unused.clear();
  for (int32_t s = 0; s < size(); ++s) {
    if (!m_slots[size_t(s)].used) m_unused.push_back(s);
  }
  m_unused_head = 0;
}

void MapPool::record_resets(int32_t fresh, const int32_t* slots, int32_t count) {
  m_unused_head = std::min<int32_t>(m_unused_head + fresh, int32_t(m_unused.size()));
  for (int32_t i = 0; i < count; ++i) m_slots[size_t(slots[i])].used = true;
}

void MapPool::mark_used(const std::vector<uint8_t>& used) {
  for (size_t s = 0; s < used.size() && s < m_slots.size(); ++s) {
    if (used[s]) m_slots[s].used = true;
  }
}

bool MapPool::reset(uint64_t seed) {
  if (!streaming()) {
    for (Slot& s : m_slots) s.used = false;
    m_unused.clear();
    m_unused_head = 0;
    return false;
  }
  const uint64_t first_seed = stream_map_seed(m_config, seed, 0);  // throws for a bad seed
  const bool same_stream = first_seed == stream_map_seed(m_config, m_stream_seed, 0);
  if (same_stream && !m_refreshed) {  // the slots hold the stream's first maps already
    for (Slot& s : m_slots) s.used = false;
    rebuild_unused();
    return false;
  }
  if (!same_stream) {
    // Map ids are stream indices: another stream's map n would take an id
    // that a holder's pin still means for this stream's map n.
    const int64_t others = m_store->stats().pins - int64_t(m_slots.size());
    if (others > 0) {
      throw Error("reset(seed = " + std::to_string(seed) + "): the map store holds " + std::to_string(others) +
                  " pins of other holders on maps of seed " + std::to_string(m_stream_seed) +
                  "'s stream, whose map ids the new stream would reuse: unpin them first");
    }
  }
  release_slots();
  m_stream_seed = seed;
  restart_stream(seed);
  fill_from_stream();
  return true;
}

std::vector<int32_t> MapPool::refresh(const std::vector<uint8_t>& in_use) {
  std::vector<int32_t> replaced;
  if (!streaming()) return replaced;
  for (int32_t s = 0; s < size(); ++s) {
    Slot& slot = m_slots[size_t(s)];
    if (!slot.used || (size_t(s) < in_use.size() && in_use[size_t(s)])) continue;
    int32_t id;
    StoredMap next = take_next_stream_map(&id);
    m_store->unpin(&slot.id, 1);
    try {
      m_store->insert(id, next);
    } catch (...) {
      m_store->insert(slot.id, slot.map);  // just released: fits again
      std::lock_guard<std::mutex> lock(m_mutex);
      m_generated[id] = std::move(next);
      --m_next_to_take;
      throw;
    }
    slot.map = std::move(next);
    slot.id = id;
    slot.used = false;
    replaced.push_back(s);
  }
  if (!replaced.empty()) m_refreshed = true;
  rebuild_unused();
  return replaced;
}

StoredMap MapPool::build_by_id(int32_t id, uint64_t stream_seed) const {
  if (!m_config.maps.empty()) {
    if (id < 0 || size_t(id) >= m_config.maps.size()) {
      throw Error("map id " + std::to_string(id) + " is not one of the " + std::to_string(m_config.maps.size()) +
                  " explicit maps");
    }
    return stored_map_of(*m_config.maps[size_t(id)], m_config);
  }
  if (m_config.regime == Regime::bounded) {
    const int64_t total = int64_t(m_config.generators.size()) * m_config.bounded_seeds;
    if (id < 0 || id >= total) {
      throw Error("map id " + std::to_string(id) + " is outside the bounded set [0, " + std::to_string(total) + ")");
    }
    return build_map(m_config, m_config.generators[size_t(id / m_config.bounded_seeds)],
                     m_config.seed_base + uint64_t(id % m_config.bounded_seeds));
  }
  if (id < 0) throw Error("map id " + std::to_string(id) + " is negative");
  return build_map(m_config, stream_generator(m_config, id), stream_map_seed(m_config, stream_seed, id));
}

MapPoolState MapPool::state(int32_t unused_head) const {
  MapPoolState st;
  st.stream_seed = m_stream_seed;
  for (const Slot& s : m_slots) {
    st.slot_ids.push_back(s.id);
    st.used.push_back(s.used ? 1 : 0);
  }
  st.unused = m_unused;
  st.unused_head = unused_head;
  {
    std::lock_guard<std::mutex> lock(m_mutex);
    st.next_to_take = m_next_to_take;
  }
  st.refreshed = m_refreshed;
  return st;
}

void MapPool::restore(const MapPoolState& st) {
  if (st.slot_ids.size() != m_slots.size() || st.used.size() != m_slots.size()) {
    throw Error("restore: the saved pool has " + std::to_string(st.slot_ids.size()) + " slots, this one " +
                std::to_string(m_slots.size()) + " (another configuration)");
  }
  if (st.unused_head < 0 || size_t(st.unused_head) > st.unused.size()) {
    throw Error("restore: the saved pool's unused head " + std::to_string(st.unused_head) + " is out of range");
  }
  for (int32_t slot : st.unused) {
    if (slot < 0 || slot >= size()) throw Error("restore: saved unused slot " + std::to_string(slot) + " is out of range");
  }
  if (streaming()) {
    stream_map_seed(m_config, st.stream_seed, 0);  // throws for a bad seed
    std::vector<StoredMap> maps(m_slots.size());
    std::vector<std::string> failures(m_slots.size());
    const int32_t threads = thread_count(m_config.generator_threads);
    std::atomic<int64_t> next{0};
    auto work = [&] {
      for (int64_t i; (i = next.fetch_add(1)) < int64_t(maps.size());) {
        const int32_t id = st.slot_ids[size_t(i)];
        maps[size_t(i)] = m_store->find(id);
        if (maps[size_t(i)].map && st.stream_seed == m_stream_seed) continue;
        try {
          maps[size_t(i)] = build_by_id(id, st.stream_seed);
        } catch (const std::exception& e) {
          failures[size_t(i)] = e.what();
        }
      }
    };
    std::vector<std::thread> pool;
    for (int32_t t = 1; t < threads; ++t) pool.emplace_back(work);
    work();
    for (auto& t : pool) t.join();
    for (size_t i = 0; i < failures.size(); ++i) {
      if (!failures[i].empty()) throw Error("restore: slot " + std::to_string(i) + ": " + failures[i]);
    }
    release_slots();
    for (size_t i = 0; i < m_slots.size(); ++i) {
      m_slots[i].map = maps[i];
      m_slots[i].id = st.slot_ids[i];
      m_store->insert(m_slots[i].id, m_slots[i].map);
    }
    m_stream_seed = st.stream_seed;
    restart_stream(st.stream_seed, st.next_to_take);
    m_refreshed = st.refreshed;
  }
  for (size_t i = 0; i < m_slots.size(); ++i) m_slots[i].used = st.used[i] != 0;
  m_unused = st.unused;
  m_unused_head = st.unused_head;
}

void MapPool::pin_regenerating(int32_t id) {
  if (m_store->find(id).map) {
    m_store->pin(&id, 1);
    return;
  }
  m_store->insert(id, build_by_id(id, m_stream_seed));
}

int64_t MapPool::maps_generated() const {
  std::lock_guard<std::mutex> lock(m_mutex);
  return m_maps_generated;
}

double MapPool::generation_seconds() const {
  std::lock_guard<std::mutex> lock(m_mutex);
  return m_generation_seconds;
}

double MapPool::maps_per_second() const {
  const double elapsed = now_seconds() - m_start_time;
  return elapsed > 0 ? double(maps_generated()) / elapsed : 0.0;
}

}  // namespace hexnav
