// The learner's compute profile (issue 18; the paper's Fig. 8 and Fig. 10):
// per encoder, the deployment latency (observation construction + forward
// at batch 1 and at batch B), one SAC update at each batch size (eager, and
// replayed as a CUDA graph where LibTorch has CUDA), the parameters, and the
// training throughput those figures imply at a replay ratio; then the
// forward time of the triangle encoders against the number of triangles.
// Inputs are real observations of the simulator (forest and ruins).
// Per HEX-PMA batch also the update's phases (CUDA events, eager), its
// device time by kernel (Kineto: what bounds it), and the
// device memory in use (cudaMemGetInfo: what NVML reports, the caching
// allocator's reserve included) after each variant.
//   hexnav_bench_learn [--device cuda|cpu] [--size paper|small] [--json FILE]
//   hexnav_bench_learn --write-reference FILE [--size small] [--batch N]: a
//     reference of one agent's first two updates for perf/torch_twin.py --check
#include <torch/cuda.h>
#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <functional>
#include <map>
#include <set>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "env/batch_env.h"
#include "learn/parameter_report.h"
#include "learn/sac.h"
#include "learn/trainer.h"
#include "tensors/torch_tensors.h"

#include "learn/graphed_policy.h"
#include "learn/graphed_update.h"

#if defined(HEXNAV_LEARN_CUDA_GRAPHS)
#include <ATen/cuda/CUDAEvent.h>
#include <ATen/cuda/CUDAGraph.h>
#include <c10/cuda/CUDACachingAllocator.h>
#include <c10/cuda/CUDAGuard.h>
#include <c10/cuda/CUDAStream.h>
#include <cuda_runtime_api.h>
#include <torch/csrc/autograd/profiler_kineto.h>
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

// Device memory in use now, bytes (all processes: the machine is ours);
// after release_cached_memory, what the variant that follows keeps.
double device_bytes_in_use(torch::Device d) {
#if defined(HEXNAV_LEARN_CUDA_GRAPHS)
  if (!d.is_cuda()) return 0;
  torch::cuda::synchronize();
  size_t free_bytes = 0, total_bytes = 0;
  if (cudaMemGetInfo(&free_bytes, &total_bytes) != cudaSuccess) return 0;
  return double(total_bytes - free_bytes);
#else
  (void)d;
  return 0;
#endif
}

void release_cached_memory(torch::Device d) {
#if defined(HEXNAV_LEARN_CUDA_GRAPHS)
  if (d.is_cuda()) {
    torch::cuda::synchronize();
    c10::cuda::CUDACachingAllocator::emptyCache();
  }
#else
  (void)d;
#endif
}

// Milliseconds of each phase of one eager update (SacAgent::set_phase_marker),
// medians over `updates` updates; empty where there are no CUDA events.
std::vector<std::pair<std::string, double>> phase_ms(SacAgent& agent, const Batch& batch, torch::Device d,
                                                     int updates) {
  std::vector<std::pair<std::string, double>> out;
#if defined(HEXNAV_LEARN_CUDA_GRAPHS)
  if (!d.is_cuda()) return out;
  std::vector<std::string> names;
  std::vector<std::vector<double>> samples;
  for (int u = 0; u < updates + 2; ++u) {
    std::vector<std::unique_ptr<at::cuda::CUDAEvent>> events;
    std::vector<std::string> these;
    events.push_back(std::make_unique<at::cuda::CUDAEvent>(cudaEventDefault));
    events.back()->record();
    agent.set_phase_marker([&](const char* phase) {
      events.push_back(std::make_unique<at::cuda::CUDAEvent>(cudaEventDefault));
      events.back()->record();
      these.push_back(phase);
    });
    agent.update(batch);
    agent.set_phase_marker({});
    torch::cuda::synchronize();
    if (u < 2) continue;  // warm-up
    if (names.empty()) {
      names = these;
      samples.resize(names.size());
    }
    for (size_t i = 0; i + 1 < events.size() && i < names.size(); ++i)
      samples[i].push_back(double(events[i]->elapsed_time(*events[i + 1])));
  }
  for (size_t i = 0; i < names.size(); ++i) {
    std::vector<double>& v = samples[i];
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    out.push_back({names[i], v[v.size() / 2]});
  }
#else
  (void)agent, (void)batch, (void)d, (void)updates;
#endif
  return out;
}

