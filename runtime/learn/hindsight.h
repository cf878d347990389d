#pragma once
// Hindsight goals (HER's "future" strategy, Andrychowicz et al. 2017) for
// the replay's sampled rows: a share of them is relabelled with a position
// the agent reached later in the same episode, so a failed episode still
// teaches how to reach the places it passed. Off in the paper's
// configuration (DESIGN section 5 has no relabelling); a setting,
// `hindsight_fraction`.
//
// The replay is a ring of whole vector steps: row = slot * B + env, the
// same environment's next transition B rows on. Each row records its step
// within the episode (0 for an episode's first transition), so the rows of
// one episode are the run of the same environment's rows whose steps count
// up by one; a terminated or truncated transition ends its episode, so a
// relabelled row never bootstraps across an episode's end.
#include <torch/torch.h>

#include <cstdint>
#include <vector>

namespace hexnav::learn {

// The replay ring: B rows a step, `steps` step slots, `written` vector
// steps added so far (the newest in slot (written - 1) % steps).
struct ReplayRing {
  int64_t B = 1, steps = 1, written = 0;
};

// How many of `row`'s episode's transitions the ring holds after it, at
// most `at_most`: the same environment's rows whose steps in episode count
// on by one from the row's (written rows only). Throws std::invalid_argument
// for a row that is not written or a step list of the wrong length.
int64_t later_in_episode(int64_t row, const std::vector<int32_t>& step_in_episode, const ReplayRing& ring,
                         int64_t at_most);

// For each sampled row: with probability `fraction` the row k >= 0 steps
// later in the same episode (k uniform over the row itself and its
// episode's transitions written after it), whose x' becomes the row's goal;
// -1 where the row keeps its own goal. `step_in_episode` holds one entry
// per row of the ring. The draws are Philox keyed by (seed, rank) with the
// update number as counter, so a resumed run draws the same.
std::vector<int64_t> hindsight_rows(const std::vector<int64_t>& rows, const std::vector<int32_t>& step_in_episode,
                                    const ReplayRing& ring, double fraction, uint64_t seed, int32_t rank,
                                    int64_t update);

// Sampled transitions, one row each: x, goal, ego-frame action, reward,
// terminated (float 0/1) and x'.
struct Transitions {
  torch::Tensor x, goal, action, reward, terminated, x2;  // [N, 2], [N, 2], [N, 2], [N], [N], [N, 2]
};

// The rows where `chosen` (bool [N]) with `new_goal` [N, 2] as their goal:
// reward and termination become the task's success test for it
// (|x' - goal| < epsilon, terminated on success only), and the action is
// turned into its ego frame (the same world move, a' = R'^T R a). A row
// keeps what it had where the new goal lies within epsilon of x (no task
// starts there; a collision's own x' is x) or where the turned action
// leaves [-1, 1]^2 (no action of the policy makes that move).
Transitions relabel_goals_to(const Transitions& t, const torch::Tensor& new_goal, const torch::Tensor& chosen,
                             float epsilon);

}  // namespace hexnav::learn
