#pragma once
// The device side of the map store for observe_states (DESIGN section 5,
// "Replay"): every resident map of the host store, holding on the device only
// what the observation kind reads (HEX, TRIS: the obstacle triangles, their
// areas and centroids; RASTER: the static grids), in one allocation per map,
// and a table sorted by map id that the kernels search. The table's header
// lives at a fixed device address, so a captured CUDA graph keeps working
// after the bank grows or changes. CUDA-free header (cudaStream_t only).
#include <cuda_runtime_api.h>

#include <cstdint>
#include <map>
#include <vector>

#include "env/config.h"
#include "env/map_store.h"
#include "maps/map_view.h"
#include "map_bank.h"

namespace hexnav {

// What the kernels read of the bank, at a fixed device address.
struct DeviceMapTable {
  const int32_t* ids = nullptr;              // [count] ascending
  const MapView* views = nullptr;            // [count]
  const RasterStaticsView* raster = nullptr; // [count] (RASTER only)
  int32_t count = 0;
};

// Per-row scratch of observe_states and its error record.
struct StateObservationScratch {
  MapView* row_views = nullptr;            // [capacity]
  RasterStaticsView* row_raster = nullptr; // [capacity]
  int32_t* rows = nullptr;                 // [capacity] 0, 1, 2, ... (the kernels' map_slot)
  // the first bad row: (row << 8) | ObserveStateError, ~0 when none
  unsigned long long* refused = nullptr;   // [1] device
  int64_t capacity = 0;
};

// Why observe_states refused a row.
enum class ObserveStateError : uint32_t {
  unknown_map = 1,
  position_not_finite = 2,
  goal_not_finite = 3,
  at_goal = 4,
  too_many_triangles = 5,  // more than the shared-memory bound the call was launched with
};

// What the host reports of a refused call: the row and its inputs.
struct StateErrorRecord {
  unsigned long long code_row = ~0ull;  // (row << 8) | ObserveStateError
  int32_t map_id = 0;
  float position[2] = {0, 0}, goal[2] = {0, 0};
};

class DeviceObservationBank {
 public:
  explicit DeviceObservationBank(ObsKind kind);
  ~DeviceObservationBank();
  DeviceObservationBank(const DeviceObservationBank&) = delete;
  DeviceObservationBank& operator=(const DeviceObservationBank&) = delete;

  // Brings the device copy up to the store's resident maps: uploads the new
  // ones, frees the gone ones. Synchronises `stream` first (no kernel may
  // still read a freed map); a no-op when the store has not changed.
  void sync(const MapStore& store, cudaStream_t stream);
  bool current(const MapStore& store) const { return m_version == store.version() && m_synced; }

  const DeviceMapTable* d_table() const { return m_d_table; }
  int32_t max_triangles() const { return m_max_triangles; }
  int64_t resident_maps() const { return int64_t(m_maps.size()); }
  int64_t device_bytes() const { return m_bytes; }  // the maps' device bytes (tables not counted)

 private:
  struct DeviceMap {
    void* data = nullptr;
    int64_t bytes = 0;
    MapView view;
    RasterStaticsView raster;
  };
  void upload_map(int32_t id, const StoredMap& map);

  ObsKind m_kind;
  std::map<int32_t, DeviceMap> m_maps;
  uint64_t m_version = 0;
  bool m_synced = false;
  int64_t m_bytes = 0;
  int32_t m_max_triangles = 0;
  DeviceMapTable* m_d_table = nullptr;  // [1]
  int32_t* m_d_ids = nullptr;
  MapView* m_d_views = nullptr;
  RasterStaticsView* m_d_raster = nullptr;
  int64_t m_table_capacity = 0;
};

// Device bytes one map takes in a bank for `kind` (the figure the
// environment reports per map).
int64_t observation_map_device_bytes(const StoredMap& map, ObsKind kind);

// Resolves each row's map id in the table, checks its position and goal,
// and writes the rows' views into the scratch, or the first bad row into
// scratch.refused. All on `stream`; capturable.
void launch_resolve_states(const DeviceMapTable* table, const int32_t* map_ids, const Vec2* positions,
                           const Vec2* goals, int64_t n, int32_t max_triangles, const StateObservationScratch& scratch,
                           cudaStream_t stream);
// Copies the first bad row's record (with the row's inputs) to mapped host
// memory `h_record`, after the observation kernels.
void launch_publish_state_error(const int32_t* map_ids, const Vec2* positions, const Vec2* goals,
                                const StateObservationScratch& scratch, StateErrorRecord* d_record,
                                cudaStream_t stream);

}  // namespace hexnav