// The device time of one eager update by kernel (LibTorch's Kineto
// profiler, CUPTI underneath), averaged over `updates` updates after two
// warm-ups: kernels by name, most time first, with their launches per
// update; and the totals, whose ratio is the mean kernel's duration. The
// graphed update runs the same kernels without the host's gaps. Beside
// them the ATen ops whose inputs mix float32 and bfloat16 (each a casting
// kernel under bf16 autocast), the additions, zero fills and same-type
// copies, by name, input types and shapes, and the ops that called them.
#if defined(HEXNAV_LEARN_CUDA_GRAPHS)
// The host ops among `events` that `chosen` picks, by name, input types and
// shapes, each with the innermost ops around it on its thread (its
// callers), counted per update, most first.
template <class Chosen>
nlohmann::json host_ops(const std::vector<torch::autograd::profiler::KinetoEvent>& events, int updates,
                        Chosen&& chosen) {
  std::vector<const torch::autograd::profiler::KinetoEvent*> host;
  for (const auto& e : events)
    if (e.deviceType() == c10::DeviceType::CPU) host.push_back(&e);
  std::map<std::string, int64_t> counts;
  for (const auto* e : host) {
    if (!e->hasTypes() || !chosen(*e)) continue;
    std::string key = e->name() + " (";
    for (size_t i = 0; i < e->dtypes().size(); ++i) {
      key += (i ? ", " : "") + e->dtypes()[i];
      if (i < e->shapes().size()) {
        key += " [";
        for (size_t j = 0; j < e->shapes()[i].size(); ++j) key += (j ? "," : "") + std::to_string(e->shapes()[i][j]);
        key += "]";
      }
    }
    key += ")";
    // the callers: the enclosing host ops of the same thread, innermost first
    std::vector<const torch::autograd::profiler::KinetoEvent*> around;
    for (const auto* o : host)
      if (o != e && o->startThreadId() == e->startThreadId() && o->startNs() <= e->startNs() &&
          o->endNs() >= e->endNs())
        around.push_back(o);
    std::sort(around.begin(), around.end(), [](const auto* a, const auto* b) { return a->durationNs() < b->durationNs(); });
    for (size_t i = 0; i < around.size() && i < 3; ++i) key += " < " + around[i]->name();
    counts[key] += 1;
  }
  std::vector<std::pair<std::string, int64_t>> sorted(counts.begin(), counts.end());
  std::sort(sorted.begin(), sorted.end(), [](const auto& a, const auto& b) { return a.second > b.second; });
  nlohmann::json out = nlohmann::json::array();
  for (const auto& [key, n] : sorted) out.push_back({{"op", key.substr(0, 400)}, {"per_update", double(n) / updates}});
  return out;
}

// Ops with both float32 and bfloat16 inputs (each a casting kernel).
bool mixes_types(const torch::autograd::profiler::KinetoEvent& e) {
  bool f32 = false, bf16 = false;
  for (const std::string& t : e.dtypes()) {
    f32 = f32 || t == "float";
    bf16 = bf16 || t == "c10::BFloat16";
  }
  return f32 && bf16;
}

// Additions (a residual, or autograd summing a tensor's gradients).
bool adds(const torch::autograd::profiler::KinetoEvent& e) { return e.name() == "aten::add" || e.name() == "aten::add_"; }

// Zero fills (each a memset or a fill kernel).
bool zeroes(const torch::autograd::profiler::KinetoEvent& e) { return e.name() == "aten::zero_"; }

// Copies that keep the type (a layout change: contiguous(), cat, a view
// written back), each a copy kernel; casts are among the mixed-type ops.
bool copies(const torch::autograd::profiler::KinetoEvent& e) { return e.name() == "aten::copy_" && !mixes_types(e); }
#endif

