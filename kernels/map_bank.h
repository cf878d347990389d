#pragma once
// The map bank on the device (DESIGN section 4): every pool map's packed
// triangle arrays, grids, free-triangle table and (for RASTER) static grids
// in one allocation, with a MapView per slot whose pointers point into it.
// Uploads go through pinned staging on a caller's stream, asynchronously.
#include <cuda_runtime_api.h>

#include <cstdint>
#include <vector>

#include "maps/map_view.h"
#include "maps/prepared.h"

namespace hexnav {

struct RasterStatics;

// Device pointers to one map's RASTER static grids.
struct RasterStaticsView {
  const float* global_occupancy = nullptr;  // [G][G]
  const float* global_sdf = nullptr;        // [G][G]
  const float* occupancy = nullptr;         // [n][n]
  const float* sdf = nullptr;               // [n][n]
  int32_t G = 0, n = 0;
};

class DeviceMapBank {
 public:
  DeviceMapBank() = default;
  ~DeviceMapBank();
  DeviceMapBank(const DeviceMapBank&) = delete;
  DeviceMapBank& operator=(const DeviceMapBank&) = delete;

  // Packs the maps (and, when `raster` is non-empty, their static grids:
  // raster[i] belongs to maps[i]) and uploads them on `stream`. Waits for
  // this bank's previous upload first (its staging buffer is reused).
  void upload(const std::vector<const PreparedMap*>& maps, const std::vector<int32_t>& map_ids,
              const std::vector<const RasterStatics*>& raster, cudaStream_t stream);
  // Recorded after the last upload; streams that read the bank wait on it.
  cudaEvent_t ready_event() const { return m_ready; }

  int32_t size() const { return m_size; }
  int32_t max_triangles() const { return m_max_triangles; }
  const MapView* d_views() const { return m_d_views; }               // [size]
  const int32_t* d_map_ids() const { return m_d_map_ids; }           // [size]
  const RasterStaticsView* d_raster() const { return m_d_raster; }   // [size] or null
  int64_t device_bytes() const { return int64_t(m_capacity); }

 private:
  void* m_d_data = nullptr;
  size_t m_capacity = 0;
  void* m_h_staging = nullptr;
  size_t m_staging_capacity = 0;
  MapView* m_d_views = nullptr;
  int32_t* m_d_map_ids = nullptr;
  RasterStaticsView* m_d_raster = nullptr;
  int32_t m_size = 0, m_views_capacity = 0, m_max_triangles = 0;
  cudaEvent_t m_ready = nullptr;
};

}  // namespace hexnav
