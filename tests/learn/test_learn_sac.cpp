#include "learn_test_util.h"

#include "learn/graphed_update.h"

#include <cmath>
#include <memory>
#include <sstream>

using namespace hexnav::learn;

namespace {

Batch random_batch(EncoderKind kind, const ModelConfig& c, int64_t N, double discount = 0.98) {
  Batch b;
  b.obs = test::random_obs(kind, c, N);
  b.next_obs = test::random_obs(kind, c, N);
  b.action = torch::rand({N, c.action_dim}) * 2.0 - 1.0;
  b.reward = torch::randn({N});
  b.terminated = (torch::rand({N}) < 0.3).to(torch::kFloat32);
  b.discount = torch::tensor(discount);
  return b;
}

torch::Tensor& parameter(torch::nn::Module& m, const std::string& name) {
  torch::Tensor* p = m.named_parameters().find(name);
  REQUIRE(p != nullptr);
  return *p;
}

void set_parameter(torch::nn::Module& m, const std::string& name, double value) {
  torch::NoGradGuard no_grad;
  parameter(m, name).fill_(value);
}

// log pi of tanh(mean + exp(log_std) noise), by hand in double.
double hand_log_prob(const double mean[2], const double log_std[2], const double noise[2]) {
  double lp = 0.0;
  for (int j = 0; j < 2; ++j) {
    const double u = mean[j] + std::exp(log_std[j]) * noise[j];
    const double a = std::tanh(u);
    lp += -0.5 * noise[j] * noise[j] - log_std[j] - 0.5 * std::log(2.0 * 3.14159265358979323846) - std::log(1.0 - a * a + 1e-6);
  }
  return lp;
}

std::vector<torch::Tensor> all_tensors(SacAgent& agent) {
  std::vector<torch::Tensor> out;
  for (auto& p : agent.actor()->parameters()) out.push_back(p.detach().clone());
  for (auto& p : agent.critic()->parameters()) out.push_back(p.detach().clone());
  for (auto& p : agent.target_critic()->parameters()) out.push_back(p.detach().clone());
  out.push_back(agent.log_alpha().detach().clone());
  return out;
}

// Two agents of settings `first` and `second` and a third of the defaults
// that is never updated (the state their losses start from), all from one
// initialisation (`seed`), and a batch of N with its noise (`batch_seed`).
struct SameStart {
  std::unique_ptr<SacAgent> first, second, before;
  Batch batch;
  UpdateNoise noise;
};

SameStart same_start(EncoderKind kind, const ModelConfig& c, const SacConfig& first, const SacConfig& second,
                     uint64_t seed, uint64_t batch_seed, int64_t N) {
  SameStart s;
  test::deterministic_setup(seed);
  s.first = std::make_unique<SacAgent>(kind, c, first, torch::kCPU);
  test::deterministic_setup(seed);
  s.second = std::make_unique<SacAgent>(kind, c, second, torch::kCPU);
  test::deterministic_setup(seed);
  s.before = std::make_unique<SacAgent>(kind, c, SacConfig{}, torch::kCPU);
  torch::manual_seed(batch_seed);
  s.batch = random_batch(kind, c, N);
  s.noise = s.before->draw_noise(N);
  return s;
}

}  // namespace

