#include "env/map_pool.h"

#include <algorithm>
#include <atomic>
#include <chrono>

#include "core/error.h"
#include "maps/generators.h"

namespace hexnav {
namespace {

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

int32_t thread_count(int32_t requested) {
  if (requested > 0) return requested;
  return std::max(1, int32_t(std::thread::hardware_concurrency()));
}

std::shared_ptr<const PreparedMap> build_map(const std::string& generator, uint64_t seed, const Budget& budget) {
  return std::make_shared<const PreparedMap>(prepare_map(generate_map(generator, seed, budget)));
}

}  // namespace

std::string stream_generator(const EnvConfig& config, int64_t n) {
  return config.generators[size_t(n % int64_t(config.generators.size()))];
}

MapPool::MapPool(const EnvConfig& config) : m_config(config), m_start_time(now_seconds()) {
  const int32_t threads = thread_count(config.generator_threads);
  if (!config.maps.empty()) {
    m_slots.resize(config.maps.size());
    for (size_t i = 0; i < config.maps.size(); ++i) {
      m_slots[i].map = std::make_shared<const PreparedMap>(prepare_map(*config.maps[i]));
      m_slots[i].id = int32_t(i);
    }
    m_config.regime = Regime::bounded;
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
          m_slots[size_t(i)].map = build_map(config.generators[size_t(g)], config.seed_base + uint64_t(s),
                                             config.budget);
          m_slots[size_t(i)].id = int32_t(i);
        } catch (const std::exception& e) {
          std::lock_guard<std::mutex> lock(failure_mutex);
          if (failure.empty()) failure = e.what();
        }
      }
    };
    std::vector<std::thread> pool;
    for (int32_t t = 1; t < threads; ++t) pool.emplace_back(work);
    work();
    for (auto& t : pool) t.join();
    if (!failure.empty()) throw Error("bounded map pool: " + failure);
    m_maps_generated = int64_t(m_slots.size());
    return;
  }

  // Unbounded: workers generate the stream ahead, at most one pool's worth.
  m_lookahead = config.pool_size;
  for (int32_t t = 0; t < threads; ++t) m_workers.emplace_back([this] { worker(); });
  m_slots.resize(size_t(config.pool_size));
  try {
    for (int32_t s = 0; s < config.pool_size; ++s) {
      m_slots[size_t(s)].map = take_next_stream_map(&m_slots[size_t(s)].id);
    }
  } catch (...) {
    {
      std::lock_guard<std::mutex> lock(m_mutex);
      m_stop = true;
    }
    m_wanted.notify_all();
    for (auto& t : m_workers) t.join();
    throw;
  }
  rebuild_unused();
}

MapPool::~MapPool() {
  {
    std::lock_guard<std::mutex> lock(m_mutex);
    m_stop = true;
  }
  m_wanted.notify_all();
  for (auto& t : m_workers) t.join();
}

void MapPool::worker() {
  for (;;) {
    int64_t n;
    {
      std::unique_lock<std::mutex> lock(m_mutex);
      m_wanted.wait(lock, [&] { return m_stop || m_next_to_generate < m_next_to_take + m_lookahead; });
      if (m_stop) return;
      n = m_next_to_generate++;
    }
    const double t0 = now_seconds();
    std::shared_ptr<const PreparedMap> map;
    std::string failure;
    try {
      map = build_map(stream_generator(m_config, n), m_config.seed_base + uint64_t(n), m_config.budget);
    } catch (const std::exception& e) {
      failure = e.what();
    }
    const double dt = now_seconds() - t0;
    {
      std::lock_guard<std::mutex> lock(m_mutex);
      if (map) {
        m_generated[n] = std::move(map);
        ++m_maps_generated;
      } else {
        m_failures[n] = failure;
      }
      m_generation_seconds += dt;
    }
    m_ready.notify_all();
  }
}

std::shared_ptr<const PreparedMap> MapPool::take_next_stream_map(int32_t* id) {
  std::unique_lock<std::mutex> lock(m_mutex);
  const int64_t n = m_next_to_take++;
  *id = int32_t(n);
  m_wanted.notify_all();
  m_ready.wait(lock, [&] { return m_generated.count(n) || m_failures.count(n); });
  if (m_failures.count(n)) {
    throw Error("unbounded map stream: map " + std::to_string(n) + " (" + stream_generator(m_config, n) +
                " seed " + std::to_string(m_config.seed_base + uint64_t(n)) + "): " + m_failures[n]);
  }
  auto map = std::move(m_generated[n]);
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

void MapPool::mark_all_unused() {
  for (Slot& s : m_slots) s.used = false;
  if (m_config.regime == Regime::unbounded) {
    rebuild_unused();  // every slot
  } else {
    m_unused.clear();
    m_unused_head = 0;
  }
}

std::vector<int32_t> MapPool::refresh() {
  std::vector<int32_t> replaced;
  if (m_config.regime != Regime::unbounded) return replaced;
  for (int32_t s = 0; s < size(); ++s) {
    Slot& slot = m_slots[size_t(s)];
    if (!slot.used) continue;
    slot.map = take_next_stream_map(&slot.id);
    slot.used = false;
    replaced.push_back(s);
  }
  rebuild_unused();
  return replaced;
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
