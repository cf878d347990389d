#include "learn/sac.h"

#include <cmath>
#include <tuple>

#include <ATen/CPUGeneratorImpl.h>
#include <torch/torch.h>

#include "learn/autocast.h"
#include "learn/branches.h"
#include "learn/packing.h"
#include "tensors/torch_tensors.h"

namespace hexnav::learn {

// ---------------------------------------------------------------- maths

namespace {

// A network's bfloat16 output (bf16 autocast) in float32 for the losses and
// sampling; any other type as it is (the saliency maps' float64 included).
torch::Tensor wide(const torch::Tensor& t) {
  return t.scalar_type() == torch::kBFloat16 ? t.to(torch::kFloat32) : t;
}

}  // namespace

torch::Tensor squash_log_std(const torch::Tensor& raw) {
  return kLogStdMin + 0.5 * (kLogStdMax - kLogStdMin) * (torch::tanh(raw) + 1.0);
}

PolicySample squashed_gaussian_sample(const torch::Tensor& mean, const torch::Tensor& log_std,
                                      const torch::Tensor& noise) {
  const double half_log_two_pi = 0.5 * std::log(2.0 * 3.14159265358979323846);
  torch::Tensor u = mean + log_std.exp() * noise;  // [N, A], reparameterised
  torch::Tensor action = torch::tanh(u);           // [N, A]
  // Normal(mean, std).log_prob(u) with (u - mean) / std = noise: the same
  // value and gradients as CleanRL's normal.log_prob(x_t).
  torch::Tensor gaussian = -0.5 * noise * noise - log_std - half_log_two_pi;  // [N, A]
  torch::Tensor log_prob = (gaussian - torch::log(1.0 - action * action + 1e-6)).sum(-1);  // [N]
  return {action, log_prob, torch::tanh(mean)};
}

torch::Tensor soft_q_target(const torch::Tensor& reward, const torch::Tensor& terminated, const torch::Tensor& discount,
                            const torch::Tensor& next_q1, const torch::Tensor& next_q2, const torch::Tensor& alpha,
                            const torch::Tensor& next_log_pi) {
  torch::Tensor min_qf_next_target = torch::min(next_q1, next_q2) - alpha * next_log_pi;       // [N]
  return reward + (1.0 - terminated.to(reward.scalar_type())) * discount * min_qf_next_target;  // [N]
}

torch::Tensor critic_loss(const torch::Tensor& q1, const torch::Tensor& q2, const torch::Tensor& target) {
  return torch::mse_loss(q1, target) + torch::mse_loss(q2, target);
}

torch::Tensor actor_loss(const torch::Tensor& log_pi, const torch::Tensor& q1_pi, const torch::Tensor& q2_pi,
                         const torch::Tensor& alpha) {
  return (alpha * log_pi - torch::min(q1_pi, q2_pi)).mean();
}

torch::Tensor temperature_loss(const torch::Tensor& log_alpha, const torch::Tensor& log_pi, double target_entropy) {
  return -(log_alpha.exp() * (log_pi.detach() + target_entropy)).mean();
}

void polyak_update(const std::vector<torch::Tensor>& target, const std::vector<torch::Tensor>& online, double tau) {
  TORCH_CHECK(target.size() == online.size(), "polyak_update: ", target.size(), " target tensors for ", online.size(),
              " online tensors");
  torch::NoGradGuard no_grad;
  // _foreach_mul_ + _foreach_add_ exist in LibTorch 1.13 and 2.11
  // (_foreach_lerp_ only in 2.11).
  at::_foreach_mul_(target, 1.0 - tau);
  at::_foreach_add_(target, online, tau);
}

// ---------------------------------------------------------------- modules

PolicyHeadImpl::PolicyHeadImpl(const ModelConfig& c, int64_t h_width, Activation act) {
  m_mlp = register_module("mlp", Mlp(h_width, c.policy_width, c.policy_layers, act));
  m_mean = register_module("mean", torch::nn::Linear(c.policy_width, c.action_dim));
  m_log_std = register_module("log_std", torch::nn::Linear(c.policy_width, c.action_dim));
}

std::pair<torch::Tensor, torch::Tensor> PolicyHeadImpl::forward(const torch::Tensor& h) {
  torch::Tensor x = m_mlp(h);                    // [N, policy_width]
  return {wide(linear(m_mean, x)), squash_log_std(wide(linear(m_log_std, x)))};  // [N, A], [N, A]
}

QHeadImpl::QHeadImpl(const ModelConfig& c, int64_t h_width, Activation act) {
  m_action_encoder =
      register_module("action_encoder", Mlp(c.action_dim, c.critic_action_width, c.critic_action_layers, act));
  m_mixing =
      register_module("mixing", Mlp(h_width + c.critic_action_width, c.critic_mix_width, c.critic_mix_layers, act));
  m_q = register_module("q", torch::nn::Linear(c.critic_mix_width, 1));
}

torch::Tensor QHeadImpl::forward(const torch::Tensor& h, const torch::Tensor& action) {
  torch::Tensor x = torch::cat({h, m_action_encoder(action)}, -1);  // [N, h_width + action width]
  return wide(linear(m_q, m_mixing(x))).squeeze(-1);                        // [N]
}

Activation critic_activation(EncoderKind kind) {
  return kind == EncoderKind::transformer ? Activation::relu : Activation::silu;
}

ActorImpl::ActorImpl(EncoderKind kind, const ModelConfig& c) {
  encoder = register_module("encoder", make_encoder(kind, c, Activation::silu));
  head = register_module("head", PolicyHead(c, encoder->output_width(), Activation::silu));
}

std::pair<torch::Tensor, torch::Tensor> ActorImpl::forward(const ObsBatch& obs) { return head(encoder->forward(obs)); }

PolicySample ActorImpl::sample(const ObsBatch& obs, const torch::Tensor& noise) {
  auto [mean, log_std] = forward(obs);
  return squashed_gaussian_sample(mean, log_std, noise);
}

CriticImpl::CriticImpl(EncoderKind kind, const ModelConfig& c) {
  const Activation act = critic_activation(kind);
  encoder = register_module("encoder", make_encoder(kind, c, act));
  q1 = register_module("q1", QHead(c, encoder->output_width(), act));
  q2 = register_module("q2", QHead(c, encoder->output_width(), act));
}

std::pair<torch::Tensor, torch::Tensor> CriticImpl::forward(const ObsBatch& obs, const torch::Tensor& action) {
  return heads(encoder->forward(obs), action);
}

std::pair<torch::Tensor, torch::Tensor> CriticImpl::heads(const torch::Tensor& h, const torch::Tensor& action) {
  return {q1(h, action), q2(h, action)};
}

// ---------------------------------------------------------------- agent

namespace {

// The twin Q heads' parameters (the critic's after its encoder's).
std::vector<torch::Tensor> heads_parameters(CriticImpl& critic) {
  std::vector<torch::Tensor> p = critic.q1->parameters(), q2 = critic.q2->parameters();
  p.insert(p.end(), q2.begin(), q2.end());
  return p;
}

// Parameters that take no gradient for the scope: autograd then skips
// their products' weight gradients.
class FrozenParameters {
 public:
  explicit FrozenParameters(std::vector<torch::Tensor> parameters) : m_parameters(std::move(parameters)) {
    for (torch::Tensor& p : m_parameters) {
      m_required.push_back(p.requires_grad());
      p.set_requires_grad(false);
    }
  }
  ~FrozenParameters() {
    for (size_t i = 0; i < m_parameters.size(); ++i) m_parameters[i].set_requires_grad(m_required[i]);
  }
  FrozenParameters(const FrozenParameters&) = delete;
  FrozenParameters& operator=(const FrozenParameters&) = delete;

