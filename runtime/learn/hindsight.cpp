#include "learn/hindsight.h"

#include <algorithm>
#include <stdexcept>
#include <string>

#include "core/rng.h"

namespace hexnav::learn {

namespace {
// after the replay's own index draws (trainer.cpp: RngPurpose::user + 1)
constexpr uint32_t kHindsightPurpose = uint32_t(RngPurpose::user) + 2;
}  // namespace

int64_t later_in_episode(int64_t row, const std::vector<int32_t>& step_in_episode, const ReplayRing& ring,
                         int64_t at_most) {
  const int64_t capacity = ring.B * ring.steps;
  if (int64_t(step_in_episode.size()) != capacity) {
    throw std::invalid_argument("replay episodes: " + std::to_string(step_in_episode.size()) +
                                " steps in episode for a ring of " + std::to_string(capacity) + " rows");
  }
  const int64_t filled = std::min(ring.written, ring.steps);  // step slots holding rows
  if (row < 0 || row >= filled * ring.B) {
    throw std::invalid_argument("replay episodes: row " + std::to_string(row) + " is not a written row of the replay (" +
                                std::to_string(filled * ring.B) + " written)");
  }
  const int64_t newest = (ring.written - 1) % ring.steps;
  const int64_t slot = row / ring.B, env = row % ring.B;
  const int64_t age = (newest - slot + ring.steps) % ring.steps;  // steps written after this row's
  int64_t later = 0;
  while (later < std::min(age, at_most)) {
    const int64_t next = ((slot + later + 1) % ring.steps) * ring.B + env;
    if (step_in_episode[size_t(next)] != step_in_episode[size_t(row)] + later + 1) break;
    ++later;
  }
  return later;
}

std::vector<int64_t> hindsight_rows(const std::vector<int64_t>& rows, const std::vector<int32_t>& step_in_episode,
                                    const ReplayRing& ring, double fraction, uint64_t seed, int32_t rank,
                                    int64_t update) {
  const RngStream rng{seed, uint32_t(rank)};
  std::vector<int64_t> out(rows.size(), -1);
  for (size_t i = 0; i < rows.size(); ++i) {
    const int64_t row = rows[i];
    const int64_t later = later_in_episode(row, step_in_episode, ring, ring.steps);  // checks the row too
    // two words per row: the coin and the offset
    const RngWords w = rng.draw(RngPurpose(kHindsightPurpose), uint32_t(update), uint32_t(i / 2));
    const uint32_t coin = w.w[2 * (i % 2)], offset_word = w.w[2 * (i % 2) + 1];
    if (!(double(uniform01(coin)) < fraction)) continue;
    const int64_t k = int64_t(uniform_below(offset_word, uint32_t(later + 1)));
    out[i] = ((row / ring.B + k) % ring.steps) * ring.B + row % ring.B;
  }
  return out;
}

Transitions relabel_goals_to(const Transitions& t, const torch::Tensor& new_goal, const torch::Tensor& chosen,
                             float epsilon) {
  auto squared_distance = [](const torch::Tensor& a, const torch::Tensor& b) { return (a - b).pow(2).sum(1); };
  // the ego x-axes of the old and the new goal; the world move is R a
  auto axis = [](const torch::Tensor& d) { return d / d.norm(2, 1, true).clamp_min(1e-30); };
  const torch::Tensor u = axis(t.goal - t.x), v = axis(new_goal - t.x);  // [N, 2]
  const torch::Tensor a0 = t.action.select(1, 0), a1 = t.action.select(1, 1);
  const torch::Tensor wx = a0 * u.select(1, 0) - a1 * u.select(1, 1);
  const torch::Tensor wy = a0 * u.select(1, 1) + a1 * u.select(1, 0);
  const torch::Tensor turned =
      torch::stack({wx * v.select(1, 0) + wy * v.select(1, 1), wy * v.select(1, 0) - wx * v.select(1, 1)}, 1);
  const torch::Tensor use = chosen & (squared_distance(new_goal, t.x) >= epsilon * epsilon) & (turned.abs() <= 1).all(1);
  const torch::Tensor reached = (squared_distance(t.x2, new_goal) < epsilon * epsilon).to(t.reward.scalar_type());
  Transitions out = t;
  out.goal = torch::where(use.unsqueeze(1), new_goal, t.goal).contiguous();
  out.action = torch::where(use.unsqueeze(1), turned, t.action).contiguous();
  out.reward = torch::where(use, reached, t.reward);
  out.terminated = torch::where(use, reached.to(t.terminated.scalar_type()), t.terminated);
  return out;
}

}  // namespace hexnav::learn
