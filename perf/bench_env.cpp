// hexnav_bench: throughput of the batch environment on the CPU and CUDA
// backends (DESIGN section 4; issues "CPU environment" and "CUDA backend").
// Random actions from Philox over >= 1000 maps of forest and ruins at the
// complex budget, so that collisions and resets happen as in training. Every
// figure is printed beside its bound (bytes over the bandwidth measured in
// the same run) and the fraction of it reached. Prints a table and writes
// JSON (--json FILE).
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "core/parallel.h"
#include "env/batch_env.h"
#include "env/random_policy.h"
#include "maps/generators.h"
#include "maps/map_io.h"

#if defined(HEXNAV_WITH_CUDA)
#include <cuda_runtime_api.h>

#include "cuda_check.h"
#include "random_actions.h"
#endif

using namespace hexnav;
using json = nlohmann::json;

namespace {

double now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

constexpr int kActionSteps = 64;  // distinct action batches, cycled

// Host write bandwidth with `threads` threads: the best of a few memsets.
double host_write_bandwidth(int threads) {
  const size_t bytes = size_t(1) << 30;
  std::vector<uint8_t> buffer(bytes, 1);
  double best = 1e30;
  for (int pass = 0; pass < 4; ++pass) {
    const double t0 = now();
    const int64_t chunk = int64_t(bytes) / threads;
    parallel_for(threads, threads, [&](int64_t i) { std::memset(buffer.data() + i * chunk, pass, size_t(chunk)); });
    const double dt = now() - t0;
    if (pass > 0) best = std::min(best, dt);
  }
  return double(bytes) / best;
}

// Bytes one observation writes (every output buffer's row).
int64_t obs_bytes_per_env(const EnvConfig& c) {
  int64_t total = 0;
  for (const BufferView& v : observation_layout(c)) total += v.bytes() / c.num_envs;
  return total;
}

// Bytes one env-step reads and writes at least: position, goal, action,
// map slot, step count read; position, step count, reward, two flags written.
constexpr int64_t kStepBytes = 8 + 8 + 8 + 4 + 4 + 8 + 4 + 4 + 1 + 1;

struct Actions {
  Backend backend;
  int32_t B;
  std::vector<std::vector<float>> host;
#if defined(HEXNAV_WITH_CUDA)
  std::vector<float*> device;
#endif
  Actions(Backend b, int32_t n) : backend(b), B(n) {
    if (b == Backend::cpu) {
      host.resize(kActionSteps);
      for (int t = 0; t < kActionSteps; ++t) {
        host[size_t(t)].resize(size_t(B) * 2);
        for (int32_t e = 0; e < B; ++e) {
          const Vec2 a = random_action(1, uint32_t(e), uint32_t(t));
          host[size_t(t)][size_t(2 * e)] = a.x;
          host[size_t(t)][size_t(2 * e + 1)] = a.y;
        }
      }
    }
#if defined(HEXNAV_WITH_CUDA)
    if (b == Backend::cuda) {
      for (int t = 0; t < kActionSteps; ++t) {
        float* d = nullptr;
        HEXNAV_CUDA_CHECK(cudaMalloc(reinterpret_cast<void**>(&d), size_t(B) * 8));
        launch_random_actions(1, uint32_t(t), B, d, nullptr);
        device.push_back(d);
      }
      HEXNAV_CUDA_CHECK(cudaDeviceSynchronize());
    }
#endif
  }
  ~Actions() {
#if defined(HEXNAV_WITH_CUDA)
    for (float* d : device) cudaFree(d);
#endif
  }
  const float* at(int t) const {
#if defined(HEXNAV_WITH_CUDA)
    if (backend == Backend::cuda) return device[size_t(t % kActionSteps)];
#endif
    return host[size_t(t % kActionSteps)].data();
  }
};

void sync(BatchEnv& env) { env.synchronize(); }

// Runs `body(i)` until `min_seconds` passed (at least `min_iters`), returns
// seconds per iteration. The host waits for the device (and reads the clock)
// once every `sync_every` iterations only: a wait per step() would time the
// round trip to the host that training loops never make.
template <class Body>
double time_loop(BatchEnv& env, int min_iters, double min_seconds, int sync_every, const Body& body,
                 int* iters_out = nullptr) {
  for (int i = 0; i < 3; ++i) body(i);  // warm up
  sync(env);
  int iters = 0;
  const double t0 = now();
  double elapsed = 0;
  while (iters < min_iters || elapsed < min_seconds) {
    for (int k = 0; k < sync_every; ++k) body(iters++);
    sync(env);
    elapsed = now() - t0;
  }
  if (iters_out) *iters_out = iters;
  return elapsed / iters;
}

double hex_valid_triangles(BatchEnv& env) {
  const BufferView m = env.buffer("obs/tri_mask");
  std::vector<uint8_t> mask(size_t(m.bytes()));
#if defined(HEXNAV_WITH_CUDA)
  if (m.device == DeviceKind::cuda) {
    HEXNAV_CUDA_CHECK(cudaMemcpy(mask.data(), m.data, mask.size(), cudaMemcpyDeviceToHost));
  } else
#endif
    std::memcpy(mask.data(), m.data, mask.size());
  int64_t n = 0;
  for (uint8_t v : mask) n += v;
  return double(n) / double(m.shape[0]);
}

struct Settings {
  std::vector<std::shared_ptr<const Map>> maps;
  double min_seconds = 1.0;
  int min_steps = 20;
};

json bench_one(const Settings& s, Backend backend, int32_t B, int32_t threads, double bandwidth) {
  EnvConfig c;
  c.num_envs = B;
  c.backend = backend;
  c.num_threads = threads;
  c.maps = s.maps;
  c.seed = 1;
  json r = {{"device", backend == Backend::cuda ? "cuda" : "cpu"}, {"B", B}};
  if (backend == Backend::cpu) r["threads"] = resolve_threads(threads);
  r["bandwidth_bytes_per_s"] = bandwidth;
  const Actions actions(backend, B);
  // as many plain calls between waits as one graph replay holds, so that both
  // pay one host round trip per kActionSteps steps (a CPU step is synchronous)
  const int sync_every = backend == Backend::cuda ? kActionSteps : 1;

#if defined(HEXNAV_WITH_CUDA)
  size_t free_before = 0, total = 0;
  if (backend == Backend::cuda) HEXNAV_CUDA_CHECK(cudaMemGetInfo(&free_before, &total));
#endif

  // step only
  {
    c.obs = ObsKind::none;
    auto env = make_batch_env(c);
#if defined(HEXNAV_WITH_CUDA)
    if (backend == Backend::cuda) {
      size_t free_after = 0;
      HEXNAV_CUDA_CHECK(cudaMemGetInfo(&free_after, &total));
      r["device_bytes_per_env_step_only"] = double(free_before - free_after) / B;
    }
#endif
    int iters = 0;
    const double per_step =
        time_loop(*env, s.min_steps, s.min_seconds, sync_every, [&](int i) { env->step(actions.at(i)); }, &iters);
    const EnvStats st = env->stats();
    const double rate = B / per_step;
    r["step_env_steps_per_s"] = rate;
    r["step_bound_env_steps_per_s"] = bandwidth / kStepBytes;
    r["step_fraction_of_bound"] = rate / (bandwidth / kStepBytes);
    r["reset_rate"] = double(st.resets) / double(std::max<int64_t>(1, st.steps));
    r["collision_rate"] = double(st.collisions) / double(std::max<int64_t>(1, st.steps));
    r["success_rate_per_step"] = double(st.successes) / double(std::max<int64_t>(1, st.steps));
    if (backend == Backend::cpu) {
      const double total_s = per_step * iters;
      r["reset_time_share"] = st.reset_seconds / std::max(1e-12, total_s);
      r["step_env_steps_per_s_without_resets"] =
          double(st.steps) / std::max(1e-12, total_s - st.reset_seconds);
    }
#if defined(HEXNAV_WITH_CUDA)
    // The host's share: the time of one step() call, from enqueueing 32 steps
    // on an idle device (none of the calls waits for the device, so plain
    // launches are host-bound where this exceeds the graph's time per step).
    if (backend == Backend::cuda) {
      constexpr int kCalls = 32;
      env->synchronize();
      const double t0 = now();
      for (int i = 0; i < kCalls; ++i) env->step(actions.at(i));
      r["host_us_per_step_call"] = 1e6 * (now() - t0) / kCalls;
      env->synchronize();
    }
    // the same steps replayed from a CUDA graph of kActionSteps steps
    if (backend == Backend::cuda) {
      auto stream = static_cast<cudaStream_t>(env->native_stream());
      env->synchronize();
      cudaGraph_t graph;
      cudaGraphExec_t exec;
      HEXNAV_CUDA_CHECK(cudaStreamBeginCapture(stream, cudaStreamCaptureModeRelaxed));
      for (int t = 0; t < kActionSteps; ++t) env->step(actions.at(t));
      HEXNAV_CUDA_CHECK(cudaStreamEndCapture(stream, &graph));
      HEXNAV_CUDA_CHECK(cudaGraphInstantiate(&exec, graph, 0));
      const double per_graph = time_loop(*env, 3, s.min_seconds, /*sync_every=*/1,
                                         [&](int) { HEXNAV_CUDA_CHECK(cudaGraphLaunch(exec, stream)); });
      r["step_env_steps_per_s_graph"] = double(B) * kActionSteps / per_graph;
      r["step_graph_fraction_of_bound"] = (double(B) * kActionSteps / per_graph) / (bandwidth / kStepBytes);
      HEXNAV_CUDA_CHECK(cudaGraphExecDestroy(exec));
      HEXNAV_CUDA_CHECK(cudaGraphDestroy(graph));
    }
#endif
  }

  // observations: with the step, and alone
  for (ObsKind obs : {ObsKind::hex, ObsKind::tris, ObsKind::raster}) {
    const char* name = obs == ObsKind::hex ? "hex" : obs == ObsKind::tris ? "tris" : "raster";
    c.obs = obs;
#if defined(HEXNAV_WITH_CUDA)
    if (backend == Backend::cuda) HEXNAV_CUDA_CHECK(cudaMemGetInfo(&free_before, &total));
#endif
    auto env = make_batch_env(c);
#if defined(HEXNAV_WITH_CUDA)
    if (backend == Backend::cuda) {
      size_t free_after = 0;
      HEXNAV_CUDA_CHECK(cudaMemGetInfo(&free_after, &total));
      r[std::string("device_bytes_per_env_") + name] = double(free_before - free_after) / B;
    }
#endif
    const int64_t bytes = obs_bytes_per_env(c);
    const double per_obs = time_loop(*env, s.min_steps, s.min_seconds * 0.5, sync_every, [&](int) { env->observe(); });
    const double rate = B / per_obs;
    const double bound = bandwidth / double(bytes);
    r[std::string(name) + "_obs_per_s"] = rate;
    r[std::string(name) + "_bytes_per_obs"] = bytes;
    r[std::string(name) + "_bytes_per_s"] = rate * double(bytes);
    r[std::string(name) + "_bound_obs_per_s"] = bound;
    r[std::string(name) + "_fraction_of_bound"] = rate / bound;
    if (obs == ObsKind::hex) {
      const double valid = hex_valid_triangles(*env);
      r["hex_valid_triangles_per_obs"] = valid;
      r["hex_valid_triangles_per_s"] = valid * rate;
      const double per_step =
          time_loop(*env, s.min_steps, s.min_seconds * 0.5, sync_every, [&](int i) { env->step(actions.at(i)); });
      r["step_hex_env_steps_per_s"] = B / per_step;
    }
  }
  return r;
}

std::string fmt(double v) {
  char b[32];
  if (v >= 1e9) std::snprintf(b, sizeof(b), "%.2fG", v / 1e9);
  else if (v >= 1e6) std::snprintf(b, sizeof(b), "%.2fM", v / 1e6);
  else if (v >= 1e3) std::snprintf(b, sizeof(b), "%.1fk", v / 1e3);
  else std::snprintf(b, sizeof(b), "%.3g", v);
  return b;
}

void print_row(const json& r) {
  auto g = [&](const char* k) { return r.contains(k) ? r[k].get<double>() : 0.0; };
  std::printf("%-5s %7d %4s | step %8s/s (bound %8s, %5.1f%%)%s | step+hex %8s/s | hex %8s/s (%5.1f%% of %s/s) "
              "tris %8s/s raster %8s/s | resets %.4f coll %.4f | hex tris/obs %.1f\n",
              r["device"].get<std::string>().c_str(), r["B"].get<int>(),
              r.contains("threads") ? std::to_string(r["threads"].get<int>()).c_str() : "-",
              fmt(g("step_env_steps_per_s")).c_str(), fmt(g("step_bound_env_steps_per_s")).c_str(),
              100 * g("step_fraction_of_bound"),
              r.contains("step_env_steps_per_s_graph")
                  ? (" graph " + fmt(g("step_env_steps_per_s_graph")) + "/s, host " +
                     fmt(g("host_us_per_step_call")) + " us/call")
                        .c_str()
                  : "",
              fmt(g("step_hex_env_steps_per_s")).c_str(), fmt(g("hex_obs_per_s")).c_str(),
              100 * g("hex_fraction_of_bound"), fmt(g("hex_bound_obs_per_s")).c_str(), fmt(g("tris_obs_per_s")).c_str(),
              fmt(g("raster_obs_per_s")).c_str(), g("reset_rate"), g("collision_rate"),
              g("hex_valid_triangles_per_obs"));
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"hexnav_bench: batch-environment throughput on the CPU and CUDA backends"};
  std::string device = "both", json_path;
  std::vector<int> cpu_envs = {64, 1024, 8192}, cuda_envs = {1024, 4096, 16384, 65536, 262144};
  std::vector<int> cpu_threads = {1, 0};
  int maps = 1000;
  Settings s;
  app.add_option("--device", device, "cpu, cuda or both")->check(CLI::IsMember({"cpu", "cuda", "both"}));
  app.add_option("--cpu-envs", cpu_envs, "batch sizes for the CPU backend")->delimiter(',');
  app.add_option("--cuda-envs", cuda_envs, "batch sizes for the CUDA backend")->delimiter(',');
  app.add_option("--cpu-threads", cpu_threads, "thread counts for the CPU backend (0 = all cores)")->delimiter(',');
  app.add_option("--maps", maps, "maps (half forest, half ruins, complex budget)")->check(CLI::Range(2, 1000000));
  app.add_option("--seconds", s.min_seconds, "minimum timed seconds per figure")->check(CLI::PositiveNumber);
  app.add_option("--json", json_path, "write the results as JSON here");
  CLI11_PARSE(app, argc, argv);

