// observe_states on the GPU: equal to the environment's own observation and
// to the CPU entry point bit for bit, eagerly and in a captured CUDA graph;
// bad rows refused and reported at the next synchronising call.
#include <cstring>
#include <vector>

#include "core/error.h"
#include "env/random_policy.h"
#include "gpu_test_util.h"

using namespace hexnav;

namespace {

template <class T>
struct DeviceArray {
  T* ptr = nullptr;
  size_t n = 0;
  explicit DeviceArray(const std::vector<T>& h) : n(h.size()) {
    HEXNAV_CUDA_CHECK(cudaMalloc(reinterpret_cast<void**>(&ptr), std::max<size_t>(1, n) * sizeof(T)));
    if (n) HEXNAV_CUDA_CHECK(cudaMemcpy(ptr, h.data(), n * sizeof(T), cudaMemcpyHostToDevice));
  }
  ~DeviceArray() { cudaFree(ptr); }
};

std::vector<uint8_t> host_bytes(const BufferView& v) {
  std::vector<uint8_t> out(size_t(v.bytes()));
  if (v.device == DeviceKind::cpu) {
    std::memcpy(out.data(), v.data, out.size());
  } else {
    test::copy_from_device(out.data(), v.data, out.size());
  }
  return out;
}

std::vector<std::vector<uint8_t>> observation_bytes(const std::vector<BufferView>& views) {
  std::vector<std::vector<uint8_t>> out;
  for (const BufferView& v : views) out.push_back(host_bytes(v));
  return out;
}

std::vector<BufferView> own_observation(BatchEnv& env) {
  std::vector<BufferView> out;
  for (const BufferView& v : env.buffers()) {
    if (v.name.rfind("obs/", 0) == 0) out.push_back(v);
  }
  return out;
}

// One row of every buffer, as bytes.
std::vector<uint8_t> row_of(const std::vector<std::vector<uint8_t>>& buffers, const std::vector<BufferView>& views,
                            int64_t row) {
  std::vector<uint8_t> out;
  for (size_t i = 0; i < views.size(); ++i) {
    const size_t row_bytes = size_t(views[i].bytes() / views[i].shape[0]);
    out.insert(out.end(), buffers[i].begin() + int64_t(row * row_bytes),
               buffers[i].begin() + int64_t((row + 1) * row_bytes));
  }
  return out;
}

EnvConfig seams_config(Backend b, ObsKind kind) {
  EnvConfig c;
  c.backend = b;
  c.num_envs = 64;
  c.seed = 5;
  c.obs = kind;
  c.regime = Regime::unbounded;
  c.pool_size = 24;
  c.refresh_steps = 20;
  c.task.t_max = 40;
  return c;
}

}  // namespace

TEST_CASE("GPU observe_states equals the env's own observation and the CPU entry point, eagerly and in a graph",
          "[gpu][seams]") {
  HEXNAV_REQUIRE_GPU();
  for (ObsKind kind : {ObsKind::hex, ObsKind::tris, ObsKind::raster}) {
    INFO("kind " << int(kind));
    auto cpu = make_batch_env(seams_config(Backend::cpu, kind));
    auto gpu = make_batch_env(seams_config(Backend::cuda, kind));
    const int32_t B = 64;
    std::vector<float> a(size_t(B) * 2);
    test::DeviceFloats d_a(a.size());
    std::vector<int32_t> ids;
    std::vector<float> x, g;
    std::vector<std::vector<uint8_t>> own_rows;
    const std::vector<BufferView> own = own_observation(*gpu);
    for (uint32_t t = 0; t < 160; ++t) {  // 10240 states, 8 refreshes
      for (int32_t e = 0; e < B; ++e) {
        const Vec2 v = random_action(3, uint32_t(e), t);
        a[size_t(2 * e)] = v.x;
        a[size_t(2 * e + 1)] = v.y;
      }
      cpu->step(a.data());
      d_a.upload(a);
      gpu->step(d_a.ptr);
      gpu->synchronize();
      const auto id = test::host_copy<int32_t>(gpu->buffer("state/map_id"), test::copy_from_device);
      const auto p = test::host_copy<float>(gpu->buffer("state/position"), test::copy_from_device);
      const auto q = test::host_copy<float>(gpu->buffer("state/goal"), test::copy_from_device);
      cpu->map_store().pin(id.data(), B);
      gpu->map_store().pin(id.data(), B);
      ids.insert(ids.end(), id.begin(), id.end());
      x.insert(x.end(), p.begin(), p.end());
      g.insert(g.end(), q.begin(), q.end());
      const auto bytes = observation_bytes(own);
      for (int32_t e = 0; e < B; ++e) own_rows.push_back(row_of(bytes, own, e));
    }
    const int64_t n = int64_t(ids.size());
    DeviceArray<int32_t> d_ids(ids);
    DeviceArray<float> d_x(x), d_g(g);
    const std::vector<BufferView> out = gpu->state_observation_buffers(n);
    gpu->observe_states(d_ids.ptr, d_x.ptr, d_g.ptr, n, out);
    gpu->synchronize();
    const auto eager = observation_bytes(out);
    const std::vector<BufferView> cpu_out = cpu->state_observation_buffers(n);
    cpu->observe_states(ids.data(), x.data(), g.data(), n, cpu_out);
    const auto host = observation_bytes(cpu_out);
    int64_t equal_own = 0;
    for (int64_t i = 0; i < n; ++i) equal_own += row_of(eager, out, i) == own_rows[size_t(i)];
    CHECK(equal_own == n);
    CHECK(eager == host);

    // the same call captured in a graph and replayed, after clearing the outputs
    for (const BufferView& v : out) HEXNAV_CUDA_CHECK(cudaMemset(v.data, 0, size_t(v.bytes())));
    auto stream = static_cast<cudaStream_t>(gpu->native_stream());
    gpu->reserve_states(n);
    gpu->synchronize();
    cudaGraph_t graph;
    cudaGraphExec_t exec;
    HEXNAV_CUDA_CHECK(cudaStreamBeginCapture(stream, cudaStreamCaptureModeRelaxed));
    gpu->observe_states(d_ids.ptr, d_x.ptr, d_g.ptr, n, out);
    HEXNAV_CUDA_CHECK(cudaStreamEndCapture(stream, &graph));
    HEXNAV_CUDA_CHECK(cudaGraphInstantiate(&exec, graph, 0));
    HEXNAV_CUDA_CHECK(cudaGraphLaunch(exec, stream));
    gpu->synchronize();
    CHECK(observation_bytes(out) == host);
    HEXNAV_CUDA_CHECK(cudaGraphExecDestroy(exec));
    HEXNAV_CUDA_CHECK(cudaGraphDestroy(graph));
    gpu->map_store().unpin(ids.data(), n);
    cpu->map_store().unpin(ids.data(), n);
  }
}

