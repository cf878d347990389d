#pragma once
// Kernels of the batch step: the per-environment work is the shared
// host-device code of env/batch_logic.h; these kernels only map threads to
// environments and do the batch-wide integer reductions.
#include <cuda_runtime.h>

#include <cstdint>

#include "env/batch_logic.h"
#include "env_step.h"

namespace hexnav {

// The CUDA backend's segment query: the map's uniform grid.
struct GridBlocked {
  const MapView* maps;
  __device__ bool operator()(int32_t slot, Vec2 p, Vec2 q) const { return segment_blocked_grid(maps[slot], p, q); }
};

__device__ inline PoolView pool_view_of(const DevicePool& pool, int32_t head) {
  PoolView v;
  v.maps = pool.maps;
  v.map_ids = pool.map_ids;
  v.size = pool.size;
  v.unused_slots = pool.unused_slots;
  v.unused_head = head;
  v.unused_count = pool.unused_count;
  return v;
}

// Finds the lowest index of a non-finite action element.
__global__ void check_actions_kernel(const float* actions, int64_t n, int32_t* bad_action) {
  const int64_t i = int64_t(blockIdx.x) * blockDim.x + threadIdx.x;
  if (i < n && !isfinite(actions[i])) atomicMin(bad_action, int32_t(i));
}

// Moves every environment; counts this call's outcomes (integers: exact in any order).
__global__ void step_envs_kernel(EnvArrays s, const Vec2* actions, DevicePool pool, StepParams sp,
                                 StepDeviceState st, int32_t B) {
  const int32_t e = int32_t(blockIdx.x) * blockDim.x + threadIdx.x;
  if (e >= B) return;
  if (*st.bad_action != INT32_MAX) {
    st.done[e] = 0;
    return;
  }
  const bool done = step_env(s, e, actions[e], sp, GridBlocked{pool.maps});
  st.done[e] = done ? 1 : 0;
  if (done) {
    const bool success = s.reward[e] > 0.0f;
    if (success) atomicAdd(st.step_successes, 1);
    if (s.terminated[e] && !success) atomicAdd(st.step_collisions, 1);
    if (s.truncated[e]) atomicAdd(st.step_truncations, 1);
  }
}

// One thread: the curriculum update and the pool head, between the step and
// the resets (DESIGN section 2: episodes finish, the curriculum updates,
// then the resets draw t).
__global__ void finish_step_kernel(StepDeviceState st, DevicePool pool, int32_t B, int32_t first) {
  if (*st.bad_action != INT32_MAX) return;  // refused step: nothing finished, nothing counts
  const int32_t n = st.reset_rank[B - 1] + st.done[B - 1];
  const int32_t k = *st.step_successes;
  if (!first) *st.curriculum = curriculum_update(*st.curriculum, n, k);
  const int32_t head = *st.unused_head;
  *st.head_before = head;
  const int32_t left = pool.unused_count - head;
  const int32_t fresh = n < left ? n : (left > 0 ? left : 0);
  *st.unused_head = head + fresh;
  if (!first) {
    st.totals[0] += B;
    st.totals[1] += n;
    st.totals[2] += *st.step_collisions;
    st.totals[3] += k;
    st.totals[4] += *st.step_truncations;
    st.totals[5] += fresh;
  }
  *st.step_successes = 0;
  *st.step_collisions = 0;
  *st.step_truncations = 0;
}

__global__ void reset_envs_kernel(EnvArrays s, DevicePool pool, StepParams sp, StepDeviceState st, int32_t B,
                                  int32_t first) {
  const int32_t e = int32_t(blockIdx.x) * blockDim.x + threadIdx.x;
  if (e >= B || !st.done[e]) return;
  const uint32_t episode = first ? 0u : s.episode[e] + 1u;
  reset_env(s, e, episode, st.reset_rank[e], pool_view_of(pool, *st.head_before), st.curriculum->mean, sp,
            GridBlocked{pool.maps});
  st.slot_used[s.map_slot[e]] = 1;
}

__global__ void mark_all_done_kernel(int32_t* done, int32_t B) {
  const int32_t e = int32_t(blockIdx.x) * blockDim.x + threadIdx.x;
  if (e < B) done[e] = 1;
}

}  // namespace hexnav
