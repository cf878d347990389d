#include "learn/n_step.h"

#include <stdexcept>
#include <string>

namespace hexnav::learn {

std::vector<int64_t> n_step_spans(const std::vector<int64_t>& rows, const std::vector<int32_t>& step_in_episode,
                                  const ReplayRing& ring, int64_t n) {
  if (n < 1) throw std::invalid_argument("n_step_spans: n = " + std::to_string(n) + " must be >= 1");
  std::vector<int64_t> spans(rows.size());
  for (size_t i = 0; i < rows.size(); ++i) spans[i] = 1 + later_in_episode(rows[i], step_in_episode, ring, n - 1);
  return spans;
}

NStepTargets n_step_targets(const ReplayColumns& replay, const ReplayRing& ring, const torch::Tensor& rows,
                            const torch::Tensor& spans, int64_t n, double discount) {
  const auto i64 = rows.options().dtype(torch::kInt64);
  const torch::Tensor j = torch::arange(n, i64).unsqueeze(0);                       // [1, n]
  const torch::Tensor within = j < spans.unsqueeze(1);                               // [N, n]
  const torch::Tensor slot = rows.div(ring.B, "floor").unsqueeze(1), env = rows.remainder(ring.B).unsqueeze(1);
  const torch::Tensor offset = torch::minimum(j, spans.unsqueeze(1) - 1);            // [N, n]: the last one past m
  const torch::Tensor at = ((slot + offset).remainder(ring.steps) * ring.B + env);  // [N, n] rows of the replay
  const torch::Tensor last = at.select(1, n - 1).contiguous();                       // [N] the span's last row
  const auto f = replay.reward.options();
  const torch::Tensor powers = torch::pow(discount, torch::arange(n, f)).unsqueeze(0);  // [1, n] discount^j
  const torch::Tensor r = replay.reward.index_select(0, at.reshape({-1})).view_as(at);  // [N, n]
  NStepTargets out;
  out.reward = (r * powers * within.to(f.dtype())).sum(1);
  out.terminated = replay.terminated.index_select(0, last);
  out.x2 = replay.x2.index_select(0, last);
  out.discount = torch::pow(discount, spans.to(f.dtype()));
  return out;
}

}  // namespace hexnav::learn