nlohmann::json kernel_profile(SacAgent& agent, const Batch& batch, torch::Device d, int updates) {
  nlohmann::json out = nlohmann::json::object();
#if defined(HEXNAV_LEARN_CUDA_GRAPHS)
  if (!d.is_cuda()) return out;
  namespace prof = torch::autograd::profiler;
  using torch::profiler::impl::ActivityType;
  using torch::profiler::impl::ProfilerConfig;
  using torch::profiler::impl::ProfilerState;
  for (int i = 0; i < 2; ++i) agent.update(batch);
  torch::cuda::synchronize();
  const ProfilerConfig config(ProfilerState::KINETO, /*report_input_shapes=*/true);
  const std::set<ActivityType> activities{ActivityType::CPU, ActivityType::CUDA};
  prof::prepareProfiler(config, activities);
  prof::enableProfiler(config, activities);
  for (int i = 0; i < updates; ++i) agent.update(batch);
  torch::cuda::synchronize();
  const std::unique_ptr<prof::ProfilerResult> result = prof::disableProfiler();
  struct Sum {
    double ns = 0;
    int64_t launches = 0;
  };
  std::map<std::string, Sum> by_name;
  double total_ns = 0;
  int64_t launches = 0;
  for (const prof::KinetoEvent& e : result->events()) {
    if (e.deviceType() != c10::DeviceType::CUDA) continue;  // the device's activities: kernels, copies, sets
    Sum& s = by_name[e.name()];
    s.ns += double(e.durationNs());
    s.launches += 1;
    total_ns += double(e.durationNs());
    launches += 1;
  }
  out["mixed_type_ops"] = host_ops(result->events(), updates, mixes_types);
  out["add_ops"] = host_ops(result->events(), updates, adds);
  out["zero_ops"] = host_ops(result->events(), updates, zeroes);
  out["copy_ops"] = host_ops(result->events(), updates, copies);
  std::vector<std::pair<std::string, Sum>> sorted(by_name.begin(), by_name.end());
  std::sort(sorted.begin(), sorted.end(), [](const auto& a, const auto& b) { return a.second.ns > b.second.ns; });
  nlohmann::json kernels = nlohmann::json::array();
  for (const auto& [name, s] : sorted)
    kernels.push_back({{"name", name.substr(0, 160)},
                       {"ms_per_update", s.ns * 1e-6 / updates},
                       {"launches_per_update", double(s.launches) / updates}});
  out["device_ms_per_update"] = total_ns * 1e-6 / updates;
  out["launches_per_update"] = double(launches) / updates;
  out["kernels"] = kernels;
#else
  (void)agent, (void)batch, (void)d, (void)updates;
#endif
  return out;
}

