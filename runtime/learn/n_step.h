#pragma once
// n-step returns (Sutton and Barto, section 7.1; Rainbow's multi-step
// targets) for the replay's sampled rows. A row's target bootstraps from the
// state m transitions on in the same episode instead of the next one:
//   sum_{j < m} discount^j r_{t+j}  +  discount^m (1 - terminated_{t+m-1}) V(x'_{t+m-1})
// with m = n, or fewer where the episode ends first (terminated: no
// bootstrap; truncated: from the final state the step reported) or the
// replay has not written the later transitions yet. The later actions were
// the behaviour policy's and are not corrected for (as Rainbow and R2D2), so
// n trades some bias for value that travels n steps per update: on sparse
// rewards, the goal's value reaches the start in a few sweeps of the
// replay. n = 1 is DESIGN section 5's one-step target; a setting, `n_step`.
#include <torch/torch.h>

#include <cstdint>
#include <vector>

#include "learn/hindsight.h"

namespace hexnav::learn {

// For each sampled row: m in [1, n], the transitions its return spans (the
// row and the m - 1 of its episode written after it).
std::vector<int64_t> n_step_spans(const std::vector<int64_t>& rows, const std::vector<int32_t>& step_in_episode,
                                  const ReplayRing& ring, int64_t n);

// What the replay holds per row, as tensors on one device.
struct ReplayColumns {
  torch::Tensor reward, terminated, x2;  // [R], [R], [R, 2]
};

// The sampled rows' n-step targets' inputs.
struct NStepTargets {
  torch::Tensor reward;      // [N] sum_{j < m} discount^j r_{t+j}
  torch::Tensor terminated;  // [N] of the last transition
  torch::Tensor x2;          // [N, 2] the last transition's x'
  torch::Tensor discount;    // [N] discount^m, the bootstrap's factor
};

// `rows` [N] int64 and `spans` [N] int64 (from n_step_spans) on the replay's
// device; n >= every span; discount the update's gamma.
NStepTargets n_step_targets(const ReplayColumns& replay, const ReplayRing& ring, const torch::Tensor& rows,
                            const torch::Tensor& spans, int64_t n, double discount);

}  // namespace hexnav::learn