TEST_CASE("the SAC loss functions give the hand-computed values") {
  torch::Tensor reward = torch::tensor({1.0f, -0.5f}), terminated = torch::tensor({0.0f, 1.0f});
  torch::Tensor nq1 = torch::tensor({2.0f, 3.0f}), nq2 = torch::tensor({1.5f, 4.0f});
  torch::Tensor alpha = torch::tensor(0.1f), next_log_pi = torch::tensor({-1.0f, 2.0f});
  // y = r + gamma (1 - d) (min(Q1', Q2') - alpha log pi')
  torch::Tensor y = soft_q_target(reward, terminated, torch::tensor(0.9), nq1, nq2, alpha, next_log_pi);
  CHECK(y[0].item<double>() == Approx(1.0 + 0.9 * (1.5 + 0.1)));
  CHECK(y[1].item<double>() == Approx(-0.5));  // terminated: no bootstrap

  torch::Tensor q1 = torch::tensor({2.0f, 0.0f}), q2 = torch::tensor({3.0f, -1.0f});
  torch::Tensor target = torch::tensor({1.0f, 1.0f});
  // ((2-1)^2 + (0-1)^2)/2 + ((3-1)^2 + (-1-1)^2)/2 = 1 + 4
  CHECK(critic_loss(q1, q2, target).item<double>() == Approx(5.0));
  // mean(alpha log pi - min(Q1, Q2)) = mean(0.1 * -1 - 2, 0.1 * 2 - (-1)) = (-2.1 + 1.2) / 2
  CHECK(actor_loss(next_log_pi, q1, q2, alpha).item<double>() == Approx(-0.45));
  // -mean(exp(log alpha) (log pi + 0.03)) with alpha = 0.5
  torch::Tensor log_alpha = torch::tensor(std::log(0.5f), torch::requires_grad());
  torch::Tensor t_loss = temperature_loss(log_alpha, next_log_pi, 0.03);
  CHECK(t_loss.item<double>() == Approx(-0.5 * ((-1.0 + 0.03) + (2.0 + 0.03)) / 2.0));
  t_loss.backward();
  CHECK(log_alpha.grad().item<double>() == Approx(t_loss.item<double>()));  // d/dlog a of -a c = -a c

  // The squashed Gaussian and its log-std range.
  torch::Tensor mean = torch::tensor({{0.3f, -0.2f}}), raw = torch::tensor({{0.1f, -0.4f}});
  torch::Tensor noise = torch::tensor({{0.7f, -1.1f}});
  torch::Tensor log_std = squash_log_std(raw);
  const double ls[2] = {-5.0 + 3.5 * (std::tanh(0.1) + 1.0), -5.0 + 3.5 * (std::tanh(-0.4) + 1.0)};
  CHECK(log_std[0][0].item<double>() == Approx(ls[0]));
  CHECK(log_std[0][1].item<double>() == Approx(ls[1]));
  CHECK(squash_log_std(torch::tensor({-100.0f, 100.0f}))[0].item<double>() == Approx(-5.0));
  CHECK(squash_log_std(torch::tensor({-100.0f, 100.0f}))[1].item<double>() == Approx(2.0));
  PolicySample s = squashed_gaussian_sample(mean, log_std, noise);
  const double m[2] = {0.3, -0.2}, e[2] = {0.7, -1.1};
  CHECK(s.log_prob[0].item<double>() == Approx(hand_log_prob(m, ls, e)).epsilon(1e-5));
  CHECK(s.action[0][0].item<double>() == Approx(std::tanh(0.3 + std::exp(ls[0]) * 0.7)));
  CHECK(s.mean_action[0][1].item<double>() == Approx(std::tanh(-0.2)));
}