// The profile's ten costliest kernels, printed.
void print_kernel_profile(const nlohmann::json& p, int64_t batch) {
  if (!p.contains("kernels")) return;
  std::printf("\n  kernel profile at batch %lld: %.3f ms of device time in %.0f launches per update (mean %.1f us)\n",
              (long long)batch, p["device_ms_per_update"].get<double>(), p["launches_per_update"].get<double>(),
              1e3 * p["device_ms_per_update"].get<double>() / std::max(1.0, p["launches_per_update"].get<double>()));
  int shown = 0;
  for (const auto& k : p["kernels"]) {
    if (shown++ == 12) break;
    std::printf("    %8.3f ms %6.0fx  %.90s\n", k["ms_per_update"].get<double>(), k["launches_per_update"].get<double>(),
                k["name"].get<std::string>().c_str());
  }
  for (const auto& [key, title] : {std::pair<const char*, const char*>{"mixed_type_ops", "ops with float32 and bfloat16 inputs"},
                                    {"add_ops", "additions"}, {"zero_ops", "zero fills"},
                                    {"copy_ops", "copies of one type"}}) {
    if (!p.contains(key) || p[key].empty()) continue;
    std::printf("  %s, per update:\n", title);
    shown = 0;
    for (const auto& o : p[key]) {
      if (shown++ == 12) break;
      std::printf("    %6.0fx  %.300s\n", o["per_update"].get<double>(), o["op"].get<std::string>().c_str());
    }
  }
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

// perf/torch_twin.py --check's input: one agent's initial state, a batch of
// real observations with its noise, and what its first two updates (the
// same batch and noise twice) returned.
void write_reference(const std::string& path, EncoderKind kind, ModelSize size, int64_t rows, int64_t capacity,
                     torch::Device d) {
  ModelConfig m = model_config(size);
  m.update_token_capacity = capacity;
  // An archive holds its tensors until save_to: the state written is that
  // of `agent`, which never updates; `updated`, built alike, takes the updates.
  torch::manual_seed(7);
  SacAgent agent(kind, m, SacConfig{}, d);
  torch::manual_seed(7);
  SacAgent updated(kind, m, SacConfig{}, d);
  TrainConfig c = run_of(kind, size, d.is_cuda() ? "cuda" : "cpu", int32_t(rows));
  Batch batch = batch_of(c, d);
  const UpdateNoise noise = agent.draw_noise(rows);
  torch::serialize::OutputArchive out;
  auto module = [&](const char* key, torch::nn::Module& mod) {
    torch::serialize::OutputArchive sub;
    mod.save(sub);
    out.write(key, sub);
  };
  module("actor", *agent.actor());
  module("critic", *agent.critic());
  module("target_critic", *agent.target_critic());
  out.write("log_alpha", agent.log_alpha().detach().cpu());
  torch::serialize::OutputArchive b;
  auto obs = [&](const std::string& prefix, const ObsBatch& o) {
    b.write(prefix + "E", o.E.cpu());
    b.write(prefix + "tri_mask", o.tri_mask.cpu());
    b.write(prefix + "centers", o.centers.cpu());
    b.write(prefix + "cell_mask", o.cell_mask.cpu());
    b.write(prefix + "nav", o.nav.cpu());
  };
  obs("obs_", batch.obs);
  obs("next_obs_", batch.next_obs);
  b.write("action", batch.action.cpu());
  b.write("reward", batch.reward.cpu());
  b.write("terminated", batch.terminated.cpu());
  b.write("discount", batch.discount.cpu());
  b.write("noise_next", noise.next.cpu());
  b.write("noise_actor", noise.actor.cpu());
  b.write("noise_temperature", noise.temperature.cpu());
  out.write("batch", b);
  for (const char* key : {"result", "result_after"}) {
    const UpdateStats st = updated.update(batch, noise);
    torch::serialize::OutputArchive r;
    for (auto [name, t] : {std::pair<const char*, const torch::Tensor*>{"critic_loss", &st.critic_loss},
                           {"actor_loss", &st.actor_loss}, {"temperature_loss", &st.temperature_loss},
                           {"alpha", &st.alpha}, {"entropy", &st.entropy}, {"q1", &st.q1}, {"q2", &st.q2}})
      r.write(name, t->detach().cpu());
    out.write(key, r);
  }
  const SacConfig sac;
  const nlohmann::json config = {{"size", model_size_name(size)},     {"encoder", encoder_kind_name(kind)},
                                 {"tokens_per_observation", capacity}, {"lr", sac.actor_lr},
                                 {"tau", sac.tau},                     {"target_entropy", sac.target_entropy},
                                 {"initial_alpha", sac.initial_alpha}, {"batch", rows}};
  out.write("config", c10::IValue(config.dump()));
  out.save_to(path);
  std::printf("reference of %s (%s, batch %lld, tokens per observation %lld) written to %s\n",
              encoder_kind_name(kind).c_str(), model_size_name(size).c_str(), (long long)rows, (long long)capacity,
              path.c_str());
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
  int64_t token_capacity = 192, dense_max_batch = 1024, reference_batch = 16;
  std::string reference_path, precision = "fp32";
  bool fewer_passes = false, overlap_actor = false;
  bool triangle_curve = true, kernel_profiles = true;
  app.add_option("--device", device, "cuda or cpu")->check(CLI::IsMember({"cuda", "cpu"}));
  app.add_option("--size", size_name, "paper or small")->check(CLI::IsMember({"paper", "small"}));
  app.add_option("--encoders", encoders, "comma-separated encoders");
  app.add_option("--batches", batches, "update batch sizes")->delimiter(',');
  app.add_option("--deploy-envs", deploy_envs, "B of the batch-B deployment figure");
  app.add_option("--replay-ratios", replay_ratios, "replay ratios of the throughput figure")->delimiter(',');
  app.add_option("--seconds", seconds, "seconds per measurement");
  app.add_option("--precision", precision, "CUDA networks' maths, as hexnav train's: fp32, tf32 or bf16")
      ->check(CLI::IsMember({"fp32", "tf32", "bf16"}));
  app.add_option("--json", json_path, "write the figures as JSON");
  app.add_option("--token-capacity", token_capacity, "HEX-PMA's pooled update: tokens per observation")
      ->check(CLI::Range(int64_t(1), int64_t(1536)));
  app.add_option("--dense-max-batch", dense_max_batch, "the dense update only up to this batch (its memory)");
  app.add_flag("!--no-triangle-curve", triangle_curve, "skip the forward time against the triangles in view");
  app.add_flag("--fewer-passes", fewer_passes, "SacConfig::fewer_passes (hexnav train --fewer-passes true)");
  app.add_flag("--overlap-actor", overlap_actor, "SacConfig::overlap_actor (with --fewer-passes)");
  app.add_flag("!--no-kernel-profile", kernel_profiles, "skip the pooled update's profile by kernel (Kineto)");
  app.add_option("--write-reference", reference_path, "write perf/torch_twin.py --check's reference and stop");
  app.add_option("--reference-batch", reference_batch, "the reference's batch")->check(CLI::Range(int64_t(1), int64_t(4096)));
  CLI11_PARSE(app, argc, argv);
  try {
    const ModelSize size = parse_model_size(size_name);
    const torch::Device d = device == "cuda" ? torch::Device(torch::kCUDA) : torch::Device(torch::kCPU);
    if (!reference_path.empty()) {
      if (d.is_cuda()) {
        at::globalContext().setAllowTF32CuBLAS(false);
        at::globalContext().setAllowTF32CuDNN(false);
      }
      write_reference(reference_path, EncoderKind::hex_pma, size, reference_batch,
                      std::min(token_capacity, model_config(size).M * model_config(size).K_cell), d);
      return 0;
    }
    if (d.is_cuda()) {  // hexnav train's --precision: fp32 (its default), tf32 or bf16
      at::globalContext().setAllowTF32CuBLAS(precision == "tf32");
      at::globalContext().setAllowTF32CuDNN(precision == "tf32");
    }
    SacConfig sac;
    sac.bf16 = precision == "bf16";
    sac.fewer_passes = fewer_passes;
    sac.overlap_actor = overlap_actor;
    nlohmann::json rows = nlohmann::json::array();
    // deploy@N: one env step (which builds the next observation) plus the
    // actor's forward for N environments; fwd@B: the forward alone; g: the
    // same with the forward replayed as a CUDA graph (GraphedPolicy).
    std::printf("%-12s %9s %9s %11s %11s %11s %11s %11s", "encoder", "actor", "critic", "deploy@1 ms", "fwd@B ms",
                "deploy@B ms", "g deploy@1", "g deploy@B");
    for (int64_t b : batches) std::printf("  upd@%-5lld packed/dense/graph/pooled ms", (long long)b);
    std::printf("\n");
    std::stringstream names(encoders);
    for (std::string name; std::getline(names, name, ',');) {
      const EncoderKind kind = parse_encoder_kind(name);
      const ParameterReport params = parameter_report(kind, model_config(size));
      nlohmann::json row = {{"encoder", name},
                            {"device", device},
                            {"size", size_name},
                            {"precision", precision},
                            {"fewer_passes", fewer_passes},
                            {"overlap_actor", overlap_actor},
                            {"actor_parameters", params.actor_total},
                            {"critic_parameters", params.critic_total}};
      SacAgent agent(kind, model_config(size), sac, d);
      // A captured graph cannot hold the packed encoders' host-read counts.
      ModelConfig dense = model_config(size);
      dense.pack_slots = false;
      SacAgent dense_agent(kind, dense, sac, d);
      // HEX-PMA's packed tokens in a fixed pool: the update a graph captures
      ModelConfig pooled = model_config(size);
      pooled.update_token_capacity = std::min(token_capacity, pooled.M * pooled.K_cell);
      std::unique_ptr<SacAgent> pooled_agent;
      if (kind == EncoderKind::hex_pma) pooled_agent = std::make_unique<SacAgent>(kind, pooled, sac, d);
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
        // the same through the captured policy (HEX-PMA's pool: every slot;
        // HEX-ATTN and TRANSFORMER on their dense path, which a graph holds)
        if (d.is_cuda() && cuda_graphs_built()) {
          GraphedPolicy policy(GraphedPolicy::captures(agent) ? agent : dense_agent);
          const double graph_act = seconds_per_call(d, [&] { policy.act(obs_batch_from(tensors)); }, seconds);
          const double graph_step_act = seconds_per_call(d, [&] {
            step_with(*env, policy.act(obs_batch_from(tensors)).contiguous());
          }, seconds);
          row[B == 1 ? "graph_act_ms_b1" : "graph_act_ms_bB"] = graph_act * 1e3;
          row[B == 1 ? "graph_step_act_ms_b1" : "graph_step_act_ms_bB"] = graph_step_act * 1e3;
        }
      }
      std::printf("%-12s %9lld %9lld %11.3f %11.3f %11.3f", name.c_str(), (long long)params.actor_total,
                  (long long)params.critic_total, row["step_act_ms_b1"].get<double>(), row["act_ms_bB"].get<double>(),
                  row["step_act_ms_bB"].get<double>());
      for (const char* key : {"graph_step_act_ms_b1", "graph_step_act_ms_bB"})
        if (row.contains(key)) std::printf(" %11.3f", row[key].get<double>());
        else std::printf(" %11s", "-");
      nlohmann::json updates = nlohmann::json::array();
      std::vector<std::pair<int64_t, nlohmann::json>> profiles;
      for (int64_t b : batches) {
        TrainConfig c = run_of(kind, size, device, int32_t(b));
        Batch batch = batch_of(c, d);
        nlohmann::json u = {{"batch", b}};
        // each variant from an emptied allocator cache: the memory after it is its own
        auto measure = [&](const char* name, const std::function<double()>& time) {
          release_cached_memory(d);
          const double t = time();
          u[std::string(name) + "_ms"] = t * 1e3;
          u[std::string(name) + "_device_bytes"] = device_bytes_in_use(d);
          return t;
        };
        const double eager = measure("eager", [&] { return seconds_per_call(d, [&] { agent.update(batch); }, seconds); });
        double eager_dense = 0, graph = 0, graph_pooled = 0;
        if (b <= dense_max_batch) {
          eager_dense = measure("eager_dense",
                                [&] { return seconds_per_call(d, [&] { dense_agent.update(batch); }, seconds); });
          graph = measure("graph", [&] { return graph_update_seconds(dense_agent, batch, d, seconds); });
        }
        if (pooled_agent) {
          graph_pooled = measure("graph_pooled", [&] { return graph_update_seconds(*pooled_agent, batch, d, seconds); });
          u["pooled_tokens_per_observation"] = pooled.update_token_capacity;
          u["pooled_dropped_triangles"] = pooled_agent->update(batch).dropped_triangles.item<double>();
          nlohmann::json phases = nlohmann::json::object();
          for (const auto& [phase, ms] : phase_ms(*pooled_agent, batch, d, 10)) phases[phase] = ms;
          u["pooled_eager_phase_ms"] = phases;
          if (kernel_profiles) {
            u["pooled_kernel_profile"] = kernel_profile(*pooled_agent, batch, d, 3);
            profiles.push_back({b, u["pooled_kernel_profile"]});
          }
        }
        // env-steps/s with updates at replay ratio r, batch b: each env step
        // costs r / b updates; the env's own step at B = deploy_envs.
        double best = eager;
        for (double t : {graph, graph_pooled})
          if (t > 0) best = std::min(best, t);
        u["best_ms"] = best * 1e3;
        const double per_env_step = row["step_act_ms_bB"].get<double>() * 1e-3 / double(deploy_envs);
        for (double r : replay_ratios) {
          const double update = best * r / double(b);
          u["env_steps_per_s_at_ratio_" + std::to_string(int(r))] = 1.0 / (per_env_step + update);
        }
        updates.push_back(u);
        std::printf("  %9.3f / %9.3f / %9.3f / %-9.3f", eager * 1e3, eager_dense * 1e3, graph * 1e3,
                    graph_pooled * 1e3);
        std::fflush(stdout);
      }
      row["updates"] = updates;
      std::printf("\n");
      for (const auto& [b, p] : profiles) print_kernel_profile(p, b);
      rows.push_back(row);
    }
    // Fig. 10: the actor's forward against the triangles in view (real
    // observations truncated to the first n triangle slots of each cell /
    // of the flat set; the masks say how many are present).
    std::printf("\nforward at batch %d against triangles per observation (ms):\n", deploy_envs);
    for (const std::string name : {"hex-pma", "hex-attn", "transformer"}) {
      if (!triangle_curve || encoders.find(name) == std::string::npos) continue;
      const EncoderKind kind = parse_encoder_kind(name);
      SacAgent agent(kind, model_config(size), sac, d);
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
