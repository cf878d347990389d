#pragma once
// Evaluation episodes (DESIGN section 8): B environments on a split's maps,
// curriculum off (one fixed difficulty), each running exactly one seeded
// episode under a policy; what each episode did is recorded (outcome,
// length, executed path length) and scored against the oracle. Plain C++:
// the learned policy (runtime/learn/learned_policy.h) implements Policy with
// LibTorch, the reference policies here need none.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/vec2.h"
#include "env/batch_env.h"
#include "eval/oracle.h"
#include "maps/map.h"

namespace hexnav::eval {

// A policy the protocol runs.
class Policy {
 public:
  virtual ~Policy() = default;
  // Sets the observation the policy reads (kind and sizes) in the
  // evaluation environment's configuration; the reference policies read
  // none (ObsKind::none: the environment builds no observation).
  virtual void configure(EnvConfig& config) const { config.obs = ObsKind::none; }
  // Steps `env` once with the policy's actions for its current state and
  // observation; `step` counts the steps of this evaluation from 0, which is
  // every unfinished episode's step count before the move.
  virtual void step(BatchEnv& env, int32_t step) = 0;
};

// The straight-to-goal reference: the constant ego-frame action (1, 0).
std::unique_ptr<Policy> make_straight_policy();
// The random reference: uniform actions in [-1, 1)^2 from Philox keyed by
// (seed, environment), the step as counter (env/random_policy.h), the same
// numbers on every backend.
std::unique_ptr<Policy> make_random_policy(uint64_t seed);

// Settings of one batch of evaluation episodes.
struct EpisodeSettings {
  int32_t episodes = 256;             // B: one episode per environment
  uint64_t seed = 0;                  // the environments' episode seed (tasks and map draws)
  float difficulty = 0;               // fixed difficulty in [0, 1] (curriculum off)
  Backend backend = Backend::cpu;
  int32_t threads = 0;                // CPU backend threads (0 = all cores)
  TaskConfig task;                    // alpha, epsilon, t_max (the run's)
  float no_sight_probability = 0.5f;  // the run's reset setting
  bool goal_in_start_component = true;  // the reachability rule (ResetConfig)
  int32_t record_paths = 0;           // keep the executed path of the first this many episodes
};

// One episode.
struct Episode {
  int32_t map = 0;          // index into the maps given to run_episodes (the env's map id)
  Vec2 start, goal;         // the task the reset sampler drew
  Outcome outcome = Outcome::running;  // success, collision or timeout
  int32_t length = 0;       // steps taken
  double path_length = 0;   // sum of the accepted moves' lengths (world units)
  std::vector<Vec2> path;   // start, then every position (recorded episodes only)
};

// Runs one episode in each of settings.episodes environments on `maps`
// (the environment's explicit maps: each reset draws one uniformly, keyed
// by the seed and the environment), until every one of them has finished
// (at most t_max steps; later auto-reset episodes are not counted). The
// same settings give the same tasks for every policy (resets do not depend
// on actions before an episode's end), and on either backend the same
// episodes for the same actions.
std::vector<Episode> run_episodes(const std::vector<std::shared_ptr<const Map>>& maps, const EpisodeSettings& settings,
                                  Policy& policy);

// The oracle's length from each episode's start to its goal's disc
// (radius epsilon); NaN where there is no path. `planners` holds one planner
// per map (built on first use, from any thread).
std::vector<double> oracle_lengths(const std::vector<std::shared_ptr<const Map>>& maps,
                                   const std::vector<Episode>& episodes, float epsilon, const OracleCache& planners,
                                   int32_t threads = 0);

// Path efficiency of a successful episode: oracle length over executed
// length. The oracle is the infimum, so the exact ratio is at most 1; the
// executed path joins float32 positions, whose rounding can put the ratio
// above 1 by about 1e-7 relative: values within kEfficiencyRounding of 1
// are reported as 1, and a larger excess is an error (a broken invariant).
constexpr double kEfficiencyRounding = 1e-5;
double path_efficiency(double oracle_length, double path_length);

}  // namespace hexnav::eval