TEST_CASE("an update reports the losses computed by hand on a network whose heads are set by hand") {
  test::deterministic_setup(20);
  const ModelConfig c = model_config(ModelSize::small);
  SacConfig sc;
  sc.critic_lr = 0.0;  // Q stays known for the actor step
  sc.actor_lr = 0.0;   // and the policy for the temperature step's sample
  sc.seed = 7;
  SacAgent agent(EncoderKind::hex_pma, c, sc, torch::kCPU);
  // Policy: mean (0.3, -0.2), raw log-std (0.1, -0.4), whatever the observation.
  set_parameter(*agent.actor(), "head.mean.weight", 0.0);
  set_parameter(*agent.actor(), "head.log_std.weight", 0.0);
  {
    torch::NoGradGuard no_grad;
    parameter(*agent.actor(), "head.mean.bias").copy_(torch::tensor({0.3f, -0.2f}));
    parameter(*agent.actor(), "head.log_std.bias").copy_(torch::tensor({0.1f, -0.4f}));
  }
  // Q1 = 1.5, Q2 = 1.2; target Q1' = 0.7, Q2' = 0.9.
  const std::pair<const char*, double> q_values[] = {{"q1", 1.5}, {"q2", 1.2}};
  for (auto [name, value] : q_values) {
    set_parameter(*agent.critic(), std::string(name) + ".q.weight", 0.0);
    set_parameter(*agent.critic(), std::string(name) + ".q.bias", value);
  }
  set_parameter(*agent.target_critic(), "q1.q.weight", 0.0);
  set_parameter(*agent.target_critic(), "q1.q.bias", 0.7);
  set_parameter(*agent.target_critic(), "q2.q.weight", 0.0);
  set_parameter(*agent.target_critic(), "q2.q.bias", 0.9);

  const int64_t N = 6;
  Batch batch = random_batch(EncoderKind::hex_pma, c, N, 0.97);
  // The update draws the next-state noise, the actor step's, then the temperature step's.
  at::Generator replay = agent.generator().clone();
  torch::Tensor next_noise = torch::randn({N, 2}, replay), pi_noise = torch::randn({N, 2}, replay);
  torch::Tensor alpha_noise = torch::randn({N, 2}, replay);

  UpdateStats stats = agent.update(batch);

  const double alpha = 1e-4, gamma = 0.97, target_entropy = 0.03;
  const double m[2] = {0.3, -0.2};
  const double ls[2] = {-5.0 + 3.5 * (std::tanh(0.1) + 1.0), -5.0 + 3.5 * (std::tanh(-0.4) + 1.0)};
  double qf_loss1 = 0.0, qf_loss2 = 0.0, policy_loss = 0.0, alpha_loss = 0.0, log_pi_sum = 0.0;
  for (int64_t i = 0; i < N; ++i) {
    const double en[2] = {next_noise[i][0].item<double>(), next_noise[i][1].item<double>()};
    const double ep[2] = {pi_noise[i][0].item<double>(), pi_noise[i][1].item<double>()};
    const double ea[2] = {alpha_noise[i][0].item<double>(), alpha_noise[i][1].item<double>()};
    const double next_log_pi = hand_log_prob(m, ls, en), log_pi = hand_log_prob(m, ls, ep);
    const double fresh_log_pi = hand_log_prob(m, ls, ea);
    const double y = batch.reward[i].item<double>() +
                     gamma * (1.0 - batch.terminated[i].item<double>()) * (std::min(0.7, 0.9) - alpha * next_log_pi);
    qf_loss1 += (1.5 - y) * (1.5 - y) / N;
    qf_loss2 += (1.2 - y) * (1.2 - y) / N;
    policy_loss += (alpha * log_pi - std::min(1.5, 1.2)) / N;
    alpha_loss += -alpha * (fresh_log_pi + target_entropy) / N;
    log_pi_sum += log_pi;
  }
  // float32 networks against double by hand: relative 1e-5.
  CHECK(stats.alpha.item<double>() == Approx(alpha).epsilon(1e-6));
  CHECK(stats.critic_loss.item<double>() == Approx(qf_loss1 + qf_loss2).epsilon(1e-5));
  CHECK(stats.actor_loss.item<double>() == Approx(policy_loss).epsilon(1e-5));
  CHECK(stats.temperature_loss.item<double>() == Approx(alpha_loss).epsilon(1e-4));
  CHECK(stats.entropy.item<double>() == Approx(-log_pi_sum / N).epsilon(1e-5));
  CHECK(stats.q1.item<double>() == Approx(1.5));
  CHECK(stats.q2.item<double>() == Approx(1.2));
}

