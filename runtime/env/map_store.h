#pragma once
// The map store: resolves a global map id to its prepared map, in every
// regime, for every holder (DESIGN section 5, "Replay"). Holders pin the maps
// they reference; a map stays resident while pinned at least once and is
// freed with its last pin. The environment's pool pins the maps in its slots;
// a replay pins the maps its transitions reference, so an observation of a
// stored state can be rebuilt after the pool has replaced its map.
// Thread-safe.
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <vector>

#include "maps/prepared.h"

namespace hexnav {

struct RasterStatics;

// One resident map: the prepared map, and its RASTER static grids where the
// environment observes RASTER (null otherwise).
struct StoredMap {
  std::shared_ptr<const PreparedMap> map;
  std::shared_ptr<const RasterStatics> raster;
};

struct MapStoreStats {
  int64_t maps = 0;       // resident maps
  int64_t bytes = 0;      // their host bytes (map_host_bytes)
  int64_t pins = 0;       // pins held, over all holders
  int64_t max_bytes = 0;  // the bound; 0: none
};

// Host bytes of one prepared map (its arrays) and of its raster statics.
int64_t map_host_bytes(const StoredMap& m);

class MapStore {
 public:
  // `max_bytes` bounds the resident maps' host bytes (0: no bound).
  explicit MapStore(int64_t max_bytes = 0) : m_max_bytes(max_bytes) {}
  MapStore(const MapStore&) = delete;
  MapStore& operator=(const MapStore&) = delete;

  // Pins `id` once, holding `map` under it if `id` is not resident yet.
  // Throws hexnav::Error, holding nothing new, where that would pass the
  // byte bound; the message names the pinned maps.
  void insert(int32_t id, StoredMap map);
  // Pins each id once more; every id must be resident (else hexnav::Error
  // naming the first that is not, and no pin is taken).
  void pin(const int32_t* ids, int64_t n);
  // Releases one pin of each id; every id must be pinned (else hexnav::Error
  // naming it, and no pin is released). A map is freed with its last pin.
  void unpin(const int32_t* ids, int64_t n);

  // The map under `id`, or an empty StoredMap when it is not resident.
  StoredMap find(int32_t id) const;
  MapStoreStats stats() const;
  // Changes whenever a map becomes resident or is freed (device mirrors
  // compare it to know when to update).
  uint64_t version() const;
  // Every resident map, by ascending id.
  std::vector<std::pair<int32_t, StoredMap>> resident() const;

 private:
  struct Entry {
    StoredMap map;
    int64_t pins = 0;
    int64_t bytes = 0;
  };
  mutable std::mutex m_mutex;
  std::map<int32_t, Entry> m_entries;
  int64_t m_bytes = 0, m_pins = 0, m_max_bytes = 0;
  uint64_t m_version = 0;
};

}  // namespace hexnav
