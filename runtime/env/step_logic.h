#pragma once
// The step, reset and curriculum rules of DESIGN section 2, written once for
// every backend. Only correctly rounded float operations (+ - * / sqrt,
// comparisons), no transcendental functions, so both backends produce the
// same episodes bit for bit (DESIGN section 7).
#include <cstdint>

#include "core/hd.h"
#include "core/hex.h"
#include "core/predicates.h"
#include "core/rng.h"
#include "core/sampling.h"
#include "maps/map_view.h"

namespace hexnav {

// ---------------------------------------------------------------- scalars

HEXNAV_HD float clampf(float v, float lo, float hi) { return v < lo ? lo : (v > hi ? hi : v); }
HEXNAV_HD float lerpf(float a, float b, float t) { return a + (b - a) * t; }

// b^n by repeated squaring (no powf: DESIGN section 7).
HEXNAV_HD float pow_by_squaring(float b, uint32_t n) {
  float result = 1.0f;
  while (n) {
    if (n & 1u) result *= b;
    b *= b;
    n >>= 1;
  }
  return result;
}

// Constants of the task a step needs, copied by value into kernels.
struct StepParams {
  float alpha = 0.03f;
  float epsilon = 0.03f;
  int32_t t_max = 256;
  float clearance = 0.0075f;      // alpha / 4: reset sampler clearance
  int32_t tries_per_level = 64;
  float fixed_difficulty = -1.0f; // < 0: the curriculum draws t
  float no_sight_probability = 0.5f;  // times t: the chance a reset asks for no line of sight
  bool goal_in_start_component = true;  // the reachability rule (ResetConfig)
  uint64_t seed = 0;
  int32_t rank = 0;               // data-parallel rank: environment e's reset stream is e + rank * 2^24
};

// ------------------------------------------------------------- curriculum

// Batch-aware adaptive curriculum: ema starts at 0.7, mean at 0.
struct Curriculum {
  float ema = 0.7f;
  float mean = 0.0f;
};

// After a step in which n >= 1 episodes finished, k of them successes.
HEXNAV_HD Curriculum curriculum_update(Curriculum c, int32_t n, int32_t k) {
  if (n < 1) return c;
  const float w = 1.0f - pow_by_squaring(0.99f, uint32_t(n));
  c.ema = c.ema + w * (float(k) / float(n) - c.ema);
  c.mean = clampf(c.mean + 0.05f * w * (c.ema - 0.7f), 0.0f, 1.0f);
  return c;
}

// A reset's difficulty: t = clip(mean + 0.1 z, 0, 1), z a unit-variance
// Irwin-Hall draw; with probability 0.05 each, t = 0 or t = 1.
HEXNAV_HD float draw_difficulty(const RngStream& rng, uint32_t episode, float curriculum_mean,
                                float fixed_difficulty) {
  if (fixed_difficulty >= 0.0f) return fixed_difficulty;
  const RngWords w = rng.draw(RngPurpose::reset_difficulty, episode, 0);
  const RngWords coin = rng.draw(RngPurpose::reset_difficulty, episode, 1);
  const float u = uniform01(coin.w[0]);
  if (u < 0.05f) return 0.0f;
  if (u < 0.10f) return 1.0f;
  const float z = (((uniform01(w.w[0]) + uniform01(w.w[1])) + uniform01(w.w[2])) + uniform01(w.w[3]) - 2.0f) *
                  kSqrt3;
  return clampf(curriculum_mean + 0.1f * z, 0.0f, 1.0f);
}

// ----------------------------------------------------------- map choice

// The map slot of a reset. `reset_rank` is this reset's index among the
// resets of the step, counting in environment order. Unbounded regime: the
// next map of the pool no episode has used yet, while any is left
// (`unused_slots[unused_head + reset_rank]`); otherwise, and always in the
// bounded regime (unused_count = 0), a uniform draw over the pool.
HEXNAV_HD int32_t choose_map_slot(const RngStream& rng, uint32_t episode, int32_t reset_rank,
                                  const int32_t* unused_slots, int32_t unused_head,
                                  int32_t unused_count, int32_t pool_size) {
  if (unused_head + reset_rank < unused_count) return unused_slots[unused_head + reset_rank];
  const RngWords w = rng.draw(RngPurpose::reset_map, episode, 0);
  return int32_t(uniform_below(w.w[0], uint32_t(pool_size)));
}

// ---------------------------------------------------------- start and goal

// A try's start and goal, from one draw each: the start uniform over the
// free space, the goal uniform over the start's connected component (so
// every task has a path). With one component (most maps), or with the
// reachability rule off (`same_component` false), both come from the whole
// free space and their area-table searches run together.
HEXNAV_HD void sample_two_free_points(const MapView& m, const RngWords& w0, const RngWords& w1, Vec2* p0, Vec2* p1,
                                      bool same_component = true) {
  const float u[2] = {uniform01(w0.w[0]), uniform01(w1.w[0])};
  int32_t t[2];
  if (m.num_components == 1 || !same_component) {
    pick_by_guided_cdf_n<2>(m.free_area_cdf, m.free_area_guide, m.free_guide_bits, u, t);
  } else {
    pick_by_guided_cdf_n<1>(m.free_area_cdf, m.free_area_guide, m.free_guide_bits, u, t);
    const int32_t c = m.free_component[t[0]];
    const int32_t first = m.component_first[c];
    t[1] = first + pick_by_cdf(m.component_cdf + first, m.component_first[c + 1] - first, u[1]);
  }
  const Triangle& f0 = m.free_triangles[t[0]];
  const Triangle& f1 = m.free_triangles[t[1]];
  *p0 = point_in_triangle_at(f0.a, f0.b, f0.c, uniform01(w0.w[1]), uniform01(w0.w[2]));
  *p1 = point_in_triangle_at(f1.a, f1.b, f1.c, uniform01(w1.w[1]), uniform01(w1.w[2]));
}

HEXNAV_HD float distance_to_border(Vec2 p) {
  const float a = p.x < 1.0f - p.x ? p.x : 1.0f - p.x;
  const float b = p.y < 1.0f - p.y ? p.y : 1.0f - p.y;
  return a < b ? a : b;
}

struct StartGoal {
  Vec2 start, goal;
};

// What a reset's sampler knows before its first try: the distance band of
// difficulty t and the two constraint coins.
struct SamplerPlan {
  float d_lo, d_hi;
  bool want_no_sight, want_periphery;
};

HEXNAV_HD SamplerPlan sampler_plan(const RngStream& rng, uint32_t episode, float t, float no_sight_probability) {
  const RngWords coins = rng.draw(RngPurpose::reset_constraint, episode, 0);
  return {lerpf(0.05f, 0.35f, t), lerpf(0.20f, 1.20f, t), uniform01(coins.w[0]) < no_sight_probability * t,
          uniform01(coins.w[1]) < 0.25f * t};
}

constexpr int32_t kSamplerLevels = 5;

// Tries of the whole sampler, over all its levels.
HEXNAV_HD int32_t sampler_attempts(const StepParams& sp) { return kSamplerLevels * sp.tries_per_level; }

// What the checks of a try other than line of sight decided.
enum class TryCheck : int32_t {
  rejected,
  accepted,
  needs_blocked_sight,  // passes if the segment start-goal is blocked
};

// Try `attempt` of the reset sampler (the counter that keys its draws; its
// level is attempt / tries_per_level): draws its start and goal into *out
// and checks the constraints of the level, all but line of sight, the last
// and dearest, which it leaves to the caller. A pure function of its
// arguments, so tries can run in any order or in parallel; the sampler's
// answer is the first try that passes.
HEXNAV_HD TryCheck check_try(const MapView& m, const RngStream& rng, uint32_t episode, int32_t attempt,
                             const SamplerPlan& plan, const StepParams& sp, StartGoal* out) {
  const int32_t level = attempt / sp.tries_per_level;
  const bool no_sight = plan.want_no_sight && level < 1;
  const bool periphery = plan.want_periphery && level < 2;
  const bool upper = level < 3, lower = level < 4;
  Vec2 s, g;
  sample_two_free_points(m, rng.draw(RngPurpose::reset_start, episode, uint32_t(attempt)),
                         rng.draw(RngPurpose::reset_goal, episode, uint32_t(attempt)), &s, &g,
                         sp.goal_in_start_component);
  *out = {s, g};
  if (s == g) return TryCheck::rejected;
  if (periphery && !(distance_to_border(s) <= 0.15f)) return TryCheck::rejected;
  const float dx = g.x - s.x, dy = g.y - s.y;
  const float d = sqrtf(dx * dx + dy * dy);
  if (upper && !(d <= plan.d_hi)) return TryCheck::rejected;
  if (lower && !(d >= plan.d_lo)) return TryCheck::rejected;
#if defined(__CUDA_ARCH__)
  // the same answer (map_view.h): on the GPU the two walks' loads overlap,
  // on the CPU the goal's walk is skipped where the start fails
  const bool clear = both_have_clearance(m, s, g, sp.clearance);
#else
  const bool clear = has_clearance(m, s, sp.clearance) && has_clearance(m, g, sp.clearance);
#endif
  if (!clear) return TryCheck::rejected;
  return no_sight ? TryCheck::needs_blocked_sight : TryCheck::accepted;
}

// The whole try: check_try, then line of sight by `blocked(p, q)`, the
// backend's segment query.
template <class Blocked>
HEXNAV_HD bool try_start_goal(const MapView& m, const RngStream& rng, uint32_t episode, int32_t attempt,
                              const SamplerPlan& plan, const StepParams& sp, const Blocked& blocked,
                              StartGoal* out) {
  const TryCheck c = check_try(m, rng, episode, attempt, plan, sp, out);
  return c == TryCheck::accepted || (c == TryCheck::needs_blocked_sight && blocked(out->start, out->goal));
}

// The reset sampler by difficulty t (DESIGN section 2). Rejection sampling,
// `tries_per_level` tries per level; level 0 keeps every constraint, then
// line of sight, periphery, the band's upper and then lower bound are
// dropped in turn. Clearance is never dropped, nor start != goal (the ego
// frame needs |g - x| > 0). When every level runs out, the map's fallback
// pair is used. `blocked(p, q)` is the backend's segment query. This is the
// sequential form; the CUDA backend runs the same tries 32 W at a time, one
// per thread of a group of W warps, shares their line-of-sight tests over
// the group (kernels/env_step_kernel.cuh) and takes the first that passes. `tries`,
// where given, receives the number of tries made (all of them when the
// fallback pair is used).
template <class Blocked>
HEXNAV_HD StartGoal sample_start_goal(const MapView& m, const RngStream& rng, uint32_t episode, float t,
                                      const StepParams& sp, const Blocked& blocked, int32_t* tries = nullptr) {
  const SamplerPlan plan = sampler_plan(rng, episode, t, sp.no_sight_probability);
  const int32_t attempts = sampler_attempts(sp);
  for (int32_t attempt = 0; attempt < attempts; ++attempt) {
    StartGoal sg;
    if (try_start_goal(m, rng, episode, attempt, plan, sp, blocked, &sg)) {
      if (tries) *tries = attempt + 1;
      return sg;
    }
  }
  if (tries) *tries = attempts;
  return {m.fallback_start, m.fallback_goal};
}

// ------------------------------------------------------------------ step

// What a step did to an episode, written per environment and step as data
// (the "outcome" buffer): the curriculum, the statistics and the front ends
// read it, never the reward.
enum class Outcome : uint8_t {
  running = 0,    // the episode goes on
  success = 1,    // accepted move into the goal disc: terminated, reward 1
  collision = 2,  // refused move: terminated, reward 0
  timeout = 3,    // t_max steps without termination: truncated
};

// DESIGN section 2's sparse reward, from the outcome.
HEXNAV_HD float reward_of(Outcome o) { return o == Outcome::success ? 1.0f : 0.0f; }
HEXNAV_HD bool is_terminated(Outcome o) { return o == Outcome::success || o == Outcome::collision; }
HEXNAV_HD bool is_finished(Outcome o) { return o != Outcome::running; }

struct StepOutcome {
  Vec2 position;    // after the move (unchanged when blocked)
  Outcome outcome;
};

// Where an action would take an agent at x with goal g, before the
// collision test: the ego-frame action clipped to [-1, 1]^2, rotated into
// the world and scaled by alpha (step length per unit action).
HEXNAV_HD Vec2 proposed_move(Vec2 x, Vec2 g, Vec2 action, float alpha) {
  const EgoFrame f = ego_frame_of(x, g);
  const Vec2 a{clampf(action.x, -1.0f, 1.0f), clampf(action.y, -1.0f, 1.0f)};
  const Vec2 aw = rotate_from_ego(f, a);
  return {x.x + alpha * aw.x, x.y + alpha * aw.y};
}

// One environment's step. `action` is in the ego frame, already checked to
// be finite; it is clipped to [-1, 1]^2 here. `step_count` is the count
// after this step.
template <class Blocked>
HEXNAV_HD StepOutcome step_one(Vec2 x, Vec2 g, Vec2 action, int32_t step_count, const StepParams& sp,
                               const Blocked& blocked) {
  const Vec2 proposal = proposed_move(x, g, action, sp.alpha);
  const bool collided = blocked(x, proposal);
  bool success = false;
  if (!collided) {
    const float dx = proposal.x - g.x, dy = proposal.y - g.y;
    success = sqrtf(dx * dx + dy * dy) < sp.epsilon;
  }
  // terminated wins over truncation
  const Outcome o = collided  ? Outcome::collision
                    : success ? Outcome::success
                    : step_count >= sp.t_max ? Outcome::timeout
                                             : Outcome::running;
  return {collided ? x : proposal, o};
}

// ------------------------------------------------------------ bookkeeping

// One step's finished episodes, by outcome (integer counts: exact in any order).
struct StepTally {
  int32_t finished = 0, successes = 0, collisions = 0, timeouts = 0;
};

HEXNAV_HD void count_outcome(StepTally& t, Outcome o) {
  t.finished += is_finished(o);
  t.successes += o == Outcome::success;
  t.collisions += o == Outcome::collision;
  t.timeouts += o == Outcome::timeout;
}

// Counters since reset, in this order: env-steps, resets, collisions,
// successes, truncations, fresh resets.
constexpr int32_t kStepTotals = 6;

// The bookkeeping after a step of B environments, for every backend: the
// curriculum update from the step's tally (DESIGN section 2: episodes
// finish, the curriculum updates, then the resets draw t) and the counters,
// `fresh` of whose resets took unused pool maps.
HEXNAV_HD Curriculum finish_step_bookkeeping(Curriculum c, const StepTally& t, int32_t fresh, int32_t B,
                                             int64_t* totals) {
  totals[0] += B;
  totals[1] += t.finished;
  totals[2] += t.collisions;
  totals[3] += t.successes;
  totals[4] += t.timeouts;
  totals[5] += fresh;
  return curriculum_update(c, t.finished, t.successes);
}

}  // namespace hexnav
