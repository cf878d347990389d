#pragma once
// Configuration of a batch of environments (DESIGN sections 2 and 3). Every
// number here is a default, never a constant buried in the step code.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/task.h"
#include "maps/generators.h"
#include "obs/obs_config.h"

namespace hexnav {

enum class Backend { cpu, cuda };
enum class Regime { bounded, unbounded };
// Which seeds the unbounded regime's map stream uses (DESIGN section 2).
enum class MapStream {
  training,  // seed S, rank r: map seeds (S * 256 + r) * 2^32 + n, n = 0, 1, ...
  held_out,  // ID-Unseen evaluation: map seeds 2^63 + n, whatever the seed
};

// Reset sampler and curriculum (DESIGN section 2).
struct ResetConfig {
  int32_t tries_per_level = 64;
  float fixed_difficulty = -1.0f;  // < 0: the adaptive curriculum; in [0, 1]: every reset uses it
  // A reset at difficulty t asks for no line of sight between start and goal
  // with probability no_sight_probability * t (DESIGN section 2: 0.5); 1
  // makes every hard task one without line of sight (the learning test).
  float no_sight_probability = 0.5f;
  // The reachability rule (DESIGN section 2): the goal is drawn from the
  // start's connected component of the free space, so every task has a path.
  // Off: the goal is drawn from the whole free space (tasks without a path
  // happen on maps of several components; the evaluation counts them).
  bool goal_in_start_component = true;
};

struct EnvConfig {
  int32_t num_envs = 1;         // B
  uint64_t seed = 0;
  Backend backend = Backend::cpu;
  int32_t num_threads = 0;      // CPU backend: 0 = all cores; at most kThreadsPerCore x the cores
  // Bound on the memory the configuration is estimated to need
  // (env/memory_budget.h: buffers, pool and maps), checked before anything is
  // allocated, in bytes. 0: half the machine's physical memory for the host
  // part and, on CUDA, half the device's memory for the device part.
  int64_t memory_limit_bytes = 0;

  TaskConfig task;
  ResetConfig reset;
  ObsKind obs = ObsKind::hex;
  // Whether step() and reset() recompute the observation. Off: the caller
  // asks for it with observe() (a learner that rebuilds observations from
  // replay, or a test that compares them every N steps).
  bool observe_on_step = true;
  HexConfig hex;
  TrisConfig tris;
  RasterConfig raster;

  // maps
  std::vector<std::string> generators = {"forest", "ruins"};  // training generators
  Budget budget;                      // default complex (64x256)
  Regime regime = Regime::unbounded;
  int32_t bounded_seeds = 1000;       // bounded: seeds [seed_base, seed_base + n) of each generator
  uint64_t seed_base = 0;             // bounded: first map seed (the same for every training seed and rank)
  MapStream map_stream = MapStream::training;  // unbounded: the stream's map seeds (stream_map_seed)
  int32_t rank = 0;                   // data-parallel rank in [0, 256): its own map stream and reset streams
                                      // (environment e: stream e + rank * 2^24, so num_envs <= 2^24 where rank > 0)
  int32_t pool_size = 4096;           // unbounded: maps resident at once
  int32_t refresh_steps = 64;         // unbounded: used maps replaced every this many steps
  int32_t generator_threads = 0;      // host threads generating maps, 0 = all cores; at most kThreadsPerCore x the cores
  // Bound on the host bytes of the maps the map store holds (the pool's and
  // those other holders pin, env/map_store.h); 0: no bound.
  int64_t map_store_bytes = 0;
  // Explicit maps (e.g. loaded from files): when non-empty the pool is
  // exactly these maps, in this order (map id = index), drawn from as in the
  // bounded regime; generators, regime and seeds are then ignored.
  std::vector<std::shared_ptr<const Map>> maps;
};

// Seeds of the training stream: S < 2^23, so (S * 256 + r) * 2^32 + n stays
// below the held-out seeds 2^63 + n.
constexpr uint64_t kMaxStreamSeed = uint64_t(1) << 23;
constexpr uint64_t kHeldOutSeedBase = uint64_t(1) << 63;

// The map seed of the unbounded stream's map n for episode seed `seed`.
// Throws hexnav::Error for a training seed >= kMaxStreamSeed.
uint64_t stream_map_seed(const EnvConfig& config, uint64_t seed, int64_t n);

// Caps on sizes that hold whatever the memory (the memory estimate bounds
// the rest: num_envs, pool_size, bounded_seeds, static_resolution).
constexpr int32_t kMaxCellsKept = 4096;          // HEX M
constexpr int32_t kMaxTrianglesPerCell = 4096;   // HEX K_cell
constexpr int32_t kMaxTrisTriangles = 1 << 20;   // TRIS N_max
constexpr int32_t kMaxRasterSide = 4096;         // RASTER G and P
constexpr int32_t kMaxStaticResolution = 8192;   // RASTER static_resolution
constexpr int32_t kMaxTriesPerLevel = 1 << 16;   // reset sampler tries per level

// Throws hexnav::Error naming the first impossible setting (M < 1, s <= 0,
// K_cell < 1, R < 0, an empty or unknown generator list, a size over its
// cap, more threads than kThreadsPerCore x the cores, ...), then, before
// anything is allocated, where the estimated host memory
// (env/memory_budget.h) is over memory_limit_bytes: the message names the
// setting that drives the estimate, the estimate and the limit.
void validate_config(const EnvConfig& config);

}  // namespace hexnav
