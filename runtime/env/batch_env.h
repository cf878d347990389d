#pragma once
// The batch environment: B goal-conditioned navigation environments in
// structure-of-arrays buffers, stepped by a backend chosen at run time
// (Backend::cpu or Backend::cuda) behind this one interface. Plain C++: the
// bindings and the learner include it without CUDA or LibTorch headers.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "env/buffers.h"
#include "env/config.h"
#include "env/step_logic.h"

namespace hexnav {

// Counters since the last reset(); resets and collisions are integer counts.
struct EnvStats {
  int64_t steps = 0;             // env-steps (B per step call)
  int64_t resets = 0;            // auto-resets (not counting reset())
  int64_t collisions = 0;
  int64_t successes = 0;
  int64_t truncations = 0;
  int64_t fresh_resets = 0;      // resets that got a map no episode had used
  int64_t maps_generated = 0;    // unbounded regime: stream maps generated
  double generation_seconds = 0; // wall time the generator threads spent
  double reset_seconds = 0;      // wall time inside resets (CPU backend)
  double fresh_fraction() const { return resets ? double(fresh_resets) / double(resets) : 0.0; }
};

class BatchEnv {
 public:
  virtual ~BatchEnv() = default;

  virtual const EnvConfig& config() const = 0;
  int32_t num_envs() const { return config().num_envs; }

  // Resets every environment with this seed (episode counters restart, the
  // curriculum restarts at ema 0.7, mean 0), then computes the observation.
  virtual void reset(uint64_t seed) = 0;

  // One step of every environment. `actions` is [B, 2] float32, ego frame,
  // on the backend's device (host memory for cpu, device memory for cuda).
  // Throws hexnav::Error, changing no state, if an action is NaN or infinite
  // (the CUDA backend reports it at the next synchronising call: see there).
  // Finished environments auto-reset inside the call; outputs land in the
  // "reward", "terminated", "truncated" and "final/..." buffers. The
  // observation is recomputed unless config().obs is none.
  virtual void step(const float* actions) = 0;

  // Recomputes the observation buffers for the current state.
  virtual void observe() = 0;

  // Waits until the backend's queued work is done and throws any error it
  // reported (CUDA: a non-finite action; CPU: nothing is ever pending).
  virtual void synchronize() {}

  // The CUDA stream (a cudaStream_t) the backend queues its work on, for
  // callers that order their own work after a step or capture steps in a
  // CUDA graph; nullptr for the CPU backend.
  virtual void* native_stream() const { return nullptr; }

  // Every buffer the backend owns: "state/position" [B,2], "state/goal" [B,2],
  // "state/map_slot" [B] int32, "state/map_id" [B] int32 (global map id),
  // "state/step_count" [B] int32, "state/episode" [B] uint32,
  // "state/difficulty" [B], "reward" [B], "terminated" [B] uint8,
  // "truncated" [B] uint8, "final/position" [B,2], "final/goal" [B,2],
  // "final/map_id" [B] int32 (valid where terminated or truncated), and the
  // observation buffers under "obs/..." (obs_buffer_names()).
  virtual std::vector<BufferView> buffers() = 0;
  BufferView buffer(const std::string& name);

  virtual Curriculum curriculum() const = 0;
  virtual EnvStats stats() const = 0;
};

// The observation buffer names and shapes of a configuration, e.g. for hex:
// obs/E [B,M,K,12], obs/tri_mask [B,M,K] u8, obs/centers [B,M,2],
// obs/cell_mask [B,M] u8, obs/nav [B,7].
std::vector<BufferView> observation_layout(const EnvConfig& config);

// The step constants of a configuration and seed, as both backends pass
// them to the shared step code (clearance = alpha / 4).
StepParams step_params_of(const EnvConfig& config, uint64_t seed);

// Validates the configuration and builds the backend it names.
std::unique_ptr<BatchEnv> make_batch_env(const EnvConfig& config);

// Whether a CUDA device answers (false when built without HEXNAV_CUDA).
bool cuda_available();

}  // namespace hexnav
