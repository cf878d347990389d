#pragma once
// Soft actor-critic over one encoder kind (DESIGN section 5, Table 4): a
// tanh-squashed Gaussian actor with its own encoder, twin critics sharing one
// encoder, Polyak-averaged target critics (encoder included) and a learned
// temperature. The losses are free functions in the order and with the
// names of CleanRL's sac_continuous_action.py; SacAgent::update runs them.
#include <cstdint>
#include <functional>
#include <memory>
#include <utility>

#include <ATen/core/Generator.h>
#include <torch/nn/module.h>
#include <torch/nn/modules/linear.h>
#include <torch/nn/pimpl.h>
#include <torch/serialize/archive.h>

#include "learn/device_adam.h"
#include "learn/encoder.h"
#include "learn/mlp.h"
#include "learn/model_config.h"

namespace hexnav::learn {

// ---------------------------------------------------------------- maths

// The policy's log-std range (CleanRL's LOG_STD_MIN / LOG_STD_MAX).
constexpr double kLogStdMin = -5.0;
constexpr double kLogStdMax = 2.0;

// raw [N, A] -> log-std in [kLogStdMin, kLogStdMax]: min + (max - min) (tanh(raw) + 1) / 2.
torch::Tensor squash_log_std(const torch::Tensor& raw);

// An action drawn from the tanh-squashed Gaussian.
struct PolicySample {
  torch::Tensor action;       // [N, A] tanh(mean + std * noise), in (-1, 1)
  torch::Tensor log_prob;     // [N] log pi(action): Gaussian log-density of u minus sum log(1 - tanh(u)^2 + 1e-6)
  torch::Tensor mean_action;  // [N, A] tanh(mean), the deterministic action
};

// mean, log_std, noise [N, A] (noise ~ N(0, 1)) -> the reparameterised sample
// u = mean + exp(log_std) noise, a = tanh(u), with the log-probability
// correction log(1 - tanh(u)^2 + 1e-6). Differentiable in mean and log_std.
PolicySample squashed_gaussian_sample(const torch::Tensor& mean, const torch::Tensor& log_std,
                                      const torch::Tensor& noise);

// The soft Bellman target r + discount (1 - terminated) (min(Q1', Q2') - alpha log pi').
//   reward, terminated [N] (terminated 1 = no bootstrap), next_q1, next_q2,
//   next_log_pi [N], alpha 0-d, discount 0-d or [N] tensors -> [N]. Call under no_grad.
torch::Tensor soft_q_target(const torch::Tensor& reward, const torch::Tensor& terminated, const torch::Tensor& discount,
                            const torch::Tensor& next_q1, const torch::Tensor& next_q2, const torch::Tensor& alpha,
                            const torch::Tensor& next_log_pi);

// qf_loss = mse(Q1, y) + mse(Q2, y); q1, q2, target [N] -> 0-d.
torch::Tensor critic_loss(const torch::Tensor& q1, const torch::Tensor& q2, const torch::Tensor& target);

// actor_loss = mean(alpha log pi - min(Q1(s, pi), Q2(s, pi))); log_pi, q1_pi, q2_pi [N], alpha 0-d -> 0-d.
torch::Tensor actor_loss(const torch::Tensor& log_pi, const torch::Tensor& q1_pi, const torch::Tensor& q2_pi,
                         const torch::Tensor& alpha);

// alpha_loss = -mean(exp(log_alpha) (log_pi + target_entropy)), log_pi detached; log_alpha 0-d, log_pi [N] -> 0-d.
torch::Tensor temperature_loss(const torch::Tensor& log_alpha, const torch::Tensor& log_pi, double target_entropy);

// target <- (1 - tau) target + tau online, parameter by parameter (no_grad).
void polyak_update(const std::vector<torch::Tensor>& target, const std::vector<torch::Tensor>& online, double tau);

// ---------------------------------------------------------------- modules

// Policy head: MLP of policy_layers at policy_width on h, then Linear -> mean
// and Linear -> raw log-std (squashed by squash_log_std).
class PolicyHeadImpl : public torch::nn::Module {
 public:
  PolicyHeadImpl(const ModelConfig& config, int64_t h_width, Activation act);
  // h [N, h_width] -> (mean [N, A], log_std [N, A] in [-5, 2]).
  std::pair<torch::Tensor, torch::Tensor> forward(const torch::Tensor& h);

 private:
  Mlp m_mlp{nullptr};
  torch::nn::Linear m_mean{nullptr};
  torch::nn::Linear m_log_std{nullptr};
};
TORCH_MODULE(PolicyHead);

// One Q head: action encoder (MLP on a), mixing MLP on [h, enc(a)], Linear -> Q.
class QHeadImpl : public torch::nn::Module {
 public:
  QHeadImpl(const ModelConfig& config, int64_t h_width, Activation act);
  // h [N, h_width], action [N, A] -> Q [N].
  torch::Tensor forward(const torch::Tensor& h, const torch::Tensor& action);

