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
  const int32_t n = *st.reset_count;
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

constexpr int32_t kWarpSize = 32;
constexpr int32_t kResetThreads = 128;

// Which of the lanes in `candidates` hold a blocked segment start-goal
// (segment_blocked_grid's answer), as far as the caller needs it: the
// rows of all their segments' cells (SegmentCells), numbered one after
// another over the candidates in lane order, are walked 32 at a time, one
// per lane, so a round waits for about its rows / 32 rather than for its
// longest line-of-sight walk, and the lanes do not diverge over walks of
// different lengths. The walk stops once the lowest candidate not yet
// cleared (all rows walked, none blocked) is known to be blocked: the
// caller takes the lowest lane, which that candidate then is. Called by
// all 32 lanes together; every lane gets the answer.
__device__ inline unsigned warp_blocked_lanes(const MapView& m, unsigned candidates, const StartGoal& mine,
                                             int32_t lane) {
  constexpr unsigned kAll = 0xffffffffu;
  const bool candidate = (candidates >> lane) & 1u;
  const bool inside = candidate && segment_inside_domain(mine.start, mine.goal);
  unsigned blocked = __ballot_sync(kAll, candidate && !inside);  // leaving D is blocked
  const int32_t rows = inside ? SegmentCells(mine.start, mine.goal, m.grid_cells).rows() : 0;
  int32_t end = rows;  // inclusive prefix sum of the rows over the lanes
  for (int32_t d = 1; d < kWarpSize; d <<= 1) {
    const int32_t v = __shfl_up_sync(kAll, end, d);
    if (lane >= d) end += v;
  }
  const int32_t begin = end - rows, total = __shfl_sync(kAll, end, kWarpSize - 1);
  for (int32_t base = 0;; base += kWarpSize) {
    const unsigned walked = __ballot_sync(kAll, candidate && end <= base);  // every row of these lanes tested
    const unsigned open = candidates & ~(walked & ~blocked);
    const unsigned lowest = open & (0u - open);
    if (lowest == 0 || (lowest & blocked)) return blocked;
    const int32_t f = base + lane;  // this lane's row, counted over all candidates
    int32_t k = 0;                  // the candidate whose rows hold f: the last lane with begin <= f
    for (int32_t step = kWarpSize / 2; step > 0; step >>= 1) {
      if (__shfl_sync(kAll, begin, k + step) <= f) k += step;
    }
    const int32_t first = __shfl_sync(kAll, begin, k);
    const Vec2 p{__shfl_sync(kAll, mine.start.x, k), __shfl_sync(kAll, mine.start.y, k)};
    const Vec2 q{__shfl_sync(kAll, mine.goal.x, k), __shfl_sync(kAll, mine.goal.y, k)};
    bool hit = false;
    if (f < total) {
      const SegmentCells cells(p, q, m.grid_cells);
      hit = segment_meets_row(m, cells, cells.box.i0 + (f - first));
    }
    blocked |= __reduce_or_sync(kAll, hit ? 1u << k : 0u);
  }
}

// The reset sampler with one warp per reset: the lanes run 32 consecutive
// tries of a level at once (check_try), then share the line-of-sight tests
// of the tries that need one and could still come first; the lowest lane
// that passed holds the first passing try, so the start and goal are those
// of the sequential sample_start_goal (step_logic.h) bit for bit. Tries
// beyond the winner are wasted work, never a different answer. Called by
// all 32 lanes together.
__device__ inline StartGoal sample_start_goal_warp(const MapView& m, const RngStream& rng, uint32_t episode,
                                                   float t, const StepParams& sp, int32_t lane) {
  constexpr unsigned kAll = 0xffffffffu;
  const SamplerPlan plan = sampler_plan(rng, episode, t);
  for (int32_t level = 0; level < kSamplerLevels; ++level) {
    for (int32_t first_try = 0; first_try < sp.tries_per_level; first_try += kWarpSize) {
      const int32_t i = first_try + lane;
      StartGoal sg{};
      const TryCheck c =
          i < sp.tries_per_level ? check_try(m, rng, episode, level, i, plan, sp, &sg) : TryCheck::rejected;
      unsigned passed = __ballot_sync(kAll, c == TryCheck::accepted);
      unsigned pending = __ballot_sync(kAll, c == TryCheck::needs_blocked_sight);
      if (passed) pending &= (passed & (0u - passed)) - 1u;  // only lanes below the first accepted one
      if (pending) passed |= warp_blocked_lanes(m, pending, sg, lane);
      if (passed) {
        const int winner = __ffs(passed) - 1;
        return {{__shfl_sync(kAll, sg.start.x, winner), __shfl_sync(kAll, sg.start.y, winner)},
                {__shfl_sync(kAll, sg.goal.x, winner), __shfl_sync(kAll, sg.goal.y, winner)}};
      }
    }
  }
  return {m.fallback_start, m.fallback_goal};
}

// One warp per finished environment, in reset order, over a grid that fills
// the device: the reset's latency is a few rounds of tries, not one thread's
// whole rejection loop (the step waits for its slowest reset).
__global__ void reset_envs_kernel(EnvArrays s, DevicePool pool, StepParams sp, StepDeviceState st, int32_t first) {
  const int32_t lane = int32_t(threadIdx.x) % kWarpSize;
  const int32_t warps = int32_t(gridDim.x) * (kResetThreads / kWarpSize);
  const int32_t n = *st.reset_count;
  const PoolView pv = pool_view_of(pool, *st.head_before);
  const float mean = st.curriculum->mean;
  for (int32_t r = (int32_t(blockIdx.x) * kResetThreads + int32_t(threadIdx.x)) / kWarpSize; r < n; r += warps) {
    const int32_t e = st.reset_list[r];
    const uint32_t episode = first ? 0u : s.episode[e] + 1u;
    const RngStream rng = reset_stream(sp, e);
    const ResetChoice c = choose_reset(rng, episode, r, pv, mean, sp);
    const StartGoal sg = sample_start_goal_warp(pool.maps[c.slot], rng, episode, c.difficulty, sp, lane);
    if (lane == 0) {
      start_episode(s, e, episode, c, sg, pv);
      st.slot_used[c.slot] = 1;
    }
  }
}

__global__ void mark_all_done_kernel(int32_t* done, int32_t B) {
  const int32_t e = int32_t(blockIdx.x) * blockDim.x + threadIdx.x;
  if (e < B) done[e] = 1;
}

}  // namespace hexnav