TEST_CASE("one update changes the parameters and moves the target critic by tau") {
  test::deterministic_setup(21);
  const ModelConfig c = model_config(ModelSize::small);
  SacAgent agent(EncoderKind::transformer, c, SacConfig{}, torch::kCPU);
  std::vector<torch::Tensor> actor0, critic0, target0;
  for (auto& p : agent.actor()->parameters()) actor0.push_back(p.detach().clone());
  for (auto& p : agent.critic()->parameters()) critic0.push_back(p.detach().clone());
  for (auto& p : agent.target_critic()->parameters()) target0.push_back(p.detach().clone());
  for (size_t i = 0; i < target0.size(); ++i) REQUIRE(torch::equal(target0[i], critic0[i]));
  const double log_alpha0 = agent.log_alpha().item<double>();
  CHECK(log_alpha0 == Approx(std::log(1e-4)));

  UpdateStats stats = agent.update(random_batch(EncoderKind::transformer, c, 8));
  for (const torch::Tensor* t : {&stats.critic_loss, &stats.actor_loss, &stats.temperature_loss, &stats.alpha,
                                 &stats.entropy, &stats.q1, &stats.q2}) {
    CHECK(t->dim() == 0);
    CHECK(std::isfinite(t->item<double>()));
  }

  auto changed = [](const std::vector<torch::Tensor>& before, const std::vector<torch::Tensor>& after) {
    size_t n = 0;
    for (size_t i = 0; i < before.size(); ++i) n += !torch::equal(before[i], after[i]);
    return n;
  };
  std::vector<torch::Tensor> actor1 = agent.actor()->parameters(), critic1 = agent.critic()->parameters(),
                             target1 = agent.target_critic()->parameters();
  CHECK(changed(actor0, actor1) == actor0.size());    // Adam moves every parameter with a gradient
  CHECK(changed(critic0, critic1) == critic0.size());
  CHECK(agent.log_alpha().item<double>() != log_alpha0);
  const double tau = SacConfig{}.tau;
  double worst = 0.0;
  for (size_t i = 0; i < target1.size(); ++i)
    worst = std::max(worst, test::max_abs_diff(target1[i], (1.0 - tau) * target0[i] + tau * critic1[i]));
  CHECK(worst < 1e-7);  // one float32 multiply-add per element, rounded differently at most by an ulp
  CHECK(changed(target0, target1) > 0);
}

TEST_CASE("fewer_passes: the actor loss reads the encoding from before the critic step, the temperature loss the "
          "actor loss's log pi; the critic step is unchanged") {
  const ModelConfig c = model_config(ModelSize::small);
  const int64_t N = 8;
  for (EncoderKind kind : {EncoderKind::hex_pma, EncoderKind::impoola}) {
    INFO(encoder_kind_name(kind));
    SacConfig fewer;
    fewer.fewer_passes = true;
    SameStart s = same_start(kind, c, fewer, SacConfig{}, 23, 5, N);
    SacAgent &reused = *s.first, &cleanrl = *s.second, &before = *s.before;
    const Batch& b = s.batch;
    const UpdateNoise& noise = s.noise;
    const UpdateStats r = reused.update(b, noise), d = cleanrl.update(b, noise);
    CHECK(torch::equal(r.critic_loss, d.critic_loss));
    CHECK(torch::equal(reused.critic_optimizer().flat_parameters(), cleanrl.critic_optimizer().flat_parameters()));
    // by hand: the actor before its step, the critics' heads after theirs on
    // the encoding from before it
    torch::NoGradGuard no_grad;
    const PolicySample pi = before.actor()->sample(b.obs, noise.actor);
    const torch::Tensor h_before = before.critic()->encoder->forward(b.obs);
    const torch::Tensor alpha = before.log_alpha().exp();
    auto [q1, q2] = reused.critic()->heads(h_before, pi.action);
    const double expected = actor_loss(pi.log_prob, q1, q2, alpha).item<double>();
    CHECK(r.actor_loss.item<double>() == Approx(expected).epsilon(1e-6));
    CHECK(d.actor_loss.item<double>() != Approx(expected).epsilon(1e-6));  // CleanRL's: the updated encoder's
    const double temperature =
        temperature_loss(before.log_alpha(), pi.log_prob, SacConfig{}.target_entropy).item<double>();
    CHECK(r.temperature_loss.item<double>() == Approx(temperature).epsilon(1e-6));
    CHECK(d.temperature_loss.item<double>() != Approx(temperature).epsilon(1e-6));  // a fresh sample's
  }
}

