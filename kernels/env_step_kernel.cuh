#pragma once
// Kernels of the batch step: the per-environment work is the shared
// host-device code of env/batch_logic.h; these kernels only map threads to
// environments and do the batch-wide integer reductions.
#include <cuda_runtime.h>

#include <cstdint>

#include "device/launch.cuh"
#include "device/warp_scan.cuh"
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

// Environment e's state as a caller may have written it: its map slot must
// index the pool, its position and goal be finite (the CPU backend's
// check_env_state); the lowest bad environment goes to *bad_state.
__device__ inline void check_env_state(const EnvArrays& s, int32_t e, int32_t pool_size,
                                       unsigned long long* bad_state) {
  const int32_t slot = s.map_slot[e];
  const Vec2 x = s.position[e], g = s.goal[e];
  EnvStateError why;
  if (!is_map_slot(slot, pool_size)) {
    why = EnvStateError::map_slot_out_of_range;
  } else if (!(isfinite(x.x) && isfinite(x.y))) {
    why = EnvStateError::position_not_finite;
  } else if (!(isfinite(g.x) && isfinite(g.y))) {
    why = EnvStateError::goal_not_finite;
  } else {
    return;
  }
  atomicMin(bad_state, (static_cast<unsigned long long>(e) << 8) | static_cast<unsigned long long>(why));
}

// Finds the lowest index of a non-finite action element (n = 2 B of them)
// and the lowest environment whose state is out of range.
// Launched overlapped, like the step's other two kernels: each waits for
// the kernel before it, then lets the next one launch.
__global__ void check_actions_kernel(const float* actions, int64_t n, int32_t* bad_action, EnvArrays s, int32_t B,
                                     int32_t pool_size, unsigned long long* bad_state) {
  const int64_t i = int64_t(blockIdx.x) * blockDim.x + threadIdx.x;
  wait_for_previous_kernel();  // the actions may come from the kernel before
  let_next_kernel_launch();
  if (i < n && !isfinite(actions[i])) atomicMin(bad_action, int32_t(i));
  if (i < B) check_env_state(s, int32_t(i), pool_size, bad_state);
}

// observe()'s state check, one thread per environment.
__global__ void check_env_state_kernel(EnvArrays s, int32_t B, int32_t pool_size, unsigned long long* bad_state) {
  const int64_t e = int64_t(blockIdx.x) * blockDim.x + threadIdx.x;
  if (e < B) check_env_state(s, int32_t(e), pool_size, bad_state);
}

// Copies *bad_state and the refused environment's state to the mapped host
// record (a plain store of the code when nothing was refused).
__device__ inline void publish_env_state_error(const EnvArrays& s, const StepDeviceState& st, int32_t from_observe) {
  const unsigned long long code_env = *st.bad_state;
  if (code_env == ~0ull) {
    st.host_state_error->code_env = code_env;
    return;
  }
  const int32_t e = int32_t(code_env >> 8);
  EnvStateErrorRecord r;
  r.code_env = code_env;
  r.from_observe = from_observe;
  r.map_slot = s.map_slot[e];
  r.position[0] = s.position[e].x;
  r.position[1] = s.position[e].y;
  r.goal[0] = s.goal[e].x;
  r.goal[1] = s.goal[e].y;
  *st.host_state_error = r;
}

__global__ void publish_env_state_error_kernel(EnvArrays s, StepDeviceState st) {
  publish_env_state_error(s, st, /*from_observe=*/1);
}

// The curriculum update and the pool head, between the step and the resets
// (DESIGN section 2: episodes finish, the curriculum updates, then the
// resets draw t), for the n resets of reset_list. One thread. The counters
// were written by other blocks' atomics: read from L2 (__ldcg).
__device__ inline void finish_step(const StepDeviceState& st, const DevicePool& pool, int32_t B, int32_t first,
                                   int32_t n) {
  const int32_t head = *st.unused_head;
  *st.head_before = head;
  const int32_t left = pool.unused_count - head;
  const int32_t fresh = n < left ? n : (left > 0 ? left : 0);
  *st.unused_head = head + fresh;
  if (!first) {
    StepTally t;
    t.finished = n;
    t.successes = __ldcg(st.step_successes);
    t.collisions = __ldcg(st.step_collisions);
    t.timeouts = __ldcg(st.step_truncations);
    *st.curriculum = finish_step_bookkeeping(*st.curriculum, t, fresh, B, st.totals);
  }
  *st.step_successes = 0;
  *st.step_collisions = 0;
  *st.step_truncations = 0;
}

