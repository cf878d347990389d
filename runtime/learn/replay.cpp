#include "learn/replay.h"

#include <algorithm>

#include <torch/torch.h>

#include "core/rng.h"

namespace hexnav::learn {

namespace {

// Replay indices: Philox keyed by (seed, rank), the update number as counter.
constexpr uint32_t kReplayPurpose = uint32_t(RngPurpose::user) + 1;

}  // namespace

Replay::Replay(int64_t capacity, int32_t B, torch::Device device)
    : m_B(B), m_steps(std::max<int64_t>(1, capacity / B)) {
  const int64_t rows = m_steps * B;
  auto f = torch::TensorOptions().dtype(torch::kFloat32).device(device);
  map_id = torch::zeros({rows}, f.dtype(torch::kInt32));
  x = torch::zeros({rows, 2}, f);
  g = torch::zeros({rows, 2}, f);
  a = torch::zeros({rows, 2}, f);
  r = torch::zeros({rows}, f);
  x2 = torch::zeros({rows, 2}, f);
  term = torch::zeros({rows}, f);
  step_in_episode.assign(size_t(rows), 0);
}

void Replay::add(BatchEnv& env, const torch::Tensor& ids_t, const torch::Tensor& x_t, const torch::Tensor& g_t,
                 const torch::Tensor& a_t, const torch::Tensor& r_t, const torch::Tensor& x2_t,
                 const torch::Tensor& term_t, const std::vector<int32_t>& ids, const std::vector<int32_t>& steps) {
  const int64_t slot = m_written % m_steps;
  if (m_written >= m_steps) {
    const std::vector<int32_t>& old = m_ids[size_t(slot)];
    env.map_store().unpin(old.data(), int64_t(old.size()));
  }
  env.map_store().pin(ids.data(), int64_t(ids.size()));
  if (m_ids.size() < size_t(m_steps)) m_ids.resize(size_t(m_steps));
  m_ids[size_t(slot)] = ids;
  const int64_t row = slot * m_B;
  map_id.narrow(0, row, m_B).copy_(ids_t);
  x.narrow(0, row, m_B).copy_(x_t);
  g.narrow(0, row, m_B).copy_(g_t);
  a.narrow(0, row, m_B).copy_(a_t);
  r.narrow(0, row, m_B).copy_(r_t);
  x2.narrow(0, row, m_B).copy_(x2_t);
  term.narrow(0, row, m_B).copy_(term_t);
  std::copy(steps.begin(), steps.end(), step_in_episode.begin() + row);
  ++m_written;
}

void Replay::save(torch::serialize::OutputArchive& ar) const {
  ar.write("map_id", map_id);
  ar.write("x", x);
  ar.write("g", g);
  ar.write("a", a);
  ar.write("r", r);
  ar.write("x2", x2);
  ar.write("term", term);
  ar.write("step_in_episode", torch::tensor(step_in_episode, torch::kInt32));
  ar.write("written", torch::tensor(m_written, torch::kInt64));
}

void Replay::load(torch::serialize::InputArchive& ar, BatchEnv& env) {
  for (auto [name, t] : {std::pair<const char*, torch::Tensor*>{"map_id", &map_id}, {"x", &x}, {"g", &g},
                         {"a", &a}, {"r", &r}, {"x2", &x2}, {"term", &term}}) {
    torch::Tensor v;
    ar.read(name, v);
    TORCH_CHECK(v.sizes() == t->sizes(), "replay ", name, ": saved shape ", v.sizes(), ", expected ", t->sizes());
    t->copy_(v);
  }
  torch::Tensor steps;
  ar.read("step_in_episode", steps);
  TORCH_CHECK(steps.numel() == int64_t(step_in_episode.size()), "replay step_in_episode: saved ", steps.numel(),
              " rows, expected ", step_in_episode.size());
  steps = steps.to(torch::kCPU, torch::kInt32).contiguous();  // the archive was read onto the device
  std::copy(steps.data_ptr<int32_t>(), steps.data_ptr<int32_t>() + steps.numel(), step_in_episode.begin());
  torch::Tensor w;
  ar.read("written", w);
  m_written = w.item<int64_t>();
  const torch::Tensor host_ids = map_id.to(torch::kCPU).contiguous();
  m_ids.assign(size_t(m_steps), {});
  for (int64_t s = 0; s < std::min(m_written, m_steps); ++s) {
    const int32_t* p = host_ids.data_ptr<int32_t>() + s * m_B;
    m_ids[size_t(s)].assign(p, p + m_B);
    env.pin_maps_regenerating(p, m_B);
  }
}

torch::Tensor sample_indices(uint64_t seed, int32_t rank, int64_t update, int64_t batch, int64_t size) {
  torch::Tensor idx = torch::empty({batch}, torch::kInt64);
  int64_t* p = idx.data_ptr<int64_t>();
  const RngStream rng{seed, uint32_t(rank)};
  for (int64_t i = 0; i < batch; i += 4) {
    const RngWords w = rng.draw(RngPurpose(kReplayPurpose), uint32_t(update), uint32_t(i / 4));
    for (int64_t k = 0; k < 4 && i + k < batch; ++k) p[i + k] = int64_t(uniform_below(w.w[k], uint32_t(size)));
  }
  return idx;
}

}  // namespace hexnav::learn
