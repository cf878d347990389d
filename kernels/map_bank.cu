#include <cuda_runtime.h>

#include <cstring>
#include <type_traits>

#include "cuda_check.h"
#include "map_bank.h"
#include "obs/cpu_obs.h"

namespace hexnav {
namespace {

constexpr size_t kAlign = 256;
size_t align_up(size_t v) { return (v + kAlign - 1) / kAlign * kAlign; }

// Lays out arrays in one byte range: first pass measures, second copies.
struct Packer {
  uint8_t* host = nullptr;  // null while measuring
  size_t offset = 0;
  template <class T>
  size_t add(const T* data, size_t count) {
    const size_t at = offset;
    if (host && count) std::memcpy(host + at, data, count * sizeof(T));
    offset = align_up(offset + count * sizeof(T));
    return at;
  }
  template <class T>
  size_t add(const std::vector<T>& v) {
    return add(v.data(), v.size());
  }
};

// Where each map's arrays start in the packed bank: the arrays of
// for_each_map_array in its order, then (RASTER) the four static grids.
struct MapOffsets {
  std::vector<size_t> arrays;
  size_t global_occupancy = 0, global_sdf = 0, occupancy = 0, sdf = 0;
};

size_t pack(Packer& p, const std::vector<const PreparedMap*>& maps, const std::vector<const RasterStatics*>& raster,
            std::vector<MapOffsets>& offsets) {
  offsets.resize(maps.size());
  for (size_t i = 0; i < maps.size(); ++i) {
    const PreparedMap& m = *maps[i];
    MapOffsets& o = offsets[i];
    o.arrays.clear();
    for_each_map_array([&](auto prepared_member, auto) { o.arrays.push_back(p.add(m.*prepared_member)); });
    if (!raster.empty()) {
      const RasterStatics& r = *raster[i];
      o.global_occupancy = p.add(r.global_occupancy);
      o.global_sdf = p.add(r.global_sdf);
      o.occupancy = p.add(r.occupancy);
      o.sdf = p.add(r.sdf);
    }
  }
  return p.offset;
}

}  // namespace

DeviceMapBank::~DeviceMapBank() {
  if (m_ready) HEXNAV_CUDA_CHECK_NOTHROW(cudaEventSynchronize(m_ready));
  HEXNAV_CUDA_CHECK_NOTHROW(cudaFree(m_d_data));
  HEXNAV_CUDA_CHECK_NOTHROW(cudaFree(m_d_views));
  HEXNAV_CUDA_CHECK_NOTHROW(cudaFree(m_d_map_ids));
  HEXNAV_CUDA_CHECK_NOTHROW(cudaFree(m_d_raster));
  HEXNAV_CUDA_CHECK_NOTHROW(cudaFreeHost(m_h_staging));
  if (m_ready) HEXNAV_CUDA_CHECK_NOTHROW(cudaEventDestroy(m_ready));
}

void DeviceMapBank::upload(const std::vector<const PreparedMap*>& maps, const std::vector<int32_t>& map_ids,
                           const std::vector<const RasterStatics*>& raster, cudaStream_t stream) {
  if (!m_ready) HEXNAV_CUDA_CHECK(cudaEventCreateWithFlags(&m_ready, cudaEventDisableTiming));
  HEXNAV_CUDA_CHECK(cudaEventSynchronize(m_ready));  // the staging buffer is free again

  std::vector<MapOffsets> offsets;
  Packer measure;
  const size_t data_bytes = pack(measure, maps, raster, offsets);
  const int32_t n = int32_t(maps.size());
  const size_t views_bytes = align_up(sizeof(MapView) * size_t(n));
  const size_t ids_bytes = align_up(sizeof(int32_t) * size_t(n));
  const size_t raster_bytes = raster.empty() ? 0 : align_up(sizeof(RasterStaticsView) * size_t(n));
  const size_t staging_bytes = data_bytes + views_bytes + ids_bytes + raster_bytes;

  if (data_bytes > m_capacity) {
    HEXNAV_CUDA_CHECK(cudaStreamSynchronize(stream));  // nothing may still read the old bank
    HEXNAV_CUDA_CHECK(cudaFree(m_d_data));
    m_d_data = nullptr;
    HEXNAV_CUDA_CHECK(cudaMalloc(&m_d_data, data_bytes));
    m_capacity = data_bytes;
  }
  if (n > m_views_capacity) {
    HEXNAV_CUDA_CHECK(cudaStreamSynchronize(stream));
    HEXNAV_CUDA_CHECK(cudaFree(m_d_views));
    HEXNAV_CUDA_CHECK(cudaFree(m_d_map_ids));
    HEXNAV_CUDA_CHECK(cudaFree(m_d_raster));
    m_d_views = nullptr;
    m_d_map_ids = nullptr;
    m_d_raster = nullptr;
    HEXNAV_CUDA_CHECK(cudaMalloc(&m_d_views, views_bytes));
    HEXNAV_CUDA_CHECK(cudaMalloc(&m_d_map_ids, ids_bytes));
    HEXNAV_CUDA_CHECK(cudaMalloc(&m_d_raster, align_up(sizeof(RasterStaticsView) * size_t(n))));
    m_views_capacity = n;
  }
  if (staging_bytes > m_staging_capacity) {
    HEXNAV_CUDA_CHECK(cudaFreeHost(m_h_staging));
    m_h_staging = nullptr;
    HEXNAV_CUDA_CHECK(cudaMallocHost(&m_h_staging, staging_bytes));
    m_staging_capacity = staging_bytes;
  }

  uint8_t* host = static_cast<uint8_t*>(m_h_staging);
  Packer copy{host, 0};
  pack(copy, maps, raster, offsets);

  const uint8_t* base = static_cast<const uint8_t*>(m_d_data);
  MapView* views = reinterpret_cast<MapView*>(host + data_bytes);
  int32_t* ids = reinterpret_cast<int32_t*>(host + data_bytes + views_bytes);
  RasterStaticsView* rviews = reinterpret_cast<RasterStaticsView*>(host + data_bytes + views_bytes + ids_bytes);
  m_max_triangles = 0;
  for (int32_t i = 0; i < n; ++i) {
    const PreparedMap& m = *maps[size_t(i)];
    const MapOffsets& o = offsets[size_t(i)];
    // the arrays in for_each_map_array's order, as pack laid them out
    size_t array = 0;
    const MapView v = map_view_with(m, [&](const auto& host_array) {
      using T = typename std::decay_t<decltype(host_array)>::value_type;
      return reinterpret_cast<const T*>(base + o.arrays[array++]);
    });
    views[i] = v;
    ids[i] = map_ids[size_t(i)];
    if (v.num_triangles > m_max_triangles) m_max_triangles = v.num_triangles;
    if (!raster.empty()) {
      const RasterStatics& r = *raster[size_t(i)];
      RasterStaticsView rv;
      rv.global_occupancy = reinterpret_cast<const float*>(base + o.global_occupancy);
      rv.global_sdf = reinterpret_cast<const float*>(base + o.global_sdf);
      rv.occupancy = reinterpret_cast<const float*>(base + o.occupancy);
      rv.sdf = reinterpret_cast<const float*>(base + o.sdf);
      rv.G = r.G;
      rv.n = r.n;
      rviews[i] = rv;
    }
  }
  m_size = n;
  HEXNAV_CUDA_CHECK(cudaMemcpyAsync(m_d_data, host, data_bytes, cudaMemcpyHostToDevice, stream));
  HEXNAV_CUDA_CHECK(cudaMemcpyAsync(m_d_views, views, sizeof(MapView) * size_t(n), cudaMemcpyHostToDevice, stream));
  HEXNAV_CUDA_CHECK(cudaMemcpyAsync(m_d_map_ids, ids, sizeof(int32_t) * size_t(n), cudaMemcpyHostToDevice, stream));
  if (!raster.empty()) {
    HEXNAV_CUDA_CHECK(
        cudaMemcpyAsync(m_d_raster, rviews, sizeof(RasterStaticsView) * size_t(n), cudaMemcpyHostToDevice, stream));
  }
  HEXNAV_CUDA_CHECK(cudaEventRecord(m_ready, stream));
}

}  // namespace hexnav