  try {
    const double t0 = now();
    s.maps.resize(size_t(maps));
    parallel_for(maps, 0, [&](int64_t i) {
      const std::string g = i % 2 == 0 ? "forest" : "ruins";
      s.maps[size_t(i)] = std::make_shared<const Map>(generate_map(g, uint64_t(i / 2), parse_budget("complex")));
    });
    std::printf("generated %d maps (forest, ruins; complex) in %.1f s\n", maps, now() - t0);

    json results = json::array();
    const bool want_cpu = device != "cuda", want_cuda = device != "cpu";
    if (want_cpu) {
      for (int threads : cpu_threads) {
        const int n = resolve_threads(threads);
        const double bw = host_write_bandwidth(n);
        std::printf("host write bandwidth, %d thread(s): %.1f GB/s\n", n, bw / 1e9);
        for (int B : cpu_envs) {
          json r = bench_one(s, Backend::cpu, B, threads, bw);
          print_row(r);
          results.push_back(r);
        }
      }
    }
    if (want_cuda) {
      if (!cuda_available()) {
        std::printf("no CUDA device answers: CUDA figures skipped\n");
      } else {
#if defined(HEXNAV_WITH_CUDA)
        const double bw = measure_device_write_bandwidth(size_t(2) << 30);
        cudaDeviceProp prop;
        HEXNAV_CUDA_CHECK(cudaGetDeviceProperties(&prop, 0));
        std::printf("device %s, write bandwidth %.0f GB/s\n", prop.name, bw / 1e9);
        for (int B : cuda_envs) {
          json r = bench_one(s, Backend::cuda, B, 0, bw);
          r["card"] = prop.name;
          print_row(r);
          results.push_back(r);
        }
#endif
      }
    }
    const std::string text = results.dump(2);
    if (!json_path.empty()) write_file_atomically(json_path, text + "\n");
  } catch (const std::exception& e) {
    std::fprintf(stderr, "hexnav_bench: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
