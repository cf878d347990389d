#pragma once
// What a configuration will allocate, estimated before anything is
// allocated, so that an impossible size is refused at once with the setting
// that drives it (issue 14) rather than after minutes of generation or by the
// kernel's out-of-memory killer. Plain C++.
#include <cstdint>
#include <string>

#include "env/config.h"

namespace hexnav {

// Host bytes the estimate charges one generated map (prepared arrays, the
// CPU backend's collider, bookkeeping): an upper bound of what the eight
// generators make at any budget (the largest, teotihuacan, averages 73 KB of
// map_host_bytes at the complex budget; the generators stop adding
// triangles beyond it), not counting RASTER statics.
constexpr double kGeneratedMapBytes = 128.0 * 1024.0;
// Per triangle (obstacle or free) of an explicit map, on top of
// kGeneratedMapBytes: its packed arrays, grid entries and collider nodes.
constexpr double kExplicitMapBytesPerTriangle = 256.0;

// Hard caps that hold whatever the memory: a thread count beyond
// kThreadsPerCore times the cores only slows a run down, and beyond a few
// thousand the OpenMP runtime or the C library fails to create them.
constexpr int32_t kThreadsPerCore = 4;

struct MemoryEstimate {
  double buffer_bytes = 0;   // state, step outputs, observations and per-env scratch (B rows)
  double maps = 0;           // maps held at the peak (pool plus generated-ahead stream, or the bounded set)
  double map_bytes = 0;      // their bytes (kGeneratedMapBytes + RASTER statics each)
  double host_bytes() const { return buffer_bytes + map_bytes; }
  // CUDA: the device holds the buffers and a mirror of the resident pool.
  double device_bytes = 0;
  std::string maps_setting;  // the setting that decides the map count, e.g. "pool_size = 4096 (x2: ...)"
};

MemoryEstimate estimate_memory(const EnvConfig& config);

// The machine's physical memory in bytes (sysconf), 0 when unknown.
int64_t physical_memory_bytes();
// The cores this process may use (std::thread::hardware_concurrency, >= 1).
int32_t core_count();
// The host limit the configuration runs under: memory_limit_bytes where
// given, else half the physical memory (0: unknown, no bound).
int64_t host_memory_limit(const EnvConfig& config);

// Throws hexnav::Error naming the largest part of the estimate (buffers:
// num_envs and the observation sizes; maps: the map count setting), the
// estimate and the limit where estimate > limit. `what` says which memory
// ("host", "device 0") and `limit_source` how the limit was set.
void check_memory_estimate(double estimate, int64_t limit, const MemoryEstimate& parts, const EnvConfig& config,
                           const std::string& what, const std::string& limit_source);

}  // namespace hexnav