// reset_list and reset_count from the blocks' own lists (block b's finished
// environments, ascending, at block_resets[b * kStepThreads ...], their
// number at block_reset_count[b]): an exclusive scan of the counts, 256
// blocks at a time, then each thread copies its block's list with its
// loads issued together. Called by every thread of one block of
// kStepThreads; returns the number of resets.
__device__ inline int32_t gather_resets(const StepDeviceState& st, int32_t blocks) {
  __shared__ int32_t warp_sums[kStepThreads / kWarpSize];
  const int32_t lane = int32_t(threadIdx.x) % kWarpSize, warp = int32_t(threadIdx.x) / kWarpSize;
  int32_t offset = 0;
  for (int32_t base = 0; base < blocks; base += kStepThreads) {
    const int32_t b = base + int32_t(threadIdx.x);
    const int32_t count = b < blocks ? __ldcg(st.block_reset_count + b) : 0;
    int32_t end = warp_inclusive_sum(count, lane);  // over the warp, then over the warps below
    if (lane == kWarpSize - 1) warp_sums[warp] = end;
    __syncthreads();
    int32_t chunk = 0;
    for (int32_t w = 0; w < kStepThreads / kWarpSize; ++w) {
      if (w < warp) end += warp_sums[w];
      chunk += warp_sums[w];
    }
    int32_t* out = st.reset_list + offset + end - count;
    const int32_t* in = st.block_resets + int64_t(b) * kStepThreads;
    constexpr int32_t kBatch = 8;
    for (int32_t k0 = 0; k0 < count; k0 += kBatch) {
      int32_t v[kBatch];
#pragma unroll
      for (int32_t u = 0; u < kBatch; ++u) v[u] = k0 + u < count ? __ldcg(in + k0 + u) : 0;
#pragma unroll
      for (int32_t u = 0; u < kBatch; ++u) {
        if (k0 + u < count) out[k0 + u] = v[u];
      }
    }
    offset += chunk;
    __syncthreads();  // warp_sums is rewritten by the next chunk
  }
  return offset;
}

// Moves every environment and counts this call's outcomes (integers: exact
// in any order); each block lists its finished environments in order, and
// the last block to finish gathers the lists into reset_list and finishes
// the step (the curriculum, the pool head, the host's copy of the action
// flag), so a step is three launches: check, this, resets.
//
// Two builds of one kernel (env_step.h, step_min_blocks_for): MinBlocks = 1
// keeps every value in registers (92, two blocks per SM), for grids of at
// most one wave; MinBlocks = 3 caps the registers at 80 (a 44-byte spill),
// which fits a third block per SM and wins where the grid is many waves.
template <int MinBlocks>
__global__ void __launch_bounds__(kStepThreads, MinBlocks) step_envs_kernel(EnvArrays s, const Vec2* actions,
                                                                            DevicePool pool, StepParams sp,
                                                                            StepDeviceState st, int32_t B) {
  __shared__ int32_t warp_counts[kStepThreads / kWarpSize];
  __shared__ bool last_block;
  const int32_t e = int32_t(blockIdx.x) * kStepThreads + int32_t(threadIdx.x);
  const int32_t lane = int32_t(threadIdx.x) % kWarpSize, warp = int32_t(threadIdx.x) / kWarpSize;
  wait_for_previous_kernel();
  let_next_kernel_launch();
  // refused step (a bad action or state): nothing moves, nothing finishes.
  // The flags were set by check_actions_kernel's atomics: read from L2. An
  // environment whose slot is not a pool slot is never stepped, whatever
  // the flag says (the state may have been written after the check). The
  // two flags and the slot are loaded side by side: one memory latency
  // before the step's own loads, not three in a row.
  const int32_t bad_action = __ldcg(st.bad_action);
  const unsigned long long bad_state = __ldcg(st.bad_state);
  const int32_t slot = e < B ? s.map_slot[e] : -1;
  const bool refused = (bad_action != INT32_MAX) | (bad_state != ~0ull);
  bool done = false;
  if (!refused && is_map_slot(slot, pool.size)) {
    const Outcome o = step_env(s, e, actions[e], sp, GridBlocked{pool.maps});
    done = is_finished(o);
    if (o == Outcome::success) atomicAdd(st.step_successes, 1);
    if (o == Outcome::collision) atomicAdd(st.step_collisions, 1);
    if (o == Outcome::timeout) atomicAdd(st.step_truncations, 1);
  }
  const unsigned finished = __ballot_sync(kAllLanes, done);
  if (lane == 0) warp_counts[warp] = __popc(finished);
  __syncthreads();
  int32_t rank = __popc(finished & ((1u << lane) - 1u)), count = 0;
  for (int32_t w = 0; w < kStepThreads / kWarpSize; ++w) {
    if (w < warp) rank += warp_counts[w];
    count += warp_counts[w];
  }
  if (done) st.block_resets[int64_t(blockIdx.x) * kStepThreads + rank] = e;
  if (threadIdx.x == 0) st.block_reset_count[blockIdx.x] = count;
  __threadfence();  // this block's lists and counters before its ticket
  __syncthreads();
  if (threadIdx.x == 0) last_block = atomicAdd(st.blocks_finished, 1) == int32_t(gridDim.x) - 1;
  __syncthreads();
  if (!last_block) return;
  __threadfence();
  const int32_t n = gather_resets(st, int32_t(gridDim.x));
  if (threadIdx.x == 0) {
    *st.reset_count = n;
    if (!refused) finish_step(st, pool, B, /*first=*/0, n);
    *st.blocks_finished = 0;
    *st.host_bad_action = *st.bad_action;  // pinned host memory: no copy in the step's chain
    publish_env_state_error(s, st, /*from_observe=*/0);
  }
}

