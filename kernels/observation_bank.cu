#include <cuda_runtime.h>

#include <cstring>

#include "cuda_check.h"
#include "device/launch.cuh"
#include "env/step_logic.h"
#include "obs/cpu_obs.h"
#include "observation_bank.h"

namespace hexnav {
namespace {

constexpr size_t kAlign = 256;
size_t align_up(size_t v) { return (v + kAlign - 1) / kAlign * kAlign; }

// The arrays of one map a bank for `kind` holds, as (host pointer, bytes).
struct Piece {
  const void* data;
  size_t bytes;
};

template <class T>
Piece piece(const std::vector<T>& v) {
  return {v.data(), v.size() * sizeof(T)};
}

std::vector<Piece> pieces_of(const StoredMap& m, ObsKind kind) {
  if (kind == ObsKind::raster) {
    const RasterStatics& r = *m.raster;
    return {piece(r.global_occupancy), piece(r.global_sdf), piece(r.occupancy), piece(r.sdf)};
  }
  if (kind == ObsKind::none) return {};
  return {piece(m.map->triangles), piece(m.map->area), piece(m.map->centroid)};
}

template <class T>
T* reallocate(T* old, int64_t count) {
  HEXNAV_CUDA_CHECK(cudaFree(old));
  T* p = nullptr;
  HEXNAV_CUDA_CHECK(cudaMalloc(reinterpret_cast<void**>(&p), size_t(count > 0 ? count : 1) * sizeof(T)));
  return p;
}

__device__ inline bool finite2(Vec2 v) { return isfinite(v.x) && isfinite(v.y); }

__device__ inline void refuse(unsigned long long* refused, int64_t row, ObserveStateError why) {
  atomicMin(refused, (static_cast<unsigned long long>(row) << 8) | static_cast<unsigned long long>(why));
}

__global__ void resolve_states_kernel(const DeviceMapTable* table, const int32_t* map_ids, const Vec2* positions,
                                      const Vec2* goals, int64_t n, int32_t max_triangles,
                                      StateObservationScratch scratch) {
  const int64_t i = int64_t(blockIdx.x) * blockDim.x + threadIdx.x;
  if (i >= n) return;
  const Vec2 x = positions[i], g = goals[i];
  if (!finite2(x)) return refuse(scratch.refused, i, ObserveStateError::position_not_finite);
  if (!finite2(g)) return refuse(scratch.refused, i, ObserveStateError::goal_not_finite);
  if (x == g) return refuse(scratch.refused, i, ObserveStateError::at_goal);
  const DeviceMapTable t = *table;
  const int32_t id = map_ids[i];
  int32_t lo = 0, len = t.count;  // the first entry with ids[k] >= id
  while (len > 0) {
    const int32_t half = len / 2;
    if (t.ids[lo + half] < id) {
      lo += half + 1;
      len -= half + 1;
    } else {
      len = half;
    }
  }
  if (lo >= t.count || t.ids[lo] != id) return refuse(scratch.refused, i, ObserveStateError::unknown_map);
  if (t.views[lo].num_triangles > max_triangles) {
    return refuse(scratch.refused, i, ObserveStateError::too_many_triangles);
  }
  scratch.row_views[i] = t.views[lo];
  if (t.raster) scratch.row_raster[i] = t.raster[lo];
}

__global__ void publish_state_error_kernel(const int32_t* map_ids, const Vec2* positions, const Vec2* goals,
                                           StateObservationScratch scratch, StateErrorRecord* record) {
  const unsigned long long code_row = *scratch.refused;
  StateErrorRecord r;
  r.code_row = code_row;
  if (code_row != ~0ull) {
    const int64_t row = int64_t(code_row >> 8);
    r.map_id = map_ids[row];
    r.position[0] = positions[row].x;
    r.position[1] = positions[row].y;
    r.goal[0] = goals[row].x;
    r.goal[1] = goals[row].y;
  }
  *record = r;
}

}  // namespace

int64_t observation_map_device_bytes(const StoredMap& map, ObsKind kind) {
  size_t bytes = 0;
  for (const Piece& p : pieces_of(map, kind)) bytes += align_up(p.bytes);
  return int64_t(bytes);
}

DeviceObservationBank::DeviceObservationBank(ObsKind kind) : m_kind(kind) {
  HEXNAV_CUDA_CHECK(cudaMalloc(reinterpret_cast<void**>(&m_d_table), sizeof(DeviceMapTable)));
  const DeviceMapTable empty;
  HEXNAV_CUDA_CHECK(cudaMemcpy(m_d_table, &empty, sizeof(empty), cudaMemcpyHostToDevice));
}

DeviceObservationBank::~DeviceObservationBank() {
  HEXNAV_CUDA_CHECK_NOTHROW(cudaDeviceSynchronize());
  for (auto& [id, m] : m_maps) HEXNAV_CUDA_CHECK_NOTHROW(cudaFree(m.data));
  HEXNAV_CUDA_CHECK_NOTHROW(cudaFree(m_d_table));
  HEXNAV_CUDA_CHECK_NOTHROW(cudaFree(m_d_ids));
  HEXNAV_CUDA_CHECK_NOTHROW(cudaFree(m_d_views));
  HEXNAV_CUDA_CHECK_NOTHROW(cudaFree(m_d_raster));
}

void DeviceObservationBank::upload_map(int32_t id, const StoredMap& map) {
  const std::vector<Piece> pieces = pieces_of(map, m_kind);
  size_t bytes = 0;
  for (const Piece& p : pieces) bytes += align_up(p.bytes);
  std::vector<uint8_t> staging(bytes);
  std::vector<size_t> offset;
  size_t at = 0;
  for (const Piece& p : pieces) {
    if (p.bytes) std::memcpy(staging.data() + at, p.data, p.bytes);
    offset.push_back(at);
    at += align_up(p.bytes);
  }
  DeviceMap d;
  d.bytes = int64_t(bytes);
  HEXNAV_CUDA_CHECK(cudaMalloc(&d.data, bytes ? bytes : 1));
  if (bytes) HEXNAV_CUDA_CHECK(cudaMemcpy(d.data, staging.data(), bytes, cudaMemcpyHostToDevice));
  const uint8_t* base = static_cast<const uint8_t*>(d.data);
  if (m_kind == ObsKind::raster) {
    d.raster.global_occupancy = reinterpret_cast<const float*>(base + offset[0]);
    d.raster.global_sdf = reinterpret_cast<const float*>(base + offset[1]);
    d.raster.occupancy = reinterpret_cast<const float*>(base + offset[2]);
    d.raster.sdf = reinterpret_cast<const float*>(base + offset[3]);
    d.raster.G = map.raster->G;
    d.raster.n = map.raster->n;
  } else if (m_kind != ObsKind::none) {
    d.view.triangles = reinterpret_cast<const Triangle*>(base + offset[0]);
    d.view.area = reinterpret_cast<const float*>(base + offset[1]);
    d.view.centroid = reinterpret_cast<const Vec2*>(base + offset[2]);
    d.view.num_triangles = int32_t(map.map->triangles.size());
  }
  m_bytes += d.bytes;
  m_maps.emplace(id, d);
}

void DeviceObservationBank::sync(const MapStore& store, cudaStream_t stream) {
  if (current(store)) return;
  HEXNAV_CUDA_CHECK(cudaStreamSynchronize(stream));
  const uint64_t version = store.version();
  const std::vector<std::pair<int32_t, StoredMap>> resident = store.resident();
  // free the maps the store no longer holds, upload the new ones
  std::map<int32_t, const StoredMap*> wanted;
  for (const auto& [id, m] : resident) wanted.emplace(id, &m);
  for (auto it = m_maps.begin(); it != m_maps.end();) {
    if (wanted.count(it->first)) {
      ++it;
      continue;
    }
    HEXNAV_CUDA_CHECK(cudaFree(it->second.data));
    m_bytes -= it->second.bytes;
    it = m_maps.erase(it);
  }
  for (const auto& [id, m] : resident) {
    if (!m_maps.count(id)) upload_map(id, m);
  }
  // the sorted table (std::map iterates by ascending id)
  const int64_t count = int64_t(m_maps.size());
  std::vector<int32_t> ids;
  std::vector<MapView> views;
  std::vector<RasterStaticsView> raster;
  m_max_triangles = 0;
  for (const auto& [id, d] : m_maps) {
    ids.push_back(id);
    views.push_back(d.view);
    raster.push_back(d.raster);
    if (d.view.num_triangles > m_max_triangles) m_max_triangles = d.view.num_triangles;
  }
  if (count > m_table_capacity) {
    const int64_t capacity = count * 2;
    m_d_ids = reallocate(m_d_ids, capacity);
    m_d_views = reallocate(m_d_views, capacity);
    m_d_raster = reallocate(m_d_raster, capacity);
    m_table_capacity = capacity;
  }
  if (count) {
    HEXNAV_CUDA_CHECK(cudaMemcpy(m_d_ids, ids.data(), size_t(count) * sizeof(int32_t), cudaMemcpyHostToDevice));
    HEXNAV_CUDA_CHECK(cudaMemcpy(m_d_views, views.data(), size_t(count) * sizeof(MapView), cudaMemcpyHostToDevice));
    HEXNAV_CUDA_CHECK(
        cudaMemcpy(m_d_raster, raster.data(), size_t(count) * sizeof(RasterStaticsView), cudaMemcpyHostToDevice));
  }
  DeviceMapTable table;
  table.ids = m_d_ids;
  table.views = m_d_views;
  table.raster = m_kind == ObsKind::raster ? m_d_raster : nullptr;
  table.count = int32_t(count);
  HEXNAV_CUDA_CHECK(cudaMemcpy(m_d_table, &table, sizeof(table), cudaMemcpyHostToDevice));
  m_version = version;
  m_synced = true;
}

void launch_resolve_states(const DeviceMapTable* table, const int32_t* map_ids, const Vec2* positions,
                           const Vec2* goals, int64_t n, int32_t max_triangles, const StateObservationScratch& scratch,
                           cudaStream_t stream) {
  launch_kernel("resolve_states_kernel", resolve_states_kernel, dim3(blocks_for(n)), dim3(kThreadsPerBlock), 0,
                stream, table, map_ids, positions, goals, n, max_triangles, scratch);
}

void launch_publish_state_error(const int32_t* map_ids, const Vec2* positions, const Vec2* goals,
                                const StateObservationScratch& scratch, StateErrorRecord* d_record,
                                cudaStream_t stream) {
  launch_kernel("publish_state_error_kernel", publish_state_error_kernel, dim3(1), dim3(1), 0, stream, map_ids,
                positions, goals, scratch, d_record);
}

}  // namespace hexnav