 private:
  Mlp m_action_encoder{nullptr};
  Mlp m_mixing{nullptr};
  torch::nn::Linear m_q{nullptr};
};
TORCH_MODULE(QHead);

// The actor: its own encoder and the policy head (SiLU).
class ActorImpl : public torch::nn::Module {
 public:
  ActorImpl(EncoderKind kind, const ModelConfig& config);
  // obs -> (mean [N, A], log_std [N, A]).
  std::pair<torch::Tensor, torch::Tensor> forward(const ObsBatch& obs);
  // obs, noise [N, A] ~ N(0, 1) -> the squashed sample.
  PolicySample sample(const ObsBatch& obs, const torch::Tensor& noise);

  std::shared_ptr<Encoder> encoder;
  PolicyHead head{nullptr};
};
TORCH_MODULE(Actor);

// Twin critics sharing one encoder (ReLU for the TRANSFORMER, SiLU otherwise).
class CriticImpl : public torch::nn::Module {
 public:
  CriticImpl(EncoderKind kind, const ModelConfig& config);
  // obs, action [N, A] -> (Q1 [N], Q2 [N]).
  std::pair<torch::Tensor, torch::Tensor> forward(const ObsBatch& obs, const torch::Tensor& action);
  // The heads alone on an encoding h [N, h_width] -> (Q1 [N], Q2 [N]).
  std::pair<torch::Tensor, torch::Tensor> heads(const torch::Tensor& h, const torch::Tensor& action);

  std::shared_ptr<Encoder> encoder;
  QHead q1{nullptr};
  QHead q2{nullptr};
};
TORCH_MODULE(Critic);

// The activation of an agent's critic for `kind` (Table 5).
Activation critic_activation(EncoderKind kind);

// ---------------------------------------------------------------- agent

// SAC settings; defaults are Table 4.
// The largest batch whose update runs its no-grad pieces on CUDA side
// streams (learn/branches.h).
constexpr int64_t kParallelBranchesMaxBatch = 256;

struct SacConfig {
  double actor_lr = 2e-4;        // Adam learning rate of the actor (encoder and head)
  double critic_lr = 2e-4;       // Adam learning rate of the twin critics (shared encoder and heads)
  double alpha_lr = 2e-4;        // Adam learning rate of log alpha
  double initial_alpha = 1e-4;   // the temperature at the start; log_alpha starts at log(initial_alpha)
  double target_entropy = 0.03;  // the temperature loss drives the policy's entropy toward this (nats)
  double tau = 0.005;            // Polyak factor of the target critics
  uint64_t seed = 0;             // seed of the policy's sampling generator (CPU: a private generator;
                                 // CUDA: the device's default generator, which a CUDA graph registers)
  bool bf16 = false;             // the networks' forward passes under CUDA bfloat16 autocast (learn/autocast.h);
                                 // losses, gradients' bookkeeping, Adam and the weights stay float32
  bool fewer_passes = false;     // two encoder passes fewer an update: the actor loss reads the critics'
                                 // encoding of x from the critic loss's pass (before the critic step), and
                                 // the temperature loss the actor loss's log pi (before the actor step);
                                 // off: CleanRL's order, each on the updated network (runtime/learn/README.md)
  bool overlap_actor = false;    // with fewer_passes: the actor loss reads the critic from before its step
                                 // (heads too), so on CUDA the actor's forward and backward passes run beside
                                 // the critic's backward pass (learn/branches.h); off: the stepped heads
};

// One sampled batch of transitions.
struct Batch {
  ObsBatch obs;             // observations of x
  torch::Tensor action;     // [N, A] float32 in [-1, 1]
  torch::Tensor reward;     // [N] float32
  ObsBatch next_obs;        // observations of x' (a truncated transition: the final state's)
  torch::Tensor terminated; // [N] float32 or uint8; 1 = no bootstrap (success or collision)
  torch::Tensor discount;   // float32 on the batch's device, 0-d (gamma of this update) or [N] (each row's
                            // bootstrap factor: gamma^m for an m-step return, learn/n_step.h); the schedule
                            // is the caller's; a tensor, so that a captured update reads each replay's value
};

// What one update measured, as 0-d tensors on the agent's device (no host
// read inside update: the caller reads them at its logging interval).
struct UpdateStats {
  torch::Tensor critic_loss;       // mse(Q1, y) + mse(Q2, y)
  torch::Tensor actor_loss;        // mean(alpha log pi - min Q)
  torch::Tensor temperature_loss;  // -mean(alpha (log pi + target entropy)), log pi of the updated actor
  torch::Tensor alpha;             // exp(log_alpha) used in this update's losses
  torch::Tensor entropy;           // -mean(log pi) of the actor step's sample
  torch::Tensor q1;                // mean Q1(s, a) of the batch
  torch::Tensor q2;                // mean Q2(s, a) of the batch
  torch::Tensor dropped_triangles; // occupied triangle slots of x and x' that HEX-PMA's token pool
                                   // (ModelConfig::update_token_capacity) had no room for; 0 otherwise
};

// The three [N, A] standard normal draws of one update, in the order the
// update uses them: the sample at x' (critic target), the actor step's
// sample, the temperature step's fresh sample.
struct UpdateNoise {
  torch::Tensor next, actor, temperature;
};

class SacAgent {
 public:
  // Builds the networks (parameters initialised from LibTorch's default
  // generator: seed it first for a reproducible agent), the target critic as
  // a copy of the critic, log_alpha and the three Adam optimisers (DeviceAdam:
  // step counts on the device, so update() is capturable), on `device`.
  SacAgent(EncoderKind kind, const ModelConfig& model, const SacConfig& sac, torch::Device device);

