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
// No LibTorch here: the trainer gathers the chosen rows' x' on its device.
#include <cstdint>
#include <vector>

namespace hexnav::learn {

// The replay ring: B rows a step, `steps` step slots, `written` vector
// steps added so far (the newest in slot (written - 1) % steps).
struct ReplayRing {
  int64_t B = 1, steps = 1, written = 0;
};

// For each sampled row: with probability `fraction` the row k >= 0 steps
// later in the same episode (k uniform over the row itself and its
// episode's transitions written after it), whose x' becomes the row's goal;
// -1 where the row keeps its own goal. `step_in_episode` holds one entry
// per row of the ring. The draws are Philox keyed by (seed, rank) with the
// update number as counter, so a resumed run draws the same.
std::vector<int64_t> hindsight_rows(const std::vector<int64_t>& rows, const std::vector<int32_t>& step_in_episode,
                                    const ReplayRing& ring, double fraction, uint64_t seed, int32_t rank,
                                    int64_t update);

}  // namespace hexnav::learn
