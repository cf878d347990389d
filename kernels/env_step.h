#pragma once
// Launchers of the batch step and reset kernels. CUDA-free header (only
// cudaStream_t), so host code includes it with the host compiler.
#include <cuda_runtime_api.h>

#include <cstdint>

#include "env/batch_logic.h"

namespace hexnav {

// Why the step (or observe) refused an environment's state, written into
// the state by a caller (the CPU backend's check_env_state, on the device).
enum class EnvStateError : uint32_t {
  map_slot_out_of_range = 1,
  position_not_finite = 2,
  goal_not_finite = 3,
};

// The first refused environment's record, published to mapped host memory
// by the step (or observe) that found it, raised at the next synchronising
// call (the pattern of observe_states' StateErrorRecord).
struct EnvStateErrorRecord {
  unsigned long long code_env = ~0ull;  // (environment << 8) | EnvStateError, ~0 when none
  int32_t from_observe = 0;             // 1: found by observe(), 0: by step()
  int32_t map_slot = 0;                 // the environment's state as it was read
  float position[2] = {0, 0}, goal[2] = {0, 0};
};

// Per-step scratch and counters in device memory.
struct StepDeviceState {
  int32_t* block_resets = nullptr;       // [blocks * kStepThreads] each step block's finished environments, ascending
  int32_t* block_reset_count = nullptr;  // [blocks] how many each step block lists
  int32_t* blocks_finished = nullptr;    // [1] step blocks done this call (the last one gathers); 0 between calls
  int32_t* reset_list = nullptr;   // [B] the environments that finished, ascending: reset r is reset_list[r]
  int32_t* reset_count = nullptr;  // [1] how many finished
  int32_t* bad_action = nullptr;   // [1] lowest non-finite action element, INT32_MAX if none
  int32_t* host_bad_action = nullptr;  // [1] pinned host memory: bad_action as of the last step
  // [1] the lowest refused environment's (e << 8) | EnvStateError, ~0 if none;
  // set, the step moves nothing and the observation kernels write nothing
  unsigned long long* bad_state = nullptr;
  EnvStateErrorRecord* host_state_error = nullptr;  // [1] pinned, mapped: bad_state's record as of the last step
  int32_t* step_successes = nullptr;  // [1] this call's successes
  int32_t* step_collisions = nullptr; // [1]
  int32_t* step_truncations = nullptr;// [1]
  Curriculum* curriculum = nullptr;   // [1]
  int32_t* unused_head = nullptr;     // [1] pool: next unused slot index
  int32_t* head_before = nullptr;     // [1] unused_head before this call's resets
  uint8_t* slot_used = nullptr;       // [pool size] 1 once an episode started on the slot
  int64_t* totals = nullptr;          // [kStepTotals] counters since reset (finish_step_bookkeeping)
  int32_t reset_blocks = 1;           // grid of the reset kernel (host value)
  int32_t step_min_blocks = 1;        // the step kernel's build, step_min_blocks_for (host value)
  int32_t reset_group_warps = 0;      // warps per reset: 0 sized per step (reset_group_warps), else 1, 2 or 4
};

// Where the pool lives on the device.
struct DevicePool {
  const MapView* maps = nullptr;        // [size]
  const int32_t* map_ids = nullptr;     // [size]
  int32_t size = 0;
  const int32_t* unused_slots = nullptr;  // [unused_count]
  int32_t unused_count = 0;
};

// Threads per block of the step kernel, and its blocks for B environments
// (one thread each).
constexpr int32_t kStepThreads = 256;
inline int32_t step_blocks_for(int32_t B) { return (B + kStepThreads - 1) / kStepThreads; }
// The step kernel's build for B environments on `sm_count` multiprocessors
// (env_step_kernel.cuh): no register cap (two blocks per SM) while the grid
// fits one wave of them, else 3 blocks per SM (fewer registers, more
// blocks resident).
inline int32_t step_min_blocks_for(int32_t B, int32_t sm_count) {
  return step_blocks_for(B) <= 2 * sm_count ? 1 : 3;
}

// Blocks of the reset kernel for B environments on a device with `sm_count`
// multiprocessors: a warp per environment at most, and no more blocks than
// the device holds at once (the kernel sizes its groups of warps per reset
// by the grid, reset_group_warps).
int32_t reset_blocks_for(int32_t B, int32_t sm_count);

// One step: action and state check, move and flags, curriculum,
// auto-resets. All asynchronous on `stream`; a non-finite action, or an
// environment whose map slot is outside [0, pool.size) or whose position or
// goal is not finite, leaves every state untouched and sets *bad_action or
// *bad_state (the step publishes the record to st.host_state_error).
void launch_env_step(const EnvArrays& s, const float* d_actions, const DevicePool& pool, const StepParams& sp,
                     const StepDeviceState& st, int32_t B, cudaStream_t stream);

// observe()'s own state check: sets *st.bad_state for the lowest bad
// environment (as the step does), so the observation kernels given
// st.bad_state as `refused` write nothing; then publishing the record.
void launch_check_env_state(const EnvArrays& s, int32_t pool_size, const StepDeviceState& st, int32_t B,
                            cudaStream_t stream);
void launch_publish_env_state_error(const EnvArrays& s, const StepDeviceState& st, cudaStream_t stream);

// Resets every environment (episode 0), as at construction or reset(seed).
void launch_env_reset_all(const EnvArrays& s, const DevicePool& pool, const StepParams& sp,
                          const StepDeviceState& st, int32_t B, cudaStream_t stream);

}  // namespace hexnav
