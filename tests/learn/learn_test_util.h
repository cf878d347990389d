#pragma once
// The first include of every learner test: LibTorch and the learner's
// headers, then Catch. LibTorch's c10/util/Logging.h defines CHECK (glog's in
// 1.13, c10's own in 2.11), which would silently replace Catch's CHECK with
// an aborting check that Catch never counts; it is undefined here, before
// Catch defines its own. Also: random observation batches of the shapes a
// ModelConfig expects; padding is zero and masks are uint8, as the simulator
// writes them.
#include <torch/torch.h>

#include "learn/attention.h"
#include "learn/checkpoint_files.h"
#include "learn/encoder.h"
#include "learn/hindsight.h"
#include "learn/mlp.h"
#include "learn/cpu_threads.h"
#include "learn/model_config.h"
#include "learn/parameter_report.h"
#include "learn/sac.h"
#include "learn/trainer.h"

#undef CHECK
#include <catch2/catch.hpp>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>

namespace hexnav::learn::test {

// What f() throws as a c10::Error (LibTorch's TORCH_CHECK), without the
// backtrace; "no error" where it returns.
template <class F>
std::string torch_error_message(F&& f) {
  try {
    f();
  } catch (const c10::Error& e) {
    return std::string(e.what_without_backtrace());
  }
  return std::string("no error");
}

// Removes a test's folder and everything in it, or throws naming what it
// could not remove. learn::remove_tree, never std::filesystem::remove_all,
// which crashes under PyTorch 2.11's LibTorch (learn/checkpoint_files.h).
inline void remove_folder(const std::filesystem::path& p) {
  const std::string failed = remove_tree(p.string());
  if (!failed.empty()) throw std::runtime_error(failed);
}

// Seeds LibTorch's default generator and uses one intra-op thread (LibTorch's
// and OpenBLAS's, learn/cpu_threads.h), so every test's numbers repeat.
inline void deterministic_setup(uint64_t seed) {
  set_cpu_threads(1);
  torch::manual_seed(seed);
}

// A batch of N observations of `kind`'s observation kind, about `present` of
// the triangles / cells present (uint8 masks), features standard normal.
inline ObsBatch random_obs(EncoderKind kind, const ModelConfig& c, int64_t N, double present = 0.6) {
  ObsBatch obs;
  auto mask = [&](std::vector<int64_t> shape) {
    return (torch::rand(shape) < present).to(torch::kUInt8);
  };
  const std::string obs_kind = observation_kind_of(kind);
  if (obs_kind == "hex") {
    obs.cell_mask = mask({N, c.M});
    obs.tri_mask = mask({N, c.M, c.K_cell}) * obs.cell_mask.unsqueeze(2);
    obs.E = torch::randn({N, c.M, c.K_cell, c.triangle_features}) * obs.tri_mask.unsqueeze(3);
    obs.centers = torch::randn({N, c.M, 2}) * 3.0 * obs.cell_mask.unsqueeze(2);
  } else if (obs_kind == "tris") {
    obs.mask = mask({N, c.N_max});
    obs.T = torch::randn({N, c.N_max, c.triangle_features}) * obs.mask.unsqueeze(2);
  } else {
    obs.global = torch::rand({N, c.raster_channels, c.G, c.G}) * 2.0 - 1.0;
    obs.local = torch::rand({N, c.raster_channels, c.P, c.P}) * 2.0 - 1.0;
  }
  obs.nav = torch::randn({N, c.nav_features});
  return obs;
}

// The same observation with every mask 0 (and zero padding everywhere);
// RASTER has no masks: its images are zero.
inline ObsBatch empty_obs(EncoderKind kind, const ModelConfig& c, int64_t N) {
  ObsBatch obs = random_obs(kind, c, N);
  for (torch::Tensor* t : {&obs.E, &obs.tri_mask, &obs.centers, &obs.cell_mask, &obs.T, &obs.mask, &obs.global,
                           &obs.local})
    if (t->defined()) t->zero_();
  return obs;
}

inline double max_abs_diff(const torch::Tensor& a, const torch::Tensor& b) {
  return (a - b).abs().max().item<double>();
}

// A copy of t's gradient, zeros where it has none (a tensor the output does
// not read: the grid PMA's key bias on its folded path, an unused input).
inline torch::Tensor grad_or_zeros(const torch::Tensor& t) {
  return t.grad().defined() ? t.grad().clone() : torch::zeros_like(t);
}

// A tiny run on the CPU: small networks, simple maps in the unbounded
// regime, 480 steps of 8 environments, 40 updates, checkpoints every 160
// steps. Tests change what they need.
inline TrainConfig tiny_run(const std::string& out) {
  TrainConfig c = small_train_config(TrainConfig{});
  c.device = "cpu";
  c.envs = 8;
  c.regime = "unbounded";
  c.pool_size = 16;
  c.refresh_steps = 8;
  c.budget = "simple";
  c.t_max = 40;
  c.steps = 480;
  c.discount_steps = 480;
  c.warmup = 160;
  c.replay = 320;
  c.batch = 16;
  c.updates_per_transition = 0.125;
  c.log_every = 80;
  c.checkpoint_every = 160;
  c.num_threads = 1;
  c.progress = false;
  c.out = out;
  return c;
}

// The whole text of a file ("" where it cannot be read).
inline std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// A run's metrics.csv without its timing columns (wall seconds, env-steps/s,
// updates/s): what two runs of the same settings must share bit for bit.
inline std::string metrics_without_timing(const std::string& run) {
  std::stringstream in(read_text(run + "/metrics.csv")), out;
  for (std::string line; std::getline(in, line);) {
    std::stringstream cells(line);
    int column = 0;
    for (std::string cell; std::getline(cells, cell, ','); ++column) {
      if (column < 1 || column > 3) out << cell << ",";
    }
    out << "\n";
  }
  return out.str();
}

// A replay ring (learn/hindsight.h) of B = 3 environments and 10 step
// slots, its steps in episode only; environment e's episodes
// have length 3 + e (steps in episode 0, 1, .., 2 + e, then 0 again).
struct EpisodeRing {
  ReplayRing ring{3, 10, 0};
  std::vector<int32_t> steps = std::vector<int32_t>(30, 0);
  int32_t next[3] = {0, 0, 0};

  void add_steps(int64_t n) {
    for (int64_t k = 0; k < n; ++k, ++ring.written) {
      const int64_t slot = ring.written % ring.steps;
      for (int64_t e = 0; e < ring.B; ++e) {
        steps[size_t(slot * ring.B + e)] = next[e];
        next[e] = (next[e] + 1) % int32_t(3 + e);
      }
    }
  }
  // the logical (unwrapped) vector step of a row's slot
  int64_t logical(int64_t row) const {
    const int64_t slot = row / ring.B, newest = (ring.written - 1) % ring.steps;
    return ring.written - 1 - (newest - slot + ring.steps) % ring.steps;
  }
};

inline std::vector<int64_t> all_rows(const EpisodeRing& r) {
  std::vector<int64_t> rows;
  for (int64_t i = 0; i < std::min(r.ring.written, r.ring.steps) * r.ring.B; ++i) rows.push_back(i);
  return rows;
}

}  // namespace hexnav::learn::test
