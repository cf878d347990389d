#pragma once
// The settings of a training run (`hexnav train`, config.json): their
// defaults, their JSON in both directions and their checks.
#include <cstdint>
#include <string>
#include <vector>

#include "env/config.h"
#include "learn/model_config.h"

namespace hexnav::learn {

// Every setting of a run; defaults are Table 4 and DESIGN section 5.
struct TrainConfig {
  EncoderKind encoder = EncoderKind::hex_pma;
  ModelSize size = ModelSize::paper;
  std::string device = "cpu";   // "cpu" or "cuda"
  uint64_t seed = 0;            // training seed: network initialisation, env streams, replay sampling

  // environment
  int32_t envs = 64;            // B
  std::string regime = "unbounded";
  std::vector<std::string> generators = {"forest", "ruins"};
  std::string budget = "complex";
  int32_t pool_size = 4096;     // unbounded
  int32_t refresh_steps = 64;   // unbounded
  int32_t bounded_seeds = 1000; // bounded
  int32_t t_max = 256;
  float fixed_difficulty = -1;  // < 0: the curriculum
  float no_sight_probability = 0.5f;  // the reset sampler's line-of-sight coin, times t
  int32_t num_threads = 0;      // CPU backend threads, 0 = all cores

  // SAC (Table 4)
  int64_t steps = 2000000;             // environment steps (transitions) in all
  int64_t batch = 64;                  // transitions per update
  double updates_per_transition = 1.0; // replay ratio = batch * this; at most kMaxUpdatesPerTransition
  int64_t replay = 200000;             // transitions held
  int64_t warmup = 10000;              // transitions of uniform actions before the first update
  double actor_lr = 2e-4, critic_lr = 2e-4, alpha_lr = 2e-4;
  double initial_alpha = 1e-4, target_entropy = 0.03, tau = 0.005;
  double discount_start = 0.975, discount_end = 0.99;  // linear over discount_steps, applied at update time
  int64_t discount_steps = 2000000;  // the schedule's length in environment steps (not the run's: pieces agree)
  double hindsight_fraction = 0;  // share of sampled transitions relabelled with a goal the episode reached
                                  // later (HER's "future"; learn/hindsight.h); 0 = none, as the paper
  int32_t n_step = 1;  // transitions per target before it bootstraps (learn/n_step.h); 1 = one-step, as the paper

  // run folder
  std::string out;                // the run folder
  int64_t log_every = 10000;      // environment steps between metrics rows
  int64_t checkpoint_every = 100000;
  int32_t keep_checkpoints = 3;
  bool progress = true;           // a progress line on stderr
  bool zero_geometry = false;  // control runs: the encoders see no geometry (zero_geometry in encoder.h)

  // speed (the same learning; issue 18)
  bool cuda_graph = true;         // CUDA, one process: each update replayed as a captured graph (HEX-PMA:
                                  // packed tokens in a fixed pool; other encoders: dense slots); false, or
                                  // on the CPU: eager, the encoders on occupied slots only
  int64_t token_capacity = 192;   // HEX-PMA's graphed update: triangle tokens per observation its batch pools
                                  // (ModelConfig::update_token_capacity); a batch with more drops its lowest
                                  // ranks, counted in metrics.csv's dropped_triangles. Forest+ruins hold
                                  // about 136 (perf/RESULTS.md lists every family's)
  bool fewer_passes = false;      // SacConfig::fewer_passes: the actor and temperature losses reuse the critic
                                  // loss's encoding and the actor loss's log pi (two encoder passes fewer)
  bool overlap_actor = false;     // SacConfig::overlap_actor (needs fewer_passes): the actor loss reads the
                                  // critic from before its step, and runs beside the critic's backward pass
  std::string precision = "fp32"; // CUDA networks' matrix maths: "fp32", "tf32" (TensorFloat-32 GEMMs and
                                  // convolutions) or "bf16" (the networks' forward passes under bfloat16
                                  // autocast; float32 weights, optimiser and losses; LibTorch 2.x); the
                                  // simulator and observations are float32 either way
};

// The `small` size's budgets (DESIGN section 5): batch 32, replay 20k,
// warm-up 1k, a token pool of 64, and the observation dimensions of
// model_config(small).
TrainConfig small_train_config(TrainConfig base);

// The environment configuration of a run (its observation kind and sizes
// follow the encoder and model size).
EnvConfig env_config_of(const TrainConfig& config);

// The longest n-step return a run may ask for.
constexpr int32_t kMaxNStep = 64;
// The most updates one environment step may ask for (updates_per_transition).
constexpr double kMaxUpdatesPerTransition = 1024;

// Checks every setting; throws hexnav::Error naming the first bad one.
void validate(const TrainConfig& config);

// JSON of a configuration, and back (unknown keys are an error naming them).
std::string train_config_json(const TrainConfig& config);
TrainConfig train_config_from_json(const std::string& json, TrainConfig base = {});

}  // namespace hexnav::learn
