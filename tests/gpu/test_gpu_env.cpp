// Zero-copy buffers, CUDA graphs, errors and the sanitizer subset.
#include <cmath>
#include <map>

#include "env/random_policy.h"
#include "gpu_test_util.h"
#include "maps/generators.h"

using namespace hexnav;

namespace {

EnvConfig small_config(int32_t B, ObsKind obs) {
  EnvConfig c;
  c.num_envs = B;
  c.backend = Backend::cuda;
  c.obs = obs;
  c.seed = 5;
  c.regime = Regime::bounded;
  c.bounded_seeds = 2;
  c.task.t_max = 16;
  return c;
}

void fill_actions(int32_t B, int32_t t, std::vector<float>& a) {
  for (int32_t e = 0; e < B; ++e) {
    const Vec2 v = random_action(9, uint32_t(e), uint32_t(t));
    a[size_t(2 * e)] = v.x;
    a[size_t(2 * e + 1)] = v.y;
  }
}

}  // namespace

TEST_CASE("device buffers are allocated once and handed out unchanged over 100 steps", "[gpu][zero-copy]") {
  HEXNAV_REQUIRE_GPU();
  auto env = make_batch_env(small_config(64, ObsKind::hex));
  std::map<std::string, void*> first;
  for (const BufferView& v : env->buffers()) {
    CHECK(v.device == DeviceKind::cuda);
    cudaPointerAttributes attr;
    HEXNAV_CUDA_CHECK(cudaPointerGetAttributes(&attr, v.data));
    CHECK(attr.type == cudaMemoryTypeDevice);
    first[v.name] = v.data;
  }
  std::vector<float> a(128);
  test::DeviceFloats d_a(a.size());
  for (int t = 0; t < 100; ++t) {
    fill_actions(64, t, a);
    d_a.upload(a);
    env->step(d_a.ptr);
    for (const BufferView& v : env->buffers()) CHECK(v.data == first[v.name]);
  }
  env->synchronize();
}

TEST_CASE("a captured CUDA graph of the step replays the same episodes", "[gpu][graph]") {
  HEXNAV_REQUIRE_GPU();
  const int32_t B = 300;
  auto direct = make_batch_env(small_config(B, ObsKind::hex));
  auto graphed = make_batch_env(small_config(B, ObsKind::hex));
  std::vector<float> a(size_t(B) * 2);
  test::DeviceFloats d_direct(a.size()), d_graph(a.size());
  auto stream = static_cast<cudaStream_t>(graphed->native_stream());
  REQUIRE(stream != nullptr);

  fill_actions(B, 0, a);
  d_direct.upload(a);
  direct->step(d_direct.ptr);
  d_graph.upload(a);
  HEXNAV_CUDA_CHECK(cudaStreamBeginCapture(stream, cudaStreamCaptureModeRelaxed));
  graphed->step(d_graph.ptr);
  cudaGraph_t graph;
  HEXNAV_CUDA_CHECK(cudaStreamEndCapture(stream, &graph));
  cudaGraphExec_t exec;
  HEXNAV_CUDA_CHECK(cudaGraphInstantiate(&exec, graph, 0));
  HEXNAV_CUDA_CHECK(cudaGraphLaunch(exec, stream));  // the captured step itself was not run
  CHECK(test::device_snapshot(*direct).batch_hash() == test::device_snapshot(*graphed).batch_hash());

  for (int32_t t = 1; t < 200; ++t) {
    fill_actions(B, t, a);
    d_direct.upload(a);
    direct->step(d_direct.ptr);
    HEXNAV_CUDA_CHECK(cudaMemcpyAsync(d_graph.ptr, a.data(), a.size() * 4, cudaMemcpyHostToDevice, stream));
    HEXNAV_CUDA_CHECK(cudaGraphLaunch(exec, stream));
    HEXNAV_CUDA_CHECK(cudaStreamSynchronize(stream));
  }
  const test::StateSnapshot d = test::device_snapshot(*direct), g = test::device_snapshot(*graphed);
  CHECK(d.batch_hash() == g.batch_hash());
  CHECK(direct->stats().resets == graphed->stats().resets);
  CHECK(direct->stats().resets > 0);
  HEXNAV_CUDA_CHECK(cudaGraphExecDestroy(exec));
  HEXNAV_CUDA_CHECK(cudaGraphDestroy(graph));
}

TEST_CASE("a non-finite action on the GPU is refused, changes no state and is reported", "[gpu][errors]") {
  HEXNAV_REQUIRE_GPU();
  auto env = make_batch_env(small_config(8, ObsKind::none));
  const uint64_t before = test::device_snapshot(*env).batch_hash();
  std::vector<float> a(16, 0.25f);
  a[7] = std::nanf("");
  test::DeviceFloats d_a(a.size());
  d_a.upload(a);
  env->step(d_a.ptr);
  CHECK_THROWS_WITH(env->synchronize(), Catch::Contains("actions[3][1]"));
  CHECK(test::device_snapshot(*env).batch_hash() == before);
  // stepping goes on after the error was reported
  a[7] = 0.25f;
  d_a.upload(a);
  env->step(d_a.ptr);
  CHECK_NOTHROW(env->synchronize());
  CHECK(test::device_snapshot(*env).batch_hash() != before);
  // host memory is refused at once
  CHECK_THROWS_WITH(env->step(a.data()), Catch::Contains("device memory"));
}

// Small B, few steps, every kernel: run under compute-sanitizer (memcheck,
// racecheck, initcheck, synccheck) by perf/device-run.sh.
TEST_CASE("every kernel runs clean on a small batch", "[gpu][sanitize]") {
  HEXNAV_REQUIRE_GPU();
  for (ObsKind obs : {ObsKind::hex, ObsKind::tris, ObsKind::raster}) {
    EnvConfig c = small_config(33, obs);
    c.budget = parse_budget("simple");
    // t = 1 on the HEX pass: the reset warps run later rounds and levels
    // (ballot, shuffles) under synccheck, not only their first round.
    if (obs == ObsKind::hex) c.reset.fixed_difficulty = 1.0f;
    auto env = make_batch_env(c);
    std::vector<float> a(66);
    test::DeviceFloats d_a(a.size());
    for (int t = 0; t < 6; ++t) {
      fill_actions(33, t, a);
      d_a.upload(a);
      env->step(d_a.ptr);
    }
    env->synchronize();
    env->reset(17);
    env->synchronize();
  }
  EnvConfig u = small_config(20, ObsKind::hex);
  u.regime = Regime::unbounded;
  u.pool_size = 4;
  u.refresh_steps = 2;
  u.budget = parse_budget("simple");
  auto env = make_batch_env(u);
  std::vector<float> a(40);
  test::DeviceFloats d_a(a.size());
  for (int t = 0; t < 5; ++t) {
    fill_actions(20, t, a);
    d_a.upload(a);
    env->step(d_a.ptr);
  }
  env->synchronize();
}