TEST_CASE("overlap_actor: the actor loss reads the critic from before its step, heads included; the critic and "
          "temperature steps are fewer_passes' own") {
  const ModelConfig c = model_config(ModelSize::small);
  const int64_t N = 8;
  for (EncoderKind kind : {EncoderKind::hex_pma, EncoderKind::impoola}) {
    INFO(encoder_kind_name(kind));
    SacConfig fewer;
    fewer.fewer_passes = true;
    SacConfig overlap = fewer;
    overlap.overlap_actor = true;
    SameStart s = same_start(kind, c, overlap, fewer, 24, 6, N);
    SacAgent &overlapped = *s.first, &reused = *s.second, &before = *s.before;
    const Batch& b = s.batch;
    const UpdateNoise& noise = s.noise;
    const UpdateStats o = overlapped.update(b, noise), r = reused.update(b, noise);
    CHECK(torch::equal(o.critic_loss, r.critic_loss));
    CHECK(torch::equal(overlapped.critic_optimizer().flat_parameters(), reused.critic_optimizer().flat_parameters()));
    CHECK(torch::equal(o.temperature_loss, r.temperature_loss));  // the actor loss's log pi, the same sample
    // by hand: the actor and the critic (encoder and heads) before their steps
    torch::NoGradGuard no_grad;
    const PolicySample pi = before.actor()->sample(b.obs, noise.actor);
    const torch::Tensor h_before = before.critic()->encoder->forward(b.obs);
    auto [q1, q2] = before.critic()->heads(h_before, pi.action);
    const double expected = actor_loss(pi.log_prob, q1, q2, before.log_alpha().exp()).item<double>();
    CHECK(o.actor_loss.item<double>() == Approx(expected).epsilon(1e-6));
    CHECK(r.actor_loss.item<double>() != Approx(expected).epsilon(1e-6));  // fewer_passes': the stepped heads
  }
  SacConfig alone;
  alone.overlap_actor = true;
  CHECK_THAT(test::torch_error_message([&] { SacAgent(EncoderKind::hex_pma, c, alone, torch::kCPU); }),
             Catch::Contains("overlap_actor needs fewer_passes"));
}

TEST_CASE("save, load and update give bit-identical parameters to an uninterrupted update") {
  for (EncoderKind kind : {EncoderKind::hex_attn, EncoderKind::impoola}) {
    test::deterministic_setup(22);
    const ModelConfig c = model_config(ModelSize::small);
    SacConfig sc;
    sc.seed = 3;
    SacAgent agent(kind, c, sc, torch::kCPU);
    Batch first = random_batch(kind, c, 4), second = random_batch(kind, c, 4);
    agent.update(first);
    agent.update(first);

    std::stringstream stream;
    {
      torch::serialize::OutputArchive archive;
      agent.save(archive);
      archive.save_to(stream);
    }
    torch::manual_seed(999);  // a differently initialised agent, with another sampling seed
    SacConfig other = sc;
    other.seed = 4;
    SacAgent resumed(kind, c, other, torch::kCPU);
    {
      torch::serialize::InputArchive archive;
      archive.load_from(stream);
      resumed.load(archive);
    }
    UpdateStats a = agent.update(second);
    UpdateStats b = resumed.update(second);
    INFO(encoder_kind_name(kind));
    CHECK(torch::equal(a.critic_loss, b.critic_loss));
    CHECK(torch::equal(a.actor_loss, b.actor_loss));
    std::vector<torch::Tensor> x = all_tensors(agent), y = all_tensors(resumed);
    REQUIRE(x.size() == y.size());
    size_t differ = 0;
    for (size_t i = 0; i < x.size(); ++i) differ += !torch::equal(x[i], y[i]);
    CHECK(differ == 0);
    CHECK(torch::equal(agent.act(first.obs, false), resumed.act(first.obs, false)));
  }
}

