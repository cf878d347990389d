#include "env/memory_budget.h"

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <thread>

#include "core/error.h"
#include "env/batch_env.h"

namespace hexnav {
namespace {

// Element counts in double: a product of int32 settings overflows int64.
double bytes_of(const std::vector<BufferView>& views) {
  double total = 0;
  for (const BufferView& v : views) {
    double n = double(dtype_size(v.dtype));
    for (int64_t d : v.shape) n *= double(d);
    total += n;
  }
  return total;
}

std::string gib(double bytes) {
  char text[64];
  std::snprintf(text, sizeof text, "%.3g GiB", bytes / (1024.0 * 1024.0 * 1024.0));
  return text;
}

std::string bytes_text(double bytes) {
  char text[96];
  std::snprintf(text, sizeof text, "%.0f bytes (%s)", bytes, gib(bytes).c_str());
  return text;
}

}  // namespace

int64_t physical_memory_bytes() {
  const long pages = ::sysconf(_SC_PHYS_PAGES), page = ::sysconf(_SC_PAGE_SIZE);
  return pages > 0 && page > 0 ? int64_t(pages) * int64_t(page) : 0;
}

int32_t core_count() { return std::max(1, int32_t(std::thread::hardware_concurrency())); }

int64_t host_memory_limit(const EnvConfig& c) {
  return c.memory_limit_bytes > 0 ? c.memory_limit_bytes : physical_memory_bytes() / 2;
}

MemoryEstimate estimate_memory(const EnvConfig& c) {
  MemoryEstimate e;
  const double B = double(c.num_envs);
  const double state = bytes_of(state_layout(c)), obs = bytes_of(observation_layout(c));
  // the backends' per-env scratch (done flags, reset lists, slots taken): 16 bytes an env
  e.buffer_bytes = state + obs + 16.0 * B;

  double per_map = kGeneratedMapBytes;
  if (c.obs == ObsKind::raster) {
    const double G = c.raster.G, S = c.raster.static_resolution;
    per_map += 4.0 * (2.0 * G * G + 2.0 * S * S);  // occupancy and SDF, global and static grids
  }
  double resident = 0;
  if (!c.maps.empty()) {
    double triangles = 0;
    for (const auto& m : c.maps) {
      if (m) triangles += double(m->geometry.obstacle_triangles.size() + m->geometry.free_triangles.size());
    }
    e.maps = resident = double(c.maps.size());
    e.map_bytes = per_map * e.maps + kExplicitMapBytesPerTriangle * triangles;
    e.maps_setting = "maps (" + std::to_string(c.maps.size()) + " explicit maps)";
    e.device_bytes = e.buffer_bytes + e.map_bytes;
    return e;
  }
  if (c.regime == Regime::bounded) {
    e.maps = resident = double(c.bounded_seeds) * double(c.generators.size());
    e.maps_setting = "bounded_seeds = " + std::to_string(c.bounded_seeds) + " (x " +
                     std::to_string(c.generators.size()) + " generators)";
  } else {
    // the pool's maps plus the stream's maps the workers generate ahead (at most one pool's worth)
    resident = double(c.pool_size);
    e.maps = 2.0 * double(c.pool_size);
    e.maps_setting = "pool_size = " + std::to_string(c.pool_size) + " (x 2: the pool and the stream generated ahead)";
  }
  e.map_bytes = per_map * e.maps;
  e.device_bytes = e.buffer_bytes + per_map * resident;
  return e;
}

void check_memory_estimate(double estimate, int64_t limit, const MemoryEstimate& parts, const EnvConfig& c,
                           const std::string& what, const std::string& limit_source) {
  if (limit <= 0 || estimate <= double(limit)) return;
  std::string cause;
  if (parts.buffer_bytes >= parts.map_bytes) {
    cause = "num_envs = " + std::to_string(c.num_envs) + " with the observation sizes (buffers of " +
            bytes_text(parts.buffer_bytes) + ")";
  } else {
    cause = parts.maps_setting + ": " + std::to_string(int64_t(parts.maps)) + " maps of about " +
            bytes_text(parts.map_bytes / std::max(1.0, parts.maps)) + " each";
  }
  throw Error("invalid environment setting: " + cause + " needs an estimated " + bytes_text(estimate) + " of " +
              what + " memory, over the limit memory_limit_bytes = " + bytes_text(double(limit)) + " (" +
              limit_source + "); lower the setting, or raise memory_limit_bytes");
}

}  // namespace hexnav