 private:
  std::vector<torch::Tensor> m_parameters;
  std::vector<bool> m_required;
};

at::Generator make_sampling_generator(torch::Device device, uint64_t seed) {
  if (device.is_cpu()) return at::make_generator<at::CPUGeneratorImpl>(seed);
  // A CUDA graph replays random ops of the registered default generator.
  at::Generator gen = at::globalContext().defaultGenerator(device);
  std::lock_guard<std::mutex> lock(gen.mutex());
  gen.set_current_seed(seed);
  return gen;
}

void write_module(torch::serialize::OutputArchive& archive, const std::string& key, const torch::nn::Module& m) {
  torch::serialize::OutputArchive sub;
  m.save(sub);
  archive.write(key, sub);
}

void read_module(torch::serialize::InputArchive& archive, const std::string& key, torch::nn::Module& m) {
  torch::serialize::InputArchive sub;
  TORCH_CHECK(archive.try_read(key, sub), "SacAgent::load: the archive has no '", key, "'");
  m.load(sub);
}

void write_optimizer(torch::serialize::OutputArchive& archive, const std::string& key, const DeviceAdam& opt) {
  torch::serialize::OutputArchive sub;
  opt.save(sub);
  archive.write(key, sub);
}

void read_optimizer(torch::serialize::InputArchive& archive, const std::string& key, DeviceAdam& opt) {
  torch::serialize::InputArchive sub;
  TORCH_CHECK(archive.try_read(key, sub), "SacAgent::load: the archive has no '", key, "'");
  opt.load(sub);
}

}  // namespace

SacAgent::SacAgent(EncoderKind kind, const ModelConfig& model, const SacConfig& sac, torch::Device device)
    : m_kind(kind), m_model(model), m_sac(sac), m_device(concrete_device(device)) {
  validate(model);
  m_actor = Actor(kind, model);
  m_critic = Critic(kind, model);
  m_target_critic = Critic(kind, model);
  m_actor->to(device);
  m_critic->to(device);
  m_target_critic->to(device);
  {
    torch::NoGradGuard no_grad;
    auto target = m_target_critic->parameters(), online = m_critic->parameters();
    for (size_t i = 0; i < target.size(); ++i) target[i].copy_(online[i]);
  }
  for (auto& p : m_target_critic->parameters()) p.set_requires_grad(false);

  TORCH_CHECK(!sac.overlap_actor || sac.fewer_passes,
              "SacConfig.overlap_actor needs fewer_passes: the actor loss reads the critic loss's encoding of x");
  TORCH_CHECK(!sac.bf16 || (m_device.is_cuda() && bf16_autocast_available()),
              "SacConfig.bf16 (precision \"bf16\") needs a CUDA device and LibTorch 2.x; this agent is on ", m_device,
              bf16_autocast_available() ? "" : " with LibTorch 1.x");
  m_log_alpha = torch::full({}, std::log(sac.initial_alpha), torch::TensorOptions().device(device)).requires_grad_(true);
  m_generator = make_sampling_generator(device, sac.seed);
  m_actor_optimizer = std::make_unique<DeviceAdam>(m_actor->parameters(), sac.actor_lr);
  m_critic_optimizer = std::make_unique<DeviceAdam>(m_critic->parameters(), sac.critic_lr);
  m_alpha_optimizer = std::make_unique<DeviceAdam>(std::vector<torch::Tensor>{m_log_alpha}, sac.alpha_lr);
  m_target_flat = torch::zeros({m_critic_optimizer->size()}, torch::TensorOptions().device(m_device));
  adopt_target_parameters();
}

void SacAgent::adopt_target_parameters() {
  std::vector<torch::Tensor> target = m_target_critic->parameters();
  flatten_parameters(target, m_target_flat);
}

void SacAgent::mark(const char* phase) {
  if (m_phase_marker) m_phase_marker(phase);
}

torch::Tensor SacAgent::standard_normal(int64_t rows) {
  return torch::randn({rows, m_model.action_dim}, m_generator, torch::TensorOptions().device(m_device));
}

void SacAgent::reduce_gradients(DeviceAdam& optimizer) {
  if (m_reduce_gradients) m_reduce_gradients(optimizer.gather_gradients());
}

torch::Tensor SacAgent::dropped_triangles(const Batch& batch) const {
  const int64_t per_observation = m_model.update_token_capacity;
  if (!pools_tokens()) return torch::zeros({}, torch::TensorOptions().device(m_device).dtype(torch::kFloat32));
  torch::Tensor dropped = torch::zeros({}, torch::TensorOptions().device(m_device).dtype(torch::kInt64));
  for (const ObsBatch* o : {&batch.obs, &batch.next_obs})
    dropped = dropped + dropped_slots(o->tri_mask.to(torch::kBool), o->batch_size() * per_observation);
  return dropped.to(torch::kFloat32);
}

UpdateNoise SacAgent::draw_noise(int64_t rows) {
  UpdateNoise noise;
  noise.next = standard_normal(rows);
  noise.actor = standard_normal(rows);
  noise.temperature = standard_normal(rows);
  return noise;
}

UpdateStats SacAgent::update(const Batch& batch) {
  TORCH_CHECK(batch.action.dim() == 2, "Batch.action has shape ", batch.action.sizes(), ", expected [N, ",
              m_model.action_dim, "]");
  return update(batch, draw_noise(batch.action.size(0)));
}

UpdateStats SacAgent::update(const Batch& batch, const UpdateNoise& noise) {
  const int64_t N = batch.action.size(0);
  TORCH_CHECK(batch.action.dim() == 2 && batch.action.size(1) == m_model.action_dim, "Batch.action has shape ",
              batch.action.sizes(), ", expected [N, ", m_model.action_dim, "]");
  TORCH_CHECK(batch.reward.sizes() == c10::IntArrayRef({N}), "Batch.reward has shape ", batch.reward.sizes(),
              ", expected [", N, "]");
  TORCH_CHECK(batch.terminated.sizes() == c10::IntArrayRef({N}), "Batch.terminated has shape ",
              batch.terminated.sizes(), ", expected [", N, "]");
  TORCH_CHECK(batch.discount.defined() && (batch.discount.dim() == 0 || batch.discount.sizes() == c10::IntArrayRef({N})),
              "Batch.discount has shape ", batch.discount.defined() ? batch.discount.sizes() : c10::IntArrayRef{},
              ", expected [] (one gamma) or [", N, "] (one a row)");
  for (const torch::Tensor* t : {&noise.next, &noise.actor, &noise.temperature}) {
    TORCH_CHECK(t->defined() && t->sizes() == c10::IntArrayRef({N, m_model.action_dim}), "UpdateNoise: a draw has shape ",
                t->defined() ? t->sizes() : c10::IntArrayRef{}, ", expected [", N, ", ", m_model.action_dim, "]");
  }
  check_obs_batch(batch.obs, m_kind, m_model);
  check_obs_batch(batch.next_obs, m_kind, m_model);
  TORCH_CHECK(batch.obs.batch_size() == N && batch.next_obs.batch_size() == N, "Batch: obs has ",
              batch.obs.batch_size(), " rows and next_obs ", batch.next_obs.batch_size(), " for ", N, " actions");
  // HEX-PMA's packed passes pool the batch's tokens at the update's capacity
  Batch pooled = batch;
  pooled.obs.tokens_per_observation = pooled.next_obs.tokens_per_observation = m_model.update_token_capacity;
  // packed once for the passes over each (before the branches fork from this stream)
  if (pools_tokens()) {
    for (ObsBatch* o : {&pooled.obs, &pooled.next_obs}) {
      const PackedTokens p = pack_tokens(o->E, o->tri_mask.to(torch::kBool), N * o->tokens_per_observation);
      o->packed_features = p.features;
      o->packed_offsets = p.offsets;
    }
  }
  const Batch& b = pooled;
  UpdateStats stats;
  stats.dropped_triangles = dropped_triangles(b);
  torch::Tensor alpha = m_log_alpha.exp().detach();  // 0-d
  stats.alpha = alpha;

  // Critic step. The target's two no-grad pieces (the actor's next action,
  // the target critics' encoding of x') run beside the critics' forward pass
  // on x: on CUDA three parallel branches of the captured graph, up to
  // kParallelBranchesMaxBatch rows. Larger batches fill the GPU from one
  // stream, and each side stream's blocks would stay cached apart from the
  // others' (an eager dense update at batch 1024 ran out of 80 GB).
  ParallelBranches branches(m_device, N <= kParallelBranchesMaxBatch);
  const std::vector<torch::Tensor> next = branches.run([&] {
    const Bf16Autocast autocast(m_sac.bf16, m_actor->parameters());
    PolicySample sample = m_actor->sample(b.next_obs, noise.next);
    return std::vector<torch::Tensor>{sample.action, sample.log_prob};
  });
  const std::vector<torch::Tensor> next_h = branches.run([&] {
    const Bf16Autocast autocast(m_sac.bf16, m_target_critic->encoder->parameters());
    return std::vector<torch::Tensor>{m_target_critic->encoder->forward(b.next_obs)};
  });
  // every backward pass runs outside autocast (the fused ops' backward
  // passes take their forward's types)
  torch::Tensor critic_h_before_step;  // [N, h_width]: the actor loss's under fewer_passes
  auto [qf1_a_values, qf2_a_values] = [&] {
    const Bf16Autocast autocast(m_sac.bf16, m_critic->parameters());
    critic_h_before_step = m_critic->encoder->forward(b.obs);
    return m_critic->heads(critic_h_before_step, b.action);
  }();
  branches.join();
  torch::Tensor next_q_value;  // [N]
  {
    torch::NoGradGuard no_grad;
    const Bf16Autocast autocast(m_sac.bf16, heads_parameters(*m_target_critic));
    auto [qf1_next_target, qf2_next_target] = m_target_critic->heads(next_h[0], next[0]);
    next_q_value = soft_q_target(b.reward, b.terminated, b.discount, qf1_next_target, qf2_next_target, alpha, next[1]);
  }
  mark("target");
  torch::Tensor qf_loss = critic_loss(qf1_a_values, qf2_a_values, next_q_value);
  mark("critic_forward");
  m_critic_optimizer->zero_grad();

  // The actor loss. The critic takes no gradient from it: only the action
  // path carries the actor's gradient. Under fewer_passes it reads the
  // critic loss's encoding of x; else the critic's encoding is a branch
  // beside the actor's forward pass. Returns pi.log_prob, its gradients
  // gathered for the actor's step.
  auto actor_pass = [&]() -> torch::Tensor {
    const std::vector<torch::Tensor> critic_h =
        m_sac.fewer_passes ? std::vector<torch::Tensor>{critic_h_before_step.detach()} : branches.run([&] {
          const Bf16Autocast autocast(m_sac.bf16, m_critic->encoder->parameters());
          return std::vector<torch::Tensor>{m_critic->encoder->forward(b.obs)};
        });
    PolicySample pi;
    torch::Tensor qf1_pi, qf2_pi;  // [N]
    {
      const Bf16Autocast autocast(m_sac.bf16, m_actor->parameters());
      pi = m_actor->sample(b.obs, noise.actor);
      if (!m_sac.fewer_passes) branches.join();
      const FrozenParameters frozen(heads_parameters(*m_critic));
      const Bf16Autocast heads_autocast(m_sac.bf16, heads_parameters(*m_critic));
      std::tie(qf1_pi, qf2_pi) = m_critic->heads(critic_h[0], pi.action);
    }
    torch::Tensor policy_loss = actor_loss(pi.log_prob, qf1_pi, qf2_pi, alpha);
    mark("actor_forward");
    m_actor_optimizer->zero_grad();
    policy_loss.backward();
    m_actor_optimizer->gather_gradients();
    mark("actor_backward");
    stats.actor_loss = policy_loss.detach();
    stats.entropy = -pi.log_prob.detach().mean();
    return pi.log_prob.detach();
  };

  // Critic step; under overlap_actor the actor's passes (on the critic from
  // before its step) are a branch beside the critic's backward pass, with
  // gradients: they run their own backward pass on the branch's stream.
  // Without side streams they follow the critic's backward pass, which has
  // freed its activations by then.
  torch::Tensor log_pi_actor;  // [N]
  if (m_sac.overlap_actor && branches.parallel()) {
    const std::vector<torch::Tensor> out = branches.run_with_grad([&] {
      return std::vector<torch::Tensor>{actor_pass(), stats.actor_loss, stats.entropy};
    });
    log_pi_actor = out[0], stats.actor_loss = out[1], stats.entropy = out[2];
  }
  qf_loss.backward();
  mark("critic_backward");
  if (m_sac.overlap_actor && !branches.parallel()) log_pi_actor = actor_pass();
  branches.join();
  reduce_gradients(*m_critic_optimizer);
  mark("critic_reduce");
  m_critic_optimizer->step();
  mark("critic_step");
  stats.critic_loss = qf_loss.detach();
  stats.q1 = qf1_a_values.detach().mean();
  stats.q2 = qf2_a_values.detach().mean();

  // Actor step (its passes here unless they ran beside the critic's).
  if (!m_sac.overlap_actor) log_pi_actor = actor_pass();
  reduce_gradients(*m_actor_optimizer);
  mark("actor_reduce");
  m_actor_optimizer->step();
  mark("actor_step");

  // Temperature step, on a fresh sample of the updated actor (as CleanRL),
  // or under fewer_passes on the actor loss's sample.
  torch::Tensor log_pi;
  if (m_sac.fewer_passes) {
    log_pi = log_pi_actor;
  } else {
    torch::NoGradGuard no_grad;
    const Bf16Autocast autocast(m_sac.bf16, m_actor->parameters());
    log_pi = m_actor->sample(b.obs, noise.temperature).log_prob;
  }
  torch::Tensor alpha_loss = temperature_loss(m_log_alpha, log_pi, m_sac.target_entropy);
  m_alpha_optimizer->zero_grad();
  alpha_loss.backward();
  reduce_gradients(*m_alpha_optimizer);
  m_alpha_optimizer->step();
  stats.temperature_loss = alpha_loss.detach();
  mark("temperature");

  // Target critics (encoder included), flat buffer to flat buffer.
  polyak_update({m_target_flat}, {m_critic_optimizer->flat_parameters()}, m_sac.tau);
  mark("polyak");
  return stats;
}

torch::Tensor SacAgent::act(const ObsBatch& obs, bool deterministic) {
  check_obs_batch(obs, m_kind, m_model);
  torch::NoGradGuard no_grad;
  const Bf16Autocast autocast(m_sac.bf16, m_actor->parameters());
  auto [mean, log_std] = m_actor->forward(obs);
  if (deterministic) return torch::tanh(mean);
  return squashed_gaussian_sample(mean, log_std, standard_normal(mean.size(0))).action;
}

void SacAgent::save(torch::serialize::OutputArchive& archive) {
  write_module(archive, "actor", *m_actor);
  write_module(archive, "critic", *m_critic);
  write_module(archive, "target_critic", *m_target_critic);
  archive.write("log_alpha", m_log_alpha.detach());
  write_optimizer(archive, "actor_optimizer", *m_actor_optimizer);
  write_optimizer(archive, "critic_optimizer", *m_critic_optimizer);
  write_optimizer(archive, "alpha_optimizer", *m_alpha_optimizer);
  archive.write("generator_state", m_generator.get_state());
}

void SacAgent::load(torch::serialize::InputArchive& archive) {
  // Module::load may give the parameters new storage: the optimisers take
  // the values back into their flat buffers.
  read_module(archive, "actor", *m_actor);
  read_module(archive, "critic", *m_critic);
  m_actor_optimizer->adopt_parameters();
  m_critic_optimizer->adopt_parameters();
  read_module(archive, "target_critic", *m_target_critic);
  adopt_target_parameters();
  torch::Tensor log_alpha;
  archive.read("log_alpha", log_alpha);
  {
    torch::NoGradGuard no_grad;
    m_log_alpha.copy_(log_alpha);
  }
  read_optimizer(archive, "actor_optimizer", *m_actor_optimizer);
  read_optimizer(archive, "critic_optimizer", *m_critic_optimizer);
  read_optimizer(archive, "alpha_optimizer", *m_alpha_optimizer);
  torch::Tensor state;
  archive.read("generator_state", state);
  std::lock_guard<std::mutex> lock(m_generator.mutex());
  m_generator.set_state(state.cpu());
}

}  // namespace hexnav::learn