// The start of every episode (construction, reset(seed)): all environments
// reset, in order.
__global__ void list_all_resets_kernel(StepDeviceState st, int32_t B) {
  const int32_t e = int32_t(blockIdx.x) * blockDim.x + threadIdx.x;
  if (e < B) st.reset_list[e] = e;
  if (e == 0) *st.reset_count = B;
}

__global__ void finish_reset_all_kernel(StepDeviceState st, DevicePool pool, int32_t B) {
  finish_step(st, pool, B, /*first=*/1, B);
}

constexpr int32_t kResetThreads = 128;
constexpr int32_t kResetWarps = kResetThreads / kWarpSize;

// The warps of one reset (a reset group): 1, 2 or 4 consecutive warps of a
// block, as many as the device holds for this step's resets (more warps,
// fewer rounds and shorter line-of-sight walks for the slowest reset).
struct ResetGroup {
  int32_t warps;       // W
  int32_t first_warp;  // the group's first warp in the block
  int32_t rank;        // this thread's position in the group, 0 .. 32 W - 1
  int32_t barrier;     // the group's named barrier, 1 to 4 (0 is __syncthreads')

  __device__ int32_t width() const { return warps * kWarpSize; }
  __device__ int32_t first_thread() const { return first_warp * kWarpSize; }
  __device__ int32_t lane() const { return rank % kWarpSize; }
  __device__ int32_t warp() const { return first_warp + rank / kWarpSize; }  // in the block
  // barrier.sync, not bar.sync (.aligned): the lanes may arrive diverged.
  // Literal ids, so the kernel reserves 5 barriers rather than all 16.
  __device__ void sync() const {
    const int32_t threads = warps * kWarpSize;
    switch (barrier) {
      case 1: asm volatile("barrier.sync 1, %0;" ::"r"(threads) : "memory"); break;
      case 2: asm volatile("barrier.sync 2, %0;" ::"r"(threads) : "memory"); break;
      case 3: asm volatile("barrier.sync 3, %0;" ::"r"(threads) : "memory"); break;
      default: asm volatile("barrier.sync 4, %0;" ::"r"(threads) : "memory"); break;
    }
  }
};

// What the groups of a block share: per warp a 32-bit lane mask, per thread
// its try's start and goal and the first of its line-of-sight rows.
struct ResetShared {
  unsigned accepted[kResetWarps];  // lanes whose try passed every check
  unsigned pending[kResetWarps];   // lanes whose try passes if its line of sight is blocked
  unsigned hits[2][kResetWarps];   // lanes found blocked, written by iteration parity
  int32_t warp_rows[kResetWarps];  // rows of the warp's candidates
  int32_t begin[kResetThreads];    // the thread's first row, numbered over its group's candidates
  StartGoal tried[kResetThreads];
};

