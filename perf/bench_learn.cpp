// The learner's compute profile (issue 18; the paper's Fig. 8 and Fig. 10):
// per encoder, the deployment latency (observation construction + forward
// at batch 1 and at batch B), one SAC update at each batch size (eager, and
// replayed as a CUDA graph where LibTorch has CUDA), the parameters, and the
// training throughput those figures imply at a replay ratio; then the
// forward time of the triangle encoders against the number of triangles.
// Inputs are real observations of the simulator (forest and ruins).
//   hexnav_bench_learn [--device cuda|cpu] [--size paper|small] [--json FILE]
#include <torch/cuda.h>
#include <torch/torch.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "env/batch_env.h"
#include "learn/parameter_report.h"
#include "learn/sac.h"
#include "learn/trainer.h"
#include "tensors/torch_tensors.h"

#if defined(HEXNAV_LEARN_CUDA_GRAPHS)
#include <ATen/cuda/CUDAGraph.h>
#include <c10/cuda/CUDAGuard.h>
#include <c10/cuda/CUDAStream.h>
#endif

using namespace hexnav;
using namespace hexnav::learn;

namespace {

double now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

void sync(torch::Device d) {
  if (d.is_cuda()) torch::cuda::synchronize();
}

// Median seconds per call of `f` over at least `min_calls` calls and `seconds`.
double seconds_per_call(torch::Device d, const std::function<void()>& f, double seconds, int min_calls = 5) {
  for (int i = 0; i < 3; ++i) f();  // warm-up: allocator, cuBLAS handles, kernels loaded
  sync(d);
  std::vector<double> t;
  const double until = now() + seconds;
  while (int(t.size()) < min_calls || now() < until) {
    const double t0 = now();
    f();
    sync(d);
    t.push_back(now() - t0);
    if (t.size() >= 10000) break;
  }
  std::nth_element(t.begin(), t.begin() + t.size() / 2, t.end());
  return t[t.size() / 2];
}

TrainConfig run_of(EncoderKind kind, ModelSize size, const std::string& device, int32_t envs) {
  TrainConfig c = size == ModelSize::small ? small_train_config(TrainConfig{}) : TrainConfig{};
  c.encoder = kind;
  c.device = device;
  c.envs = envs;
  c.pool_size = 64;
  c.fixed_difficulty = 0.5f;
  return c;
}

// `rows` observations of a fresh env (B = rows) as one batch, copied.
ObsBatch env_observations(const TrainConfig& c) {
  std::unique_ptr<BatchEnv> env = make_batch_env(env_config_of(c));
  auto tensors = as_tensors(*env);
  ObsBatch obs = obs_batch_from(tensors);
  auto copy = [](const torch::Tensor& t) { return t.defined() ? t.clone() : t; };
  return ObsBatch{copy(obs.E), copy(obs.tri_mask), copy(obs.centers), copy(obs.cell_mask), copy(obs.T),
                  copy(obs.mask),  copy(obs.global), copy(obs.local),   copy(obs.nav)};
}

Batch batch_of(const TrainConfig& c, torch::Device d) {
  Batch b;
  b.obs = env_observations(c);
  TrainConfig next = c;
  next.seed = c.seed + 1;
  b.next_obs = env_observations(next);
  const int64_t N = c.envs;
  b.action = (torch::rand({N, 2}) * 2 - 1).to(d);
  b.reward = (torch::rand({N}) < 0.1).to(torch::kFloat32).to(d);
  b.terminated = (torch::rand({N}) < 0.1).to(torch::kFloat32).to(d);
  b.discount = torch::tensor(0.98).to(d);
  return b;
}

// One update replayed as a CUDA graph; 0 where LibTorch has no CUDA graphs.
double graph_update_seconds(SacAgent& agent, Batch& batch, torch::Device d, double seconds) {
#if defined(HEXNAV_LEARN_CUDA_GRAPHS)
  if (!d.is_cuda()) return 0;
  c10::cuda::CUDAStream stream = c10::cuda::getStreamFromPool();
  c10::cuda::CUDAStreamGuard guard(stream);
  for (int i = 0; i < 3; ++i) agent.update(batch);
  at::cuda::CUDAGraph graph;
  graph.capture_begin();
  agent.update(batch);
  graph.capture_end();
  return seconds_per_call(d, [&] { graph.replay(); }, seconds);
#else
  (void)agent, (void)batch, (void)d, (void)seconds;
  return 0;
#endif
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"The learner's compute profile: deployment latency, update time, throughput"};
  std::string device = torch::cuda::is_available() ? "cuda" : "cpu", size_name = "paper", json_path;
  std::string encoders = "hex-pma,hex-attn,transformer,impala,impoola";
  std::vector<int64_t> batches = {64, 4096};
  int32_t deploy_envs = 1024;
  double seconds = 1.0;
  std::vector<double> replay_ratios = {64, 1};
  app.add_option("--device", device, "cuda or cpu")->check(CLI::IsMember({"cuda", "cpu"}));
  app.add_option("--size", size_name, "paper or small")->check(CLI::IsMember({"paper", "small"}));
  app.add_option("--encoders", encoders, "comma-separated encoders");
  app.add_option("--batches", batches, "update batch sizes")->delimiter(',');
  app.add_option("--deploy-envs", deploy_envs, "B of the batch-B deployment figure");
  app.add_option("--replay-ratios", replay_ratios, "replay ratios of the throughput figure")->delimiter(',');
  app.add_option("--seconds", seconds, "seconds per measurement");
  app.add_option("--json", json_path, "write the figures as JSON");
  CLI11_PARSE(app, argc, argv);
  try {
    const ModelSize size = parse_model_size(size_name);
    const torch::Device d = device == "cuda" ? torch::Device(torch::kCUDA) : torch::Device(torch::kCPU);
    if (d.is_cuda()) {  // the networks' precision setting is issue 18's; float32 here
      at::globalContext().setAllowTF32CuBLAS(false);
      at::globalContext().setAllowTF32CuDNN(false);
    }
    nlohmann::json rows = nlohmann::json::array();
    // deploy@N: one env step (which builds the next observation) plus the
    // actor's forward for N environments; fwd@B: the forward alone.
    std::printf("%-12s %9s %9s %11s %11s %11s", "encoder", "actor", "critic", "deploy@1 ms", "fwd@B ms", "deploy@B ms");
    for (int64_t b : batches) std::printf("  upd@%-5lld packed/dense/graph ms", (long long)b);
    std::printf("\n");
    std::stringstream names(encoders);
    for (std::string name; std::getline(names, name, ',');) {
      const EncoderKind kind = parse_encoder_kind(name);
      const ParameterReport params = parameter_report(kind, model_config(size));
      nlohmann::json row = {{"encoder", name}, {"device", device}, {"size", size_name},
                            {"actor_parameters", params.actor_total}, {"critic_parameters", params.critic_total}};
      SacAgent agent(kind, model_config(size), SacConfig{}, d);
      // A captured graph cannot hold the packed encoders' host-read counts.
      ModelConfig dense = model_config(size);
      dense.pack_slots = false;
      SacAgent dense_agent(kind, dense, SacConfig{}, d);
      // Deployment: one env step (which builds the next observation) and one
      // forward of the actor, at B = 1 and B = deploy_envs.
      for (int32_t B : {1, deploy_envs}) {
        TrainConfig c = run_of(kind, size, device, B);
        std::unique_ptr<BatchEnv> env = make_batch_env(env_config_of(c));
        auto tensors = as_tensors(*env);
        torch::NoGradGuard no_grad;
        const double act = seconds_per_call(d, [&] { agent.act(obs_batch_from(tensors), true); }, seconds);
        const double step_act = seconds_per_call(d, [&] {
          step_with(*env, agent.act(obs_batch_from(tensors), true).contiguous());
        }, seconds);
        row[B == 1 ? "act_ms_b1" : "act_ms_bB"] = act * 1e3;
        row[B == 1 ? "step_act_ms_b1" : "step_act_ms_bB"] = step_act * 1e3;
        if (B != 1) row["deploy_envs"] = B;
      }
      std::printf("%-12s %9lld %9lld %11.3f %11.3f %11.3f", name.c_str(), (long long)params.actor_total,
                  (long long)params.critic_total, row["step_act_ms_b1"].get<double>(), row["act_ms_bB"].get<double>(),
                  row["step_act_ms_bB"].get<double>());
      nlohmann::json updates = nlohmann::json::array();
      for (int64_t b : batches) {
        TrainConfig c = run_of(kind, size, device, int32_t(b));
        Batch batch = batch_of(c, d);
        const double eager = seconds_per_call(d, [&] { agent.update(batch); }, seconds);
        const double eager_dense = seconds_per_call(d, [&] { dense_agent.update(batch); }, seconds);
        const double graph = graph_update_seconds(dense_agent, batch, d, seconds);
        // env-steps/s with updates at replay ratio r, batch b: each env step
        // costs r / b updates; the env's own step at B = deploy_envs.
        nlohmann::json u = {{"batch", b}, {"eager_ms", eager * 1e3}, {"eager_dense_ms", eager_dense * 1e3},
                            {"graph_ms", graph * 1e3}};
        const double per_env_step = row["step_act_ms_bB"].get<double>() * 1e-3 / double(deploy_envs);
        for (double r : replay_ratios) {
          const double update = (graph > 0 ? std::min(graph, eager) : eager) * r / double(b);
          u["env_steps_per_s_at_ratio_" + std::to_string(int(r))] = 1.0 / (per_env_step + update);
        }
        updates.push_back(u);
        std::printf("  %9.3f / %9.3f / %-9.3f", eager * 1e3, eager_dense * 1e3, graph * 1e3);
        std::fflush(stdout);
      }
      row["updates"] = updates;
      std::printf("\n");
      rows.push_back(row);
    }
    // Fig. 10: the actor's forward against the triangles in view (real
    // observations truncated to the first n triangle slots of each cell /
    // of the flat set; the masks say how many are present).
    std::printf("\nforward at batch %d against triangles per observation (ms):\n", deploy_envs);
    for (const std::string name : {"hex-pma", "hex-attn", "transformer"}) {
      if (encoders.find(name) == std::string::npos) continue;
      const EncoderKind kind = parse_encoder_kind(name);
      SacAgent agent(kind, model_config(size), SacConfig{}, d);
      ObsBatch obs = env_observations(run_of(kind, size, device, deploy_envs));
      torch::NoGradGuard no_grad;
      nlohmann::json curve = nlohmann::json::array();
      std::printf("  %-12s", name.c_str());
      for (double fraction : {0.0, 0.125, 0.25, 0.5, 1.0}) {
        ObsBatch o = obs;
        torch::Tensor& m = kind == EncoderKind::transformer ? o.mask : o.tri_mask;
        const int64_t slots = m.size(-1), keep = int64_t(double(slots) * fraction);
        m = m.clone();
        m.narrow(-1, keep, slots - keep).zero_();
        const double triangles = m.to(torch::kFloat64).sum().item<double>() / double(deploy_envs);
        const double t = seconds_per_call(d, [&] { agent.act(o, true); }, seconds);
        curve.push_back({{"triangles_per_obs", triangles}, {"forward_ms", t * 1e3}});
        std::printf("  %.0f tri: %.3f", triangles, t * 1e3);
      }
      std::printf("\n");
      for (auto& r : rows)
        if (r["encoder"] == name) r["forward_against_triangles"] = curve;
    }
    if (!json_path.empty()) std::ofstream(json_path) << rows.dump(2) << "\n";
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "hexnav_bench_learn: %s\n", e.what());
    return 1;
  }
}
