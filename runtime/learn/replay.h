#pragma once
// The training loop's replay (learn/trainer.h): compact transitions on the
// training device, their maps pinned in the env's map store, and the Philox
// indices an update samples.
#include <algorithm>
#include <cstdint>
#include <vector>

#include <torch/serialize/archive.h>
#include <torch/types.h>

#include "env/batch_env.h"
#include "learn/hindsight.h"

namespace hexnav::learn {

// A replay row: map id 4, x 8, g 8, a 8, r 4, x' 8, terminated 4, step in episode 4 bytes.
constexpr int64_t kReplayRowBytes = 48;

// Compact transitions (map id, x, g, a, r, x', terminated) on the training
// device, written a vector step (B rows) at a time into a ring of whole
// steps; the maps the rows name are pinned in the env's map store while the
// rows live. Each row's step within its episode stays on the host, for
// hindsight goals (learn/hindsight.h).
class Replay {
 public:
  // Whole vector steps of B rows: capacity / B of them (at least one).
  Replay(int64_t capacity, int32_t B, torch::Device device);

  int64_t size() const { return std::min(m_written, m_steps) * m_B; }
  int64_t capacity_rows() const { return m_steps * m_B; }
  int64_t bytes() const { return capacity_rows() * kReplayRowBytes; }
  ReplayRing ring() const { return {m_B, m_steps, m_written}; }

  // One vector step's transitions; `ids` is map_id's host copy (for pins),
  // `steps` each environment's step within its episode.
  void add(BatchEnv& env, const torch::Tensor& ids_t, const torch::Tensor& x_t, const torch::Tensor& g_t,
           const torch::Tensor& a_t, const torch::Tensor& r_t, const torch::Tensor& x2_t,
           const torch::Tensor& term_t, const std::vector<int32_t>& ids, const std::vector<int32_t>& steps);

  void save(torch::serialize::OutputArchive& ar) const;

  // Restores the rows and pins their maps again (regenerated where needed).
  void load(torch::serialize::InputArchive& ar, BatchEnv& env);

  torch::Tensor map_id, x, g, a, r, x2, term;
  std::vector<int32_t> step_in_episode;  // host, one a row

 private:
  int64_t m_B, m_steps, m_written = 0;
  std::vector<std::vector<int32_t>> m_ids;  // per step slot: the pinned map ids
};

// Philox indices of update `update` over `size` rows of rank `rank`'s shard
// ([batch] int64 on the host).
torch::Tensor sample_indices(uint64_t seed, int32_t rank, int64_t update, int64_t batch, int64_t size);

}  // namespace hexnav::learn
