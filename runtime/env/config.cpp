#include "env/config.h"

#include <cmath>
#include <sstream>

#include "core/error.h"
#include "env/memory_budget.h"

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

void require_at_most(int64_t v, int64_t hi, const char* name) {
  if (v > hi) reject(std::string(name) + " = " + show(v) + " must be <= " + show(hi));
}

void require_threads(int32_t v, const char* name) {
  const int64_t cap = int64_t(kThreadsPerCore) * core_count();
  if (v > cap) {
    reject(std::string(name) + " = " + show(v) + " must be <= " + show(cap) + " (" + show(kThreadsPerCore) +
           " x the " + show(core_count()) + " cores; 0 = all cores)");
  }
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
  require_at_least(c.num_envs, 1, "num_envs");
  require_at_least(c.num_threads, 0, "num_threads");
  require_threads(c.num_threads, "num_threads");
  require_at_least(c.memory_limit_bytes, 0, "memory_limit_bytes");
  require_positive(c.task.alpha, "alpha");
  require_positive(c.task.epsilon, "epsilon");
  require_at_least(c.task.t_max, 1, "t_max");
  require_at_least(c.reset.tries_per_level, 1, "tries_per_level");
  require_at_most(c.reset.tries_per_level, kMaxTriesPerLevel, "tries_per_level");
  if (!(c.reset.fixed_difficulty < 0.0f || (c.reset.fixed_difficulty >= 0.0f && c.reset.fixed_difficulty <= 1.0f))) {
    reject("fixed_difficulty = " + show(c.reset.fixed_difficulty) + " must be in [0, 1] (or negative for the curriculum)");
  }
  if (!(c.reset.no_sight_probability >= 0.0f && c.reset.no_sight_probability <= 1.0f)) {
    reject("no_sight_probability = " + show(c.reset.no_sight_probability) + " must be in [0, 1]");
  }
  require_positive(c.hex.s, "s");
  require_at_least(c.hex.R, 0, "R");
  require_at_least(c.hex.M, 1, "M");
  require_at_least(c.hex.K_cell, 1, "K_cell");
  require_at_most(c.hex.M, kMaxCellsKept, "M");
  require_at_most(c.hex.K_cell, kMaxTrianglesPerCell, "K_cell");
  if (c.hex.R > 64) reject("R = " + show(c.hex.R) + " must be <= 64");
  require_positive(c.tris.s, "tris s");
  require_at_least(c.tris.n_max, 1, "N_max");
  require_at_most(c.tris.n_max, kMaxTrisTriangles, "N_max");
  require_at_least(c.raster.G, 1, "G");
  require_at_most(c.raster.G, kMaxRasterSide, "G");
  require_at_least(c.raster.P, 1, "P");
  require_at_most(c.raster.P, kMaxRasterSide, "P");
  require_positive(c.raster.rho, "rho");
  require_at_least(c.raster.static_resolution, 2, "raster static_resolution");
  require_at_most(c.raster.static_resolution, kMaxStaticResolution, "raster static_resolution");
  require_at_least(c.generator_threads, 0, "generator_threads");
  require_threads(c.generator_threads, "generator_threads");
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
  if (c.generators.empty()) reject("the generator list is empty");
  for (const std::string& g : c.generators) {
    if (!is_generator(g)) {
      std::string known;
      for (const std::string& n : generator_names()) known += (known.empty() ? "" : ", ") + n;
      reject("unknown generator \"" + g + "\" (known: " + known + ")");
    }
  }
  require_at_least(c.budget.polygons, 1, "budget polygons");
  require_at_least(c.budget.triangles_per_polygon, 1, "budget triangles per polygon");
  require_at_least(c.bounded_seeds, 1, "bounded_seeds");
  require_at_least(c.pool_size, 1, "pool_size");
  require_at_least(c.refresh_steps, 1, "refresh_steps");
  require_at_least(c.map_store_bytes, 0, "map_store_bytes");
  if (c.rank < 0 || c.rank > 255) reject("rank = " + show(c.rank) + " must be in [0, 255]");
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