TEST_CASE("the deterministic action is tanh of the mean; sampled actions lie in (-1, 1)") {
  test::deterministic_setup(23);
  const ModelConfig c = model_config(ModelSize::small);
  SacAgent agent(EncoderKind::impala, c, SacConfig{}, torch::kCPU);
  ObsBatch obs = test::random_obs(EncoderKind::impala, c, 5);
  torch::Tensor det = agent.act(obs, true);
  torch::Tensor mean;
  {
    torch::NoGradGuard no_grad;
    mean = agent.actor()->forward(obs).first;
  }
  CHECK(torch::equal(det, torch::tanh(mean)));
  CHECK(torch::equal(det, agent.act(obs, true)));
  torch::Tensor sampled = agent.act(obs, false);
  CHECK(sampled.sizes() == c10::IntArrayRef({5, 2}));
  CHECK(sampled.abs().max().item<double>() < 1.0);
  CHECK(!torch::equal(sampled, agent.act(obs, false)));  // the generator advances
}

TEST_CASE("on a one-step bandit the deterministic action learns the rewarded action") {
  test::deterministic_setup(24);
  const ModelConfig c = model_config(ModelSize::small);
  SacConfig sc;
  sc.actor_lr = sc.critic_lr = 1e-3;  // faster than Table 4, so a few hundred updates suffice
  SacAgent agent(EncoderKind::hex_pma, c, sc, torch::kCPU);
  const torch::Tensor best = torch::tensor({0.5f, -0.3f});
  const int64_t N = 16;
  auto distance = [&](const ObsBatch& obs) {
    return (agent.act(obs, true) - best).norm(2, 1).mean().item<double>();
  };
  ObsBatch probe = test::random_obs(EncoderKind::hex_pma, c, N);
  const double before = distance(probe);
  for (int step = 0; step < 300; ++step) {
    Batch b;
    b.obs = test::random_obs(EncoderKind::hex_pma, c, N);
    b.next_obs = b.obs;
    b.action = torch::rand({N, 2}) * 2.0 - 1.0;  // uniform, as the warm-up's
    b.reward = -(b.action - best).pow(2).sum(1);  // best action: (0.5, -0.3)
    b.terminated = torch::ones({N});              // one step: no bootstrap
    b.discount = torch::tensor(0.99);
    agent.update(b);
  }
  const double after = distance(probe);
  std::cout << "bandit: mean |a - a*| " << before << " before, " << after << " after 300 updates\n";
  CHECK(after < 0.15);
  CHECK(after < 0.5 * before);
}

TEST_CASE("the gradient reducer sees each optimiser's flat gradients between backward and step") {
  test::deterministic_setup(25);
  const ModelConfig c = model_config(ModelSize::small);
  SacAgent agent(EncoderKind::transformer, c, SacConfig{}, torch::kCPU);
  std::vector<int64_t> sizes;
  agent.set_gradient_reducer([&](torch::Tensor& flat) {
    sizes.push_back(flat.numel());
    flat.zero_();  // a reducer that cancels every gradient: Adam then moves nothing
  });
  std::vector<torch::Tensor> before;
  for (auto& p : agent.actor()->parameters()) before.push_back(p.detach().clone());
  const double log_alpha = agent.log_alpha().item<double>();
  agent.update(random_batch(EncoderKind::transformer, c, 8));
  REQUIRE(sizes.size() == 3);
  CHECK(sizes[0] == agent.critic_optimizer().size());
  CHECK(sizes[1] == agent.actor_optimizer().size());
  CHECK(sizes[2] == 1);
  auto after = agent.actor()->parameters();
  for (size_t i = 0; i < before.size(); ++i) CHECK(torch::equal(before[i], after[i]));
  CHECK(agent.log_alpha().item<double>() == log_alpha);
}

TEST_CASE("a graphed update needs a CUDA LibTorch, a CUDA agent and dense slots: clear errors otherwise") {
  const ModelConfig c = model_config(ModelSize::small);
  test::deterministic_setup(35);
  SacAgent agent(EncoderKind::hex_pma, c, SacConfig{}, torch::kCPU);
  if (cuda_graphs_built()) {
    CHECK_THROWS_WITH(GraphedUpdate(agent), Catch::Contains("not on CUDA"));
  } else {
    CHECK_THROWS_WITH(GraphedUpdate(agent), Catch::Contains("LibTorch without CUDA"));
  }
}
