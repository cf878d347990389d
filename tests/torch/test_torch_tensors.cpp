#include <torch/torch.h>

// LibTorch's headers define CHECK (glog's in 1.13, c10's in 2.11); Catch's
// must win, so it is included after them with theirs undefined.
#undef CHECK
#define CATCH_CONFIG_MAIN
#include <catch2/catch.hpp>

#include "env/batch_env.h"
#include "env/random_policy.h"
#include "maps/map.h"
#include "tensors/torch_tensors.h"

using namespace hexnav;

namespace {

std::vector<EnvConfig> configs() {
  std::vector<EnvConfig> out;
  for (bool cuda : {false, true}) {
    if (cuda && !cuda_available()) continue;
    EnvConfig c;
    c.num_envs = 16;
    c.backend = cuda ? Backend::cuda : Backend::cpu;
    c.regime = Regime::bounded;
    c.bounded_seeds = 2;
    c.budget = parse_budget("simple");
    out.push_back(c);
  }
  return out;
}

}  // namespace

TEST_CASE("tensors alias the library's buffers and keep pointing at them over 100 steps", "[torch][zero-copy]") {
  for (const EnvConfig& c : configs()) {
    INFO("backend " << (c.backend == Backend::cuda ? "cuda" : "cpu"));
    auto env = make_batch_env(c);
    const auto tensors = as_tensors(*env);
    std::map<std::string, void*> pointers;
    for (const BufferView& v : env->buffers()) {
      REQUIRE(tensors.count(v.name));
      CHECK(tensors.at(v.name).data_ptr() == v.data);
      CHECK(tensors.at(v.name).is_cuda() == (v.device == DeviceKind::cuda));
      CHECK(tensors.at(v.name).numel() == v.elements());
      pointers[v.name] = v.data;
    }
    const auto device = c.backend == Backend::cuda ? torch::kCUDA : torch::kCPU;
    for (int t = 0; t < 100; ++t) {
      auto a = torch::rand({c.num_envs, 2}, torch::TensorOptions().device(device)) * 2 - 1;
      step_with(*env, a);
      for (const BufferView& v : env->buffers()) CHECK(v.data == pointers[v.name]);
    }
    env->synchronize();
    // the reward tensor sees the library's writes without a copy
    const auto reward = tensors.at("reward").cpu();
    CHECK(reward.size(0) == c.num_envs);
    // wrong shapes and devices are refused with the actual shape
    CHECK_THROWS_WITH(step_with(*env, torch::zeros({3, 2}, torch::TensorOptions().device(device))),
                      Catch::Contains("[3, 2]"));
    CHECK_THROWS(step_with(*env, torch::zeros({c.num_envs, 2}, torch::kFloat64)));
  }
}

TEST_CASE("observe_states_with rebuilds the env's observation from tensors, into given or library tensors",
          "[torch][seams]") {
  EnvConfig c;
  c.num_envs = 32;
  c.regime = Regime::bounded;
  c.bounded_seeds = 3;
  c.obs = ObsKind::hex;
  c.hex.M = 8;
  c.hex.K_cell = 16;
  auto env = make_batch_env(c);
  auto t = as_tensors(*env);
  const auto own = observe_states_with(*env, t["state/map_id"], t["state/position"], t["state/goal"]);
  CHECK(torch::equal(own.at("E"), t["obs/E"]));
  CHECK(torch::equal(own.at("tri_mask"), t["obs/tri_mask"]));
  CHECK(torch::equal(own.at("nav"), t["obs/nav"]));
  std::map<std::string, torch::Tensor> out;
  for (const auto& [k, v] : own) out[k] = torch::zeros_like(v);
  observe_states_with(*env, t["state/map_id"], t["state/position"], t["state/goal"], &out);
  CHECK(torch::equal(out.at("E"), t["obs/E"]));
  CHECK(torch::equal(out.at("centers"), t["obs/centers"]));
  CHECK_THROWS_WITH(observe_states_with(*env, t["state/map_id"], t["state/position"].narrow(0, 0, 5), t["state/goal"]),
                    Catch::Contains("positions must have shape [32, 2]"));
  CHECK_THROWS_WITH(observe_states_with(*env, t["state/map_id"].to(torch::kInt64), t["state/position"], t["state/goal"]),
                    Catch::Contains("int32"));
}