TEST_CASE("GPU observe_states refuses a bad row, writes nothing and reports it at the next synchronising call",
          "[gpu][seams][errors][sanitize]") {
  HEXNAV_REQUIRE_GPU();
  auto gpu = make_batch_env(seams_config(Backend::cuda, ObsKind::hex));
  const std::vector<BufferView> out = gpu->state_observation_buffers(3);
  for (const BufferView& v : out) HEXNAV_CUDA_CHECK(cudaMemset(v.data, 0xab, size_t(v.bytes())));
  const auto before = observation_bytes(out);
  DeviceArray<float> x(std::vector<float>{0.2f, 0.2f, 0.3f, 0.3f, 0.4f, 0.4f});
  DeviceArray<float> g(std::vector<float>{0.8f, 0.2f, 0.6f, 0.3f, 0.7f, 0.6f});
  DeviceArray<int32_t> unknown(std::vector<int32_t>{0, 1, 999999});
  gpu->observe_states(unknown.ptr, x.ptr, g.ptr, 3, out);
  CHECK_THROWS_WITH(gpu->synchronize(), Catch::Contains("map_ids[2] = 999999"));
  CHECK(observation_bytes(out) == before);
  DeviceArray<float> nan_x(std::vector<float>{0.2f, 0.2f, std::nanf(""), 0.3f, 0.4f, 0.4f});
  DeviceArray<int32_t> ids(std::vector<int32_t>{0, 1, 2});
  gpu->observe_states(ids.ptr, nan_x.ptr, g.ptr, 3, out);
  CHECK_THROWS_WITH(gpu->synchronize(), Catch::Contains("positions[1]"));
  CHECK(observation_bytes(out) == before);
  // the error is cleared: a good call works and writes
  gpu->observe_states(ids.ptr, x.ptr, g.ptr, 3, out);
  CHECK_NOTHROW(gpu->synchronize());
  CHECK(observation_bytes(out) != before);
  std::vector<int32_t> host_ids = {0, 1, 2};
  CHECK_THROWS_WITH(gpu->observe_states(host_ids.data(), x.ptr, g.ptr, 3, out), Catch::Contains("host pointer"));
}

TEST_CASE("zero-action agents never collide across 20 refreshes on the GPU either", "[gpu][seams]") {
  HEXNAV_REQUIRE_GPU();
  EnvConfig c = seams_config(Backend::cuda, ObsKind::none);
  c.num_envs = 512;
  c.pool_size = 64;
  c.refresh_steps = 16;
  c.task.t_max = 256;
  auto gpu = make_batch_env(c);
  test::DeviceFloats zero(size_t(c.num_envs) * 2);
  zero.upload(std::vector<float>(size_t(c.num_envs) * 2, 0.0f));
  for (int t = 0; t < 20 * 16 + 1; ++t) gpu->step(zero.ptr);
  gpu->synchronize();
  CHECK(gpu->stats().collisions == 0);
  CHECK(gpu->stats().maps_generated > 64);
}