  // One SAC update, in CleanRL's order: critic step (target from the actor's
  // sample at x' and the target critics), actor step, temperature step (on a
  // fresh no-grad sample of the updated actor), Polyak update of the target
  // critics. Draws its UpdateNoise from generator() (draw_noise).
  // Checks the batch's shapes (check_obs_batch; c10::Error naming the field).
  UpdateStats update(const Batch& batch);
  // The same update with the noise given. No host reads, no random draws and
  // no value-dependent shapes (dense slots, or HEX-PMA's packed tokens with
  // ModelConfig::update_token_capacity set): on CUDA it
  // is captured in a CUDA graph and replayed (GraphedUpdate), with batch and
  // noise tensors that stay in place.
  UpdateStats update(const Batch& batch, const UpdateNoise& noise);
  // The noise of one update of N rows, from generator().
  UpdateNoise draw_noise(int64_t rows);

  // Called with each optimiser's flat gradient buffer [P] between its
  // backward and its step (critic, actor, temperature, in that order): the
  // place for a multi-GPU all-reduce (sum, then divide by the world size),
  // done in place. Empty: nothing is called.
  void set_gradient_reducer(std::function<void(torch::Tensor& flat_gradients)> reducer) {
    m_reduce_gradients = std::move(reducer);
  }

  // Called at the end of each phase of update() with its name: "target",
  // "critic_forward", "critic_backward", "critic_reduce", "critic_step",
  // "actor_forward", "actor_backward", "actor_reduce", "actor_step",
  // "temperature", "polyak" (the profile's CUDA events go here; perf/
  // bench_learn.cpp). Empty: nothing is called. Not while capturing.
  void set_phase_marker(std::function<void(const char* phase)> marker) { m_phase_marker = std::move(marker); }

  // The policy's action [N, A] for obs, without gradients: tanh(mean) when
  // deterministic (evaluation), else a sample from the agent's generator.
  torch::Tensor act(const ObsBatch& obs, bool deterministic);

  // The whole agent state: networks, target, log_alpha, the optimisers (step
  // counts and moments) and the sampling generator. load restores into this
  // agent (built with the same kind and configs) so that the next update is
  // bit-identical to one of the agent that was saved.
  void save(torch::serialize::OutputArchive& archive);
  void load(torch::serialize::InputArchive& archive);

  // Whether update() pools HEX-PMA's tokens (ModelConfig::update_token_capacity
  // > 0, packed slots): static shapes, and UpdateStats::dropped_triangles counts.
  bool pools_tokens() const {
    return m_kind == EncoderKind::hex_pma && m_model.pack_slots && m_model.update_token_capacity > 0;
  }
  EncoderKind kind() const { return m_kind; }
  const ModelConfig& model_config() const { return m_model; }
  const SacConfig& sac_config() const { return m_sac; }
  torch::Device device() const { return m_device; }
  Actor& actor() { return m_actor; }
  Critic& critic() { return m_critic; }
  Critic& target_critic() { return m_target_critic; }
  torch::Tensor& log_alpha() { return m_log_alpha; }  // 0-d, requires grad
  at::Generator& generator() { return m_generator; }
  DeviceAdam& actor_optimizer() { return *m_actor_optimizer; }
  DeviceAdam& critic_optimizer() { return *m_critic_optimizer; }
  DeviceAdam& alpha_optimizer() { return *m_alpha_optimizer; }

 private:
  torch::Tensor standard_normal(int64_t rows);  // [rows, A] from m_generator
  torch::Tensor dropped_triangles(const Batch& batch) const;  // UpdateStats::dropped_triangles, 0-d float32
  void adopt_target_parameters();  // the target critic's parameters into m_target_flat
  void mark(const char* phase);
  void reduce_gradients(DeviceAdam& optimizer);

  EncoderKind m_kind;
  ModelConfig m_model;
  SacConfig m_sac;
  torch::Device m_device;
  Actor m_actor{nullptr};
  Critic m_critic{nullptr};
  Critic m_target_critic{nullptr};
  torch::Tensor m_log_alpha;  // 0-d
  at::Generator m_generator;
  std::unique_ptr<DeviceAdam> m_actor_optimizer;   // actor: encoder and policy head
  std::unique_ptr<DeviceAdam> m_critic_optimizer;  // critic: shared encoder and both Q heads
  std::unique_ptr<DeviceAdam> m_alpha_optimizer;   // [log_alpha]
  std::function<void(torch::Tensor&)> m_reduce_gradients;
  std::function<void(const char*)> m_phase_marker;
  torch::Tensor m_target_flat;  // [P] the target critic's parameters, laid out as the critic optimiser's
};

}  // namespace hexnav::learn
