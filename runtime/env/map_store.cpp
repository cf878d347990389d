#include "env/map_store.h"

#include "core/error.h"
#include "obs/cpu_obs.h"

namespace hexnav {
namespace {

template <class T>
int64_t vector_bytes(const std::vector<T>& v) {
  return int64_t(v.size() * sizeof(T));
}

}  // namespace

int64_t map_host_bytes(const StoredMap& s) {
  int64_t b = 0;
  if (const PreparedMap* m = s.map.get()) {
    b += int64_t(sizeof(PreparedMap)) + vector_bytes(m->triangles) + vector_bytes(m->area) +
         vector_bytes(m->centroid) + vector_bytes(m->cell_start) + vector_bytes(m->cell_triangles) +
         vector_bytes(m->centroid_cell_start) + vector_bytes(m->centroid_cell_triangles) +
         vector_bytes(m->free_triangles) + vector_bytes(m->free_area_cdf) + vector_bytes(m->free_component) +
         vector_bytes(m->component_first) + vector_bytes(m->component_cdf) + vector_bytes(m->component_area) +
         vector_bytes(m->free_area_guide);
  }
  if (const RasterStatics* r = s.raster.get()) {
    b += vector_bytes(r->global_occupancy) + vector_bytes(r->global_sdf) + vector_bytes(r->occupancy) +
         vector_bytes(r->sdf);
  }
  return b;
}

void MapStore::insert(int32_t id, StoredMap map) {
  std::lock_guard<std::mutex> lock(m_mutex);
  auto it = m_entries.find(id);
  if (it != m_entries.end()) {
    ++it->second.pins;
    ++m_pins;
    return;
  }
  if (!map.map) throw Error("map store: map " + std::to_string(id) + " is null");
  const int64_t bytes = map_host_bytes(map);
  if (m_max_bytes > 0 && m_bytes + bytes > m_max_bytes) {
    throw Error("map store: holding map " + std::to_string(id) + " would take " + std::to_string(m_bytes + bytes) +
                " bytes, over the bound map_store_bytes = " + std::to_string(m_max_bytes) + "; " +
                std::to_string(m_entries.size()) + " maps are resident with " + std::to_string(m_pins) +
                " pins: release pinned maps (unpin) or raise the bound");
  }
  m_entries.emplace(id, Entry{std::move(map), 1, bytes});
  m_bytes += bytes;
  ++m_pins;
  ++m_version;
}

void MapStore::pin(const int32_t* ids, int64_t n) {
  std::lock_guard<std::mutex> lock(m_mutex);
  for (int64_t i = 0; i < n; ++i) {
    if (!m_entries.count(ids[i])) {
      throw Error("map store: pin: map id " + std::to_string(ids[i]) + " (index " + std::to_string(i) +
                  ") is not resident (unknown, or freed after its last pin)");
    }
  }
  for (int64_t i = 0; i < n; ++i) ++m_entries[ids[i]].pins;
  m_pins += n;
}

void MapStore::unpin(const int32_t* ids, int64_t n) {
  std::lock_guard<std::mutex> lock(m_mutex);
  std::map<int32_t, int64_t> releases;
  for (int64_t i = 0; i < n; ++i) {
    auto it = m_entries.find(ids[i]);
    if (it == m_entries.end() || ++releases[ids[i]] > it->second.pins) {
      throw Error("map store: unpin: map id " + std::to_string(ids[i]) + " (index " + std::to_string(i) +
                  ") is not pinned that often");
    }
  }
  for (const auto& [id, count] : releases) {
    auto it = m_entries.find(id);
    it->second.pins -= count;
    m_pins -= count;
    if (it->second.pins == 0) {
      m_bytes -= it->second.bytes;
      m_entries.erase(it);
      ++m_version;
    }
  }
}

StoredMap MapStore::find(int32_t id) const {
  std::lock_guard<std::mutex> lock(m_mutex);
  auto it = m_entries.find(id);
  return it == m_entries.end() ? StoredMap{} : it->second.map;
}

MapStoreStats MapStore::stats() const {
  std::lock_guard<std::mutex> lock(m_mutex);
  return {int64_t(m_entries.size()), m_bytes, m_pins, m_max_bytes};
}

uint64_t MapStore::version() const {
  std::lock_guard<std::mutex> lock(m_mutex);
  return m_version;
}

std::vector<std::pair<int32_t, StoredMap>> MapStore::resident() const {
  std::lock_guard<std::mutex> lock(m_mutex);
  std::vector<std::pair<int32_t, StoredMap>> out;
  out.reserve(m_entries.size());
  for (const auto& [id, e] : m_entries) out.emplace_back(id, e.map);
  return out;
}

}  // namespace hexnav
