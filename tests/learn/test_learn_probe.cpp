// The encoders read geometry: a probe (the small HEX-PMA or TRANSFORMER
// encoder and one linear layer) trained by supervision to tell whether the
// straight segment from the agent to the goal is blocked, on wall-gap maps
// (one wall, one gap at a random place). The label comes from the grid walk
// over the map's triangles (segment_blocked_grid), not from the observation;
// half the pairs are blocked. Held-out maps score it. A control run's
// observation (zero_geometry: the navigation vector only) must do worse:
// the geometry the observation carries is what the encoder uses. With only
// the triangle features zeroed, HEX's masks and cell centres still give
// most of the answer (printed, not asserted), which is why a control hides
// them too. A failure here points at the observation or the encoder, not at
// SAC.
#include "learn_test_util.h"

#include <cstdio>
#include <map>
#include <random>

#include "env/batch_env.h"
#include "maps/generators.h"
#include "maps/map_view.h"
#include "maps/prepared.h"
#include "obs/cpu_obs.h"
#include "obs/obs_layout.h"
#include "tensors/torch_tensors.h"

using namespace hexnav;
using namespace hexnav::learn;

namespace {

struct ProbeData {
  ObsBatch obs;
  torch::Tensor blocked;  // [N] float32, 1 where the segment agent -> goal is blocked
};

// `pairs_per_map` (agent, goal) pairs on each wall-gap map with seed in
// [first_seed, first_seed + maps): free points (clearance 0.01) 0.1 to 0.3
// apart, as many blocked as clear.
ProbeData probe_data(EncoderKind kind, uint64_t first_seed, int maps, int pairs_per_map) {
  TrainConfig t = small_train_config(TrainConfig{});
  t.encoder = kind;
  const ObsSettings settings = obs_settings_of(env_config_of(t));
  const int64_t n = int64_t(maps) * pairs_per_map;
  std::vector<BufferView> buffers = observation_layout(settings, n);
  const std::map<std::string, torch::Tensor> tensors = new_cpu_tensors(buffers);
  const ObservationOutputs out = bind_observation_outputs(settings, buffers);
  std::vector<float> label(static_cast<size_t>(n));
  std::mt19937_64 rng(first_seed);
  std::uniform_real_distribution<float> uniform(0.0f, 1.0f);
  ObsScratch scratch;
  int64_t row = 0;
  for (int m = 0; m < maps; ++m) {
    const PreparedMap prepared = prepare_map(generate_map("wall-gap", first_seed + uint64_t(m), parse_budget("simple")));
    const MapView view = view_of(prepared);
    int wanted[2] = {pairs_per_map / 2, pairs_per_map - pairs_per_map / 2};
    while (wanted[0] + wanted[1] > 0) {
      const Vec2 a{uniform(rng), uniform(rng)}, g{uniform(rng), uniform(rng)};
      const float d = std::hypot(g.x - a.x, g.y - a.y);
      if (d < 0.1f || d > 0.3f || !has_clearance(view, a, 0.01f) || !has_clearance(view, g, 0.01f)) continue;
      const int blocked = segment_blocked_grid(view, a, g) ? 1 : 0;
      if (wanted[blocked] == 0) continue;
      --wanted[blocked];
      build_observation(settings, out, row, view, nullptr, a, g, scratch);
      label[size_t(row++)] = float(blocked);
    }
  }
  return {obs_batch_from(tensors), torch::tensor(label)};
}

// What the probe sees: everything, the triangle features zeroed (masks and
// cell centres kept), or a control run's observation (zero_geometry: only
// the navigation vector).
enum class Sight { geometry, zeroed_triangles, control };

ObsBatch seen(ObsBatch obs, Sight sight) {
  if (sight == Sight::control) return zero_geometry(std::move(obs));
  if (sight == Sight::zeroed_triangles) {
    for (torch::Tensor* t : {&obs.E, &obs.T})
      if (t->defined()) *t = torch::zeros_like(*t);
  }
  return obs;
}

// Held-out accuracy of the probe after `steps` Adam steps on `train`.
double probe_accuracy(EncoderKind kind, const ProbeData& train, const ProbeData& test, Sight sight, int steps) {
  torch::manual_seed(7);
  const ModelConfig config = model_config(ModelSize::small);
  auto encoder = make_encoder(kind, config, Activation::silu);
  torch::nn::Linear head(encoder->output_width(), 1);
  std::vector<torch::Tensor> parameters = encoder->parameters();
  for (const auto& p : head->parameters()) parameters.push_back(p);
  torch::optim::Adam adam(parameters, torch::optim::AdamOptions(1e-3));
  const ObsBatch train_obs = seen(train.obs, sight), test_obs = seen(test.obs, sight);
  const int64_t N = train.blocked.size(0), batch = 128;
  torch::Generator generator = at::detail::createCPUGenerator(11);
  for (int s = 0; s < steps; ++s) {
    const torch::Tensor idx = torch::randint(N, {batch}, generator, torch::kInt64);
    const torch::Tensor logit = head->forward(encoder->forward(train_obs.index_select(idx))).squeeze(1);
    const torch::Tensor loss =
        torch::binary_cross_entropy_with_logits(logit, train.blocked.index_select(0, idx));
    adam.zero_grad();
    loss.backward();
    adam.step();
  }
  torch::NoGradGuard no_grad;
  const torch::Tensor predicted = (head->forward(encoder->forward(test_obs)).squeeze(1) > 0).to(torch::kFloat32);
  return (predicted == test.blocked).to(torch::kFloat32).mean().item<double>();
}

}  // namespace

TEST_CASE("a probe on the HEX-PMA and TRANSFORMER encoders learns line of sight from the triangles",
          "[learn][encoders][probe]") {
  test::deterministic_setup(3);
  for (EncoderKind kind : {EncoderKind::hex_pma, EncoderKind::transformer}) {
    const ProbeData train = probe_data(kind, 1000, 64, 32), test = probe_data(kind, 5000, 16, 32);
    const double geometry = probe_accuracy(kind, train, test, Sight::geometry, 400);
    const double zeroed = probe_accuracy(kind, train, test, Sight::zeroed_triangles, 400);
    const double control = probe_accuracy(kind, train, test, Sight::control, 400);
    std::printf("probe %-12s held-out accuracy: geometry %.3f, triangle features zeroed %.3f, control (navigation only) %.3f\n",
                encoder_kind_name(kind).c_str(), geometry, zeroed, control);
    INFO(encoder_kind_name(kind) << ": geometry " << geometry << ", triangle features zeroed " << zeroed
                                 << ", control " << control);
    CHECK(geometry >= 0.85);
    CHECK(control <= 0.70);
  }
}