// The lowest position (warp-major over the group) set in `words`, INT32_MAX if none.
__device__ inline int32_t lowest_position(const unsigned* words, int32_t warps) {
  for (int32_t w = 0; w < warps; ++w) {
    if (words[w]) return w * kWarpSize + __ffs(int(words[w])) - 1;
  }
  return INT32_MAX;
}

// The lowest candidate of the group whose segment start-goal is blocked
// (segment_blocked_grid's answer), INT32_MAX if none is: the rows of all
// candidates' cells (SegmentCells), numbered one after another in position
// order, are walked W * 32 at a time, one per thread, so the wait is about
// total rows / (32 W) row walks rather than the longest line-of-sight walk,
// and the lanes do not diverge over walks of different lengths. The walk
// stops once the lowest candidate not yet cleared (all rows walked, none
// blocked) is known to be blocked. Called by every thread of the group.
__device__ inline int32_t group_first_blocked(const MapView& m, bool candidate, const StartGoal& mine,
                                              const ResetGroup& g, ResetShared& sh) {
  const int32_t lane = g.lane(), warp = g.warp();
  const bool inside = candidate && segment_inside_domain(mine.start, mine.goal);
  const unsigned outside = __ballot_sync(kAllLanes, candidate && !inside);  // leaving D is blocked
  const int32_t rows = inside ? SegmentCells(mine.start, mine.goal, m.grid_cells).rows() : 0;
  int32_t end = warp_inclusive_sum(rows, lane);  // inclusive prefix sum over the warp, then over the group
  if (lane == kWarpSize - 1) sh.warp_rows[warp] = end;
  if (lane == 0) {
    sh.hits[0][warp] = 0;
    sh.hits[1][warp] = outside;  // read by iteration 0
  }
  g.sync();
  int32_t total = 0;
  for (int32_t w = 0; w < g.warps; ++w) {
    const int32_t v = sh.warp_rows[g.first_warp + w];
    if (g.first_warp + w < warp) end += v;
    total += v;
  }
  sh.begin[threadIdx.x] = end - rows;
  g.sync();
  const int32_t* begin = sh.begin + g.first_thread();
  auto owner_of_row = [&](int32_t f) {  // the candidate whose rows hold row f < total: the last position with begin <= f
    int32_t k = 0;
    for (int32_t step = g.width() / 2; step > 0; step >>= 1) {
      if (begin[k + step] <= f) k += step;
    }
    return k;
  };
  int32_t first_blocked = INT32_MAX;
  for (int32_t n = 0, base = 0;; ++n, base += g.width()) {
    // Iteration n reads the hits of iteration n - 1 (all written before the
    // last barrier) and writes the other buffer, so every thread of the
    // group reads the same values and takes the same branch.
    const int32_t b = lowest_position(sh.hits[(n + 1) & 1] + g.first_warp, g.warps);
    first_blocked = b < first_blocked ? b : first_blocked;
    if (base >= total || first_blocked <= owner_of_row(base)) return first_blocked;
    const int32_t f = base + g.rank;
    if (f < total) {
      const int32_t k = owner_of_row(f);
      const StartGoal& sg = sh.tried[g.first_thread() + k];
      const SegmentCells cells(sg.start, sg.goal, m.grid_cells);
      if (segment_meets_row(m, cells, cells.box.i0 + (f - begin[k]))) {
        atomicOr(&sh.hits[n & 1][g.first_warp + k / kWarpSize], 1u << (k % kWarpSize));
      }
    }
    g.sync();
  }
}

