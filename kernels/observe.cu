#include <algorithm>
#include <vector>

#include "core/hex.h"
#include "device/launch.cuh"
#include "hex_obs_kernel.cuh"
#include "observe.h"
#include "raster_obs_kernel.cuh"
#include "tris_obs_kernel.cuh"

namespace hexnav {
namespace {

size_t hex_shared_bytes(const HexConfig& c, int32_t max_triangles) {
  return HexSharedLayout{hex_cell_count(c.R), c.M, c.K_cell, max_triangles}.bytes();
}

size_t tris_shared_bytes(const TrisConfig& c, int32_t max_triangles) {
  return 4 * size_t(max_triangles) + 4 * size_t(c.n_max);
}

int shared_limit() {
  int device = 0, limit = 0;
  HEXNAV_CUDA_CHECK(cudaGetDevice(&device));
  HEXNAV_CUDA_CHECK(cudaDeviceGetAttribute(&limit, cudaDevAttrMaxSharedMemoryPerBlockOptin, device));
  return limit;
}

template <class Kernel>
void allow_shared(Kernel kernel, size_t bytes) {
  if (bytes > 48 * 1024) {
    HEXNAV_CUDA_CHECK(cudaFuncSetAttribute(kernel, cudaFuncAttributeMaxDynamicSharedMemorySize, int(bytes)));
  }
}

}  // namespace

HexCellOrder::HexCellOrder(int32_t R) {
  std::vector<Axial> cells;
  for (int32_t i = 0; i < hex_cell_count(R); ++i) cells.push_back(hex_cell_at(i, R));
  std::sort(cells.begin(), cells.end(), hex_nearer);
  std::vector<int32_t> order;
  for (const Axial& h : cells) order.push_back(hex_cell_index(h, R));
  HEXNAV_CUDA_CHECK(cudaMalloc(reinterpret_cast<void**>(&m_d_order), order.size() * sizeof(int32_t)));
  HEXNAV_CUDA_CHECK(cudaMemcpy(m_d_order, order.data(), order.size() * sizeof(int32_t), cudaMemcpyHostToDevice));
}

HexCellOrder::~HexCellOrder() { HEXNAV_CUDA_CHECK_NOTHROW(cudaFree(m_d_order)); }

void check_observation_fits(const EnvConfig& config, int32_t max_triangles) {
  size_t need = 0;
  const char* what = "";
  if (config.obs == ObsKind::hex) {
    need = hex_shared_bytes(config.hex, max_triangles);
    what = "HEX";
  } else if (config.obs == ObsKind::tris) {
    need = tris_shared_bytes(config.tris, max_triangles);
    what = "TRIS";
  } else {
    return;
  }
  const int limit = shared_limit();
  if (need > size_t(limit)) {
    throw Error(std::string("the CUDA ") + what + " observation needs " + std::to_string(need) +
                " bytes of shared memory per environment for maps of " + std::to_string(max_triangles) +
                " triangles (R = " + std::to_string(config.hex.R) + ", M = " + std::to_string(config.hex.M) +
                ", K_cell = " + std::to_string(config.hex.K_cell) + "); this device allows " +
                std::to_string(limit) + ": use smaller maps or settings, or the CPU backend");
  }
}

void launch_hex_observation(const ObserveInputs& in, const HexConfig& c, const int32_t* d_cell_order,
                            const HexOutputs& out, cudaStream_t stream) {
  const size_t bytes = hex_shared_bytes(c, in.max_triangles);
  allow_shared(hex_observation_kernel, bytes);
  launch_kernel("hex_observation_kernel", hex_observation_kernel, dim3(unsigned(in.B)), dim3(kHexThreads), bytes,
                stream, in, c, d_cell_order, out);
}

void launch_tris_observation(const ObserveInputs& in, const TrisConfig& c, const TrisOutputs& out,
                             cudaStream_t stream) {
  const size_t bytes = tris_shared_bytes(c, in.max_triangles);
  allow_shared(tris_observation_kernel, bytes);
  launch_kernel("tris_observation_kernel", tris_observation_kernel, dim3(unsigned(in.B)), dim3(kTrisThreads), bytes,
                stream, in, c, out);
}

void launch_raster_observation(const ObserveInputs& in, const RasterStaticsView* d_raster, const RasterConfig& c,
                               const TaskConfig& task, const RasterOutputs& out, cudaStream_t stream) {
  const int64_t global_pixels = int64_t(in.B) * c.G * c.G;
  const int64_t local_pixels = int64_t(in.B) * c.P * c.P;
  launch_kernel("raster_global_kernel", raster_global_kernel, dim3(blocks_for(global_pixels)),
                dim3(kThreadsPerBlock), 0, stream, in, d_raster, c.G, task.epsilon, out.global);
  launch_kernel("raster_local_kernel", raster_local_kernel, dim3(blocks_for(local_pixels)), dim3(kThreadsPerBlock),
                0, stream, in, d_raster, c.P, c.rho, task.epsilon, out.local, out.nav);
}

}  // namespace hexnav
