#include "env/config.h"

#include <cmath>
#include <sstream>

#include "core/error.h"
#include "env/memory_budget.h"
#include "env/settings.h"

namespace hexnav {
namespace {

[[noreturn]] void reject(const std::string& what) { throw Error("invalid environment setting: " + what); }

template <class T>
std::string show(T v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

void require_positive(float v, const char* name) {
  if (!(std::isfinite(v) && v > 0.0f)) reject(std::string(name) + " = " + show(v) + " must be a finite number > 0");
}

void require_at_least(int64_t v, int64_t lo, const char* name) {
  if (v < lo) reject(std::string(name) + " = " + show(v) + " must be >= " + show(lo));
}

}  // namespace

uint64_t stream_map_seed(const EnvConfig& c, uint64_t seed, int64_t n) {
  if (c.map_stream == MapStream::held_out) return kHeldOutSeedBase + uint64_t(n);
  if (seed >= kMaxStreamSeed) {
    reject("seed = " + show(seed) + " must be < 2^23 = " + show(kMaxStreamSeed) +
           " in the unbounded regime (its map seeds (seed * 256 + rank) * 2^32 + n stay below the held-out "
           "seeds 2^63 + n)");
  }
  return ((seed * 256 + uint64_t(c.rank)) << 32) + uint64_t(n);
}

namespace {
void validate_generator_settings(const EnvConfig& c);
}  // namespace

void validate_config(const EnvConfig& c) {
  // every setting's own range and words (env/settings.h); those of generated
  // maps only where there are no explicit maps
  for (const Setting& s : env_settings()) {
    if (!s.generated_maps_only) check_setting(s, s.get(c));
  }
  // what no single setting says: TRIS's scale (the setting s sets both), the
  // explicit maps
  require_positive(c.tris.s, "tris s");
  for (size_t i = 0; i < c.maps.size(); ++i) {
    if (!c.maps[i]) reject("maps[" + show(i) + "] is null");
  }
  if (c.maps.empty()) validate_generator_settings(c);
  const MemoryEstimate e = estimate_memory(c);
  // the CUDA backend keeps its buffers on the device (checked there against the device's memory)
  const double host = e.map_bytes + (c.backend == Backend::cpu ? e.buffer_bytes : 0.0);
  check_memory_estimate(host, host_memory_limit(c), e, c, "host",
                        c.memory_limit_bytes > 0 ? "as given" : "the default: half the machine's physical memory");
}

namespace {

void validate_generator_settings(const EnvConfig& c) {
  for (const Setting& s : env_settings()) {
    if (s.generated_maps_only) check_setting(s, s.get(c));
  }
  require_at_least(c.budget.polygons, 1, "budget polygons");
  require_at_least(c.budget.triangles_per_polygon, 1, "budget triangles per polygon");
  if (c.rank > 0 && c.num_envs > (int32_t(1) << 24)) {
    reject("num_envs = " + show(c.num_envs) + " must be <= 2^24 on rank " + show(c.rank) +
           " (environment e of rank r has the reset stream e + r * 2^24)");
  }
  if (c.regime == Regime::unbounded) stream_map_seed(c, c.seed, 0);
  if (c.regime == Regime::bounded &&
      int64_t(c.bounded_seeds) * int64_t(c.generators.size()) > int64_t(1) << 30) {
    reject("bounded pool of " + show(int64_t(c.bounded_seeds) * int64_t(c.generators.size())) + " maps is too large");
  }
}

}  // namespace

}  // namespace hexnav