// The reset sampler with one group of W warps per reset: the threads run
// 32 W consecutive tries at once (check_try; the tries of all levels in
// the order of their attempt counter), then share the line-of-sight tests
// of the tries that need one and could still come first; the lowest
// position that passed holds the first passing try, so the start and goal
// are those of the sequential sample_start_goal (step_logic.h) bit for bit.
// Tries beyond the winner are wasted work, never a different answer.
// Called by every thread of the group.
__device__ inline StartGoal sample_start_goal_group(const MapView& m, const RngStream& rng, uint32_t episode,
                                                    float t, const StepParams& sp, const ResetGroup& g,
                                                    ResetShared& sh) {
  const SamplerPlan plan = sampler_plan(rng, episode, t, sp.no_sight_probability);
  const int32_t lane = g.lane(), warp = g.warp();
  const int32_t attempts = sampler_attempts(sp);
  for (int32_t round = 0; round < attempts; round += g.width()) {
    const int32_t attempt = round + g.rank;
    StartGoal sg{};
    const TryCheck c = attempt < attempts ? check_try(m, rng, episode, attempt, plan, sp, &sg) : TryCheck::rejected;
    const unsigned accepted = __ballot_sync(kAllLanes, c == TryCheck::accepted);
    const unsigned pending = __ballot_sync(kAllLanes, c == TryCheck::needs_blocked_sight);
    if (lane == 0) {
      sh.accepted[warp] = accepted;
      sh.pending[warp] = pending;
    }
    sh.tried[threadIdx.x] = sg;
    g.sync();
    int32_t winner = lowest_position(sh.accepted + g.first_warp, g.warps);
    // only tries below the first accepted one still need their line of sight
    if (lowest_position(sh.pending + g.first_warp, g.warps) < winner) {
      const int32_t blocked =
          group_first_blocked(m, c == TryCheck::needs_blocked_sight && g.rank < winner, sg, g, sh);
      winner = blocked < winner ? blocked : winner;
    }
    const StartGoal found = winner != INT32_MAX ? sh.tried[g.first_thread() + winner] : StartGoal{};
    g.sync();  // the shared slots are rewritten by the next round
    if (winner != INT32_MAX) return found;
  }
  return {m.fallback_start, m.fallback_goal};
}

// The warps per reset for n resets on a grid of `warps` resident warps:
// the most (up to a block) that still give every reset its own group: a
// reset waiting for a free slot costs more than a narrower group
// (perf/RESULTS.md, "Moved from code comments").
__device__ inline int32_t reset_group_warps(int32_t n, int32_t warps) {
  for (int32_t w = kResetWarps; w > 1; w /= 2) {
    if (int64_t(n) * w <= int64_t(warps)) return w;
  }
  return 1;
}

// One group of warps per finished environment, in reset order, over a grid
// of resident blocks: the reset's latency is a few rounds of tries, not one
// thread's whole rejection loop (the step waits for its slowest reset).
__global__ void __launch_bounds__(kResetThreads) reset_envs_kernel(EnvArrays s, DevicePool pool, StepParams sp,
                                                                   StepDeviceState st, int32_t first) {
  __shared__ ResetShared sh;
  wait_for_previous_kernel();
  let_next_kernel_launch();
  const int32_t n = *st.reset_count;
  ResetGroup g;
  const int32_t fixed = st.reset_group_warps;  // tested against each width, so g.warps is known to be 1, 2 or 4
  g.warps = fixed == 1 || fixed == 2 || fixed == 4 ? fixed : reset_group_warps(n, int32_t(gridDim.x) * kResetWarps);
  const int32_t warp_in_block = int32_t(threadIdx.x) / kWarpSize;
  const int32_t group_in_block = warp_in_block / g.warps, groups_per_block = kResetWarps / g.warps;
  g.first_warp = group_in_block * g.warps;
  g.rank = int32_t(threadIdx.x) - g.first_thread();
  g.barrier = 1 + group_in_block;
  const int32_t groups = int32_t(gridDim.x) * groups_per_block;
  const PoolView pv = pool_view_of(pool, *st.head_before);
  const float mean = st.curriculum->mean;
  for (int32_t r = int32_t(blockIdx.x) * groups_per_block + group_in_block; r < n; r += groups) {
    const int32_t e = st.reset_list[r];
    const uint32_t episode = first ? 0u : s.episode[e] + 1u;
    const RngStream rng = reset_stream(sp, e);
    const ResetChoice c = choose_reset(rng, episode, r, pv, mean, sp);
    const StartGoal sg = sample_start_goal_group(pool.maps[c.slot], rng, episode, c.difficulty, sp, g, sh);
    if (g.rank == 0) {
      start_episode(s, e, episode, c, sg, pv);
      st.slot_used[c.slot] = 1;
    }
  }
}

}  // namespace hexnav
