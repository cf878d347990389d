#include "learn_test_util.h"

#include <torch/cuda.h>

#include <filesystem>

#include <unistd.h>

#include "learn/autocast.h"
#include "learn/checkpoint_files.h"
#include "learn/graphed_policy.h"
#include "learn/graphed_update.h"
#include "learn/trainer.h"

#if defined(HEXNAV_LEARN_CUDA_GRAPHS)
#include <ATen/cuda/CUDAGraph.h>
#include <c10/cuda/CUDAGuard.h>
#include <c10/cuda/CUDAStream.h>

#endif

using namespace hexnav::learn;

namespace {

// CUDA tests run where a device answers; elsewhere they pass with a warning.
bool cuda_or_skip() {
  if (torch::cuda::is_available()) {
    // Full float32 matrix maths, so CPU and CUDA differ by summation order only.
    at::globalContext().setAllowTF32CuBLAS(false);
    at::globalContext().setAllowTF32CuDNN(false);
    return true;
  }
  WARN("no CUDA device: skipped");
  return false;
}

}  // namespace

TEST_CASE("every encoder gives the same h on CUDA as on the CPU", "[gpu]") {
  if (!cuda_or_skip()) return;
  const ModelConfig c = model_config(ModelSize::small);
  for (EncoderKind kind : all_encoder_kinds()) {
    test::deterministic_setup(30);
    auto encoder = make_encoder(kind, c, Activation::silu);
    ObsBatch obs = test::random_obs(kind, c, 16);
    torch::NoGradGuard no_grad;
    torch::Tensor h_cpu = encoder->forward(obs);
    encoder->to(torch::kCUDA);
    torch::Tensor h_cuda = encoder->forward(obs.to(torch::kCUDA)).cpu();
    const double diff = test::max_abs_diff(h_cpu, h_cuda);
    std::cout << encoder_kind_name(kind) << ": max |h_cpu - h_cuda| = " << diff << "\n";
    INFO(encoder_kind_name(kind));
    // Other kernels sum in other orders (float32, TF32 off): 1e-4 on LN-scaled values.
    CHECK(diff < 1e-4);
  }
}

TEST_CASE("an SAC update on CUDA gives finite losses and the policy acts on the device", "[gpu]") {
  if (!cuda_or_skip()) return;
  const ModelConfig c = model_config(ModelSize::small);
  for (EncoderKind kind : all_encoder_kinds()) {
    test::deterministic_setup(31);
    SacAgent agent(kind, c, SacConfig{}, torch::kCUDA);
    Batch b;
    b.obs = test::random_obs(kind, c, 32).to(torch::kCUDA);
    b.next_obs = test::random_obs(kind, c, 32).to(torch::kCUDA);
    b.action = (torch::rand({32, 2}) * 2.0 - 1.0).to(torch::kCUDA);
    b.reward = torch::randn({32}).to(torch::kCUDA);
    b.terminated = torch::zeros({32}).to(torch::kCUDA);
    b.discount = torch::tensor(0.975).to(torch::kCUDA);
    UpdateStats stats;
    for (int i = 0; i < 3; ++i) stats = agent.update(b);
    INFO(encoder_kind_name(kind));
    CHECK(stats.critic_loss.is_cuda());
    CHECK(std::isfinite(stats.critic_loss.item<double>()));
    CHECK(std::isfinite(stats.actor_loss.item<double>()));
    CHECK(std::isfinite(stats.temperature_loss.item<double>()));
    torch::Tensor a = agent.act(b.obs, false);
    CHECK(a.is_cuda());
    // tanh in float32 reaches exactly 1 beyond |x| = 9
    CHECK(a.abs().max().item<double>() <= 1.0);
    CHECK(torch::isfinite(a).all().item<bool>());
  }
}

TEST_CASE("a training on CUDA checkpoints, resumes from its checkpoint and keeps finite losses", "[gpu]") {
  if (!cuda_or_skip()) return;
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("hexnav-learn-cuda-resume-" + std::to_string(::getpid()));
  // the resume's pruning of step-160 is where std::filesystem::remove_all
  // crashed under PyTorch 2.11's LibTorch (learn/checkpoint_files.h)
  test::remove_folder(dir);
  TrainConfig c = test::tiny_run(dir.string());
  c.device = "cuda";  // graphed updates where the build has them (TrainConfig::cuda_graph)
  c.steps = 240;      // checkpoints at 160 and at the end, 240; the resume continues from 240
  TrainResult first, r;
  {
    INFO("phase: the first training, to 240 steps");  // printed with a crash, too
    first = train(c);
  }
  CHECK(first.env_steps == 240);
  {
    INFO("phase: the resume from step 240, to 480 steps");
    r = resume(dir.string(), 480);
  }
  CHECK(r.env_steps == 480);
  // the whole run's: one a vector step of 8 from the one that fills the warm-up (160)
  CHECK(r.updates == (480 - 160) / 8 + 1);
  const std::vector<std::string> checkpoints = list_checkpoints((dir / "checkpoints").string());
  // 160, 240, 320 and 480 written: the resume pruned 160
  REQUIRE(checkpoints.size() == size_t(c.keep_checkpoints));
  CHECK(fs::path(checkpoints.back()).filename().string().find("480") != std::string::npos);
  // every metrics row after the warm-up has finite losses
  std::istringstream rows(test::read_text((dir / "metrics.csv").string()));
  std::string header, line;
  std::getline(rows, header);
  int n = 0;
  while (std::getline(rows, line)) {
    ++n;
    INFO(line);
    CHECK(line.find("inf") == std::string::npos);
    if (n > 2) CHECK(line.find("nan") == std::string::npos);  // rows before the first update have no losses
  }
  CHECK(n == 6);  // every 80 steps to 480
  test::remove_folder(dir);
}

TEST_CASE("a captured policy needs an agent on CUDA and a build with CUDA graphs, and says so") {
  SacAgent agent(EncoderKind::hex_pma, model_config(ModelSize::small), SacConfig{}, torch::kCPU);
  const std::string message = test::torch_error_message([&] { GraphedPolicy policy(agent); });
  CHECK_THAT(message, Catch::Contains("GraphedPolicy: ") &&
                          (Catch::Contains("is on cpu, not on CUDA") || Catch::Contains("without CUDA")));
}

#if defined(HEXNAV_LEARN_CUDA_GRAPHS)
namespace {

// A random batch of N transitions on CUDA (the caller seeds the draws).
Batch random_batch(EncoderKind kind, const ModelConfig& c, int64_t N) {
  Batch b;
  b.obs = test::random_obs(kind, c, N).to(torch::kCUDA);
  b.next_obs = test::random_obs(kind, c, N).to(torch::kCUDA);
  b.action = (torch::rand({N, 2}) * 2.0 - 1.0).to(torch::kCUDA);
  b.reward = (torch::rand({N}) < 0.3).to(torch::kFloat32).to(torch::kCUDA);
  b.terminated = (torch::rand({N}) < 0.2).to(torch::kFloat32).to(torch::kCUDA);
  b.discount = torch::tensor(0.98).to(torch::kCUDA);
  return b;
}

double cosine(const torch::Tensor& a, const torch::Tensor& b) {
  return (a * b).sum().item<double>() / (a.norm().item<double>() * b.norm().item<double>() + 1e-30);
}

// Every defined field of `to` overwritten in place by `from`'s values.
void copy_obs(ObsBatch& to, const ObsBatch& from) {
  for (auto [dst, src] : {std::pair{&to.E, &from.E}, {&to.tri_mask, &from.tri_mask}, {&to.centers, &from.centers},
                          {&to.cell_mask, &from.cell_mask}, {&to.T, &from.T}, {&to.mask, &from.mask},
                          {&to.global, &from.global}, {&to.local, &from.local}, {&to.nav, &from.nav}})
    if (dst->defined()) dst->copy_(*src);
}

}  // namespace

TEST_CASE("every encoder's forward and backward are captured in a CUDA graph and replay the eager results", "[gpu]") {
  if (!cuda_or_skip()) return;
  ModelConfig c = model_config(ModelSize::small);
  c.pack_slots = false;  // a capture cannot read the packed slot counts on the host
  for (EncoderKind kind : all_encoder_kinds()) {
    test::deterministic_setup(32);
    auto encoder = make_encoder(kind, c, Activation::silu);
    encoder->to(torch::kCUDA);
    ObsBatch obs = test::random_obs(kind, c, 8).to(torch::kCUDA);  // the graph's static input
    auto forward_backward = [&]() {
      for (auto& p : encoder->parameters())
        if (p.grad().defined()) p.grad().zero_();
      torch::Tensor h = encoder->forward(obs);
      h.pow(2).sum().backward();
      return h;
    };
    c10::cuda::CUDAStream stream = c10::cuda::getStreamFromPool();
    torch::Tensor h_graph;
    std::vector<torch::Tensor> grads_graph;
    torch::Tensor h_eager;
    {
      c10::cuda::CUDAStreamGuard guard(stream);
      for (int i = 0; i < 3; ++i) forward_backward();  // warm-up on the capture stream
      at::cuda::CUDAGraph graph;
      graph.capture_begin();
      h_graph = forward_backward();
      graph.capture_end();

      copy_obs(obs, test::random_obs(kind, c, 8).to(torch::kCUDA));  // new values, same buffers
      graph.replay();
      h_graph = h_graph.clone();
      for (auto& p : encoder->parameters()) grads_graph.push_back(test::grad_or_zeros(p));
      h_eager = forward_backward();
    }
    torch::cuda::synchronize();
    INFO(encoder_kind_name(kind));
    CHECK(torch::isfinite(h_graph).all().item<bool>());
    // The replay runs the same forward kernels on the same data as the eager
    // call; some backward kernels add with atomics in any order (relative 1e-5).
    CHECK(test::max_abs_diff(h_graph, h_eager) < 1e-6);
    auto params = encoder->parameters();
    double worst = 0.0;
    for (size_t i = 0; i < params.size(); ++i) {
      const torch::Tensor eager = test::grad_or_zeros(params[i]);
      worst = std::max(worst, test::max_abs_diff(grads_graph[i], eager) / (1.0 + eager.abs().max().item<double>()));
    }
    std::cout << encoder_kind_name(kind) << ": CUDA graph replay, max relative gradient difference " << worst << "\n";
    CHECK(worst < 1e-5);
  }
}

TEST_CASE("a whole SAC update is captured in a CUDA graph; replays advance the device-side step counts", "[gpu]") {
  if (!cuda_or_skip()) return;
  ModelConfig c = model_config(ModelSize::small);
  c.pack_slots = false;  // a capture cannot read the packed slot counts on the host
  for (EncoderKind kind : all_encoder_kinds()) {
    test::deterministic_setup(33);
    SacAgent agent(kind, c, SacConfig{}, torch::kCUDA);
    const int64_t N = 32;
    auto fresh_batch = [&]() {
      Batch b;
      b.obs = test::random_obs(kind, c, N).to(torch::kCUDA);
      b.next_obs = test::random_obs(kind, c, N).to(torch::kCUDA);
      b.action = (torch::rand({N, 2}) * 2.0 - 1.0).to(torch::kCUDA);
      b.reward = torch::randn({N}).to(torch::kCUDA);
      b.terminated = (torch::rand({N}) < 0.2).to(torch::kFloat32).to(torch::kCUDA);
      b.discount = torch::tensor(0.98).to(torch::kCUDA);
      return b;
    };
    Batch batch = fresh_batch();  // the graph's static input
    c10::cuda::CUDAStream stream = c10::cuda::getStreamFromPool();
    UpdateStats stats;
    torch::Tensor log_alpha_before;
    {
      c10::cuda::CUDAStreamGuard guard(stream);
      for (int i = 0; i < 3; ++i) agent.update(batch);  // warm-up on the capture stream
      at::cuda::CUDAGraph graph;
      graph.capture_begin();
      stats = agent.update(batch);
      graph.capture_end();
      log_alpha_before = agent.log_alpha().detach().clone();
      for (int i = 0; i < 5; ++i) {
        Batch next = fresh_batch();
        copy_obs(batch.obs, next.obs);
        copy_obs(batch.next_obs, next.next_obs);
        batch.action.copy_(next.action);
        batch.reward.copy_(next.reward);
        batch.terminated.copy_(next.terminated);
        graph.replay();
      }
    }
    torch::cuda::synchronize();
    INFO(encoder_kind_name(kind));
    CHECK(agent.critic_optimizer().step_count().item<double>() == 3.0 + 5.0);  // capture itself runs nothing
    CHECK(agent.actor_optimizer().step_count().item<double>() == 8.0);
    CHECK(agent.alpha_optimizer().step_count().item<double>() == 8.0);
    CHECK(agent.log_alpha().item<double>() != log_alpha_before.item<double>());
    CHECK(std::isfinite(stats.critic_loss.item<double>()));
    CHECK(std::isfinite(stats.actor_loss.item<double>()));
    CHECK(std::isfinite(stats.temperature_loss.item<double>()));
  }
}

TEST_CASE("a graphed update computes the eager update: equal after the first replay, close after 100", "[gpu]") {
  if (!cuda_or_skip()) return;
  ModelConfig dense = model_config(ModelSize::small);
  dense.pack_slots = false;
  // HEX-PMA's packed tokens in a fixed pool (static shapes): 32 of the 128
  // slots an observation, fewer than random_obs fills (0.6 x 0.6 of them, 46
  // on average), so the pool overflows
  ModelConfig pooled = model_config(ModelSize::small);
  pooled.update_token_capacity = 32;
  std::vector<std::pair<EncoderKind, ModelConfig>> cases;
  for (EncoderKind kind : all_encoder_kinds()) cases.push_back({kind, dense});
  cases.push_back({EncoderKind::hex_pma, pooled});
  const int64_t N = 32;
  for (const auto& [kind, c] : cases) {
    test::deterministic_setup(34);
    SacAgent eager(kind, c, SacConfig{}, torch::kCUDA);
    test::deterministic_setup(34);
    SacAgent replayed(kind, c, SacConfig{}, torch::kCUDA);
    GraphedUpdate graphed(replayed, 3);
    auto relative = [](const torch::Tensor& a, const torch::Tensor& b) {
      return ((a - b).abs().max() / (b.abs().max() + 1e-12)).item<double>();
    };
    const std::string label = encoder_kind_name(kind) + (c.pack_slots ? " (token pool)" : "");
    INFO(label);
    for (int k = 0; k < 100; ++k) {
      torch::manual_seed(uint64_t(1000 + k));
      const Batch b = random_batch(kind, c, N);
      const UpdateNoise noise = eager.draw_noise(N);  // the same draws for both
      const UpdateStats e = eager.update(b, noise);
      const UpdateStats g = graphed.update(b, noise);
      if (k == 3) {  // the first replay, from bit-identical states (the warm-ups ran eagerly)
        REQUIRE(graphed.captured());
        const double critic = relative(replayed.critic_optimizer().flat_parameters(), eager.critic_optimizer().flat_parameters());
        const double actor = relative(replayed.actor_optimizer().flat_parameters(), eager.actor_optimizer().flat_parameters());
        const double loss = relative(g.critic_loss, e.critic_loss);
        std::cout << label << ": first replay against eager: parameters " << critic << " / " << actor
                  << ", critic loss " << loss << " (relative)\n";
        // cuDNN may choose other convolution algorithms inside a capture
        // (they sum in other orders): the CNNs agree to rounding, the
        // attention encoders exactly.
        const bool cnn = kind == EncoderKind::impala || kind == EncoderKind::impoola;
        const double tolerance = cnn ? 1e-4 : 1e-6;
        CHECK(critic <= tolerance);
        CHECK(actor <= tolerance);
        CHECK(loss <= tolerance);
      }
      if (k == 99) {
        const double critic = relative(g.critic_loss, e.critic_loss), actor = relative(g.actor_loss, e.actor_loss);
        if (c.pack_slots) CHECK(g.dropped_triangles.item<double>() > 0);  // the overflow is counted
        std::cout << label << ": after 100 updates: critic loss " << critic << ", actor loss " << actor
                  << " (relative)\n";
        CHECK(critic <= 1e-3);
        CHECK(actor <= 1e-3);
        CHECK(replayed.critic_optimizer().step_count().item<double>() == 100.0);
      }
    }
  }
}

TEST_CASE("overlap_actor on CUDA: the actor's side stream computes the loss by hand, repeats bit for bit and is "
          "captured in a graph", "[gpu]") {
  if (!cuda_or_skip()) return;
  ModelConfig pooled = model_config(ModelSize::small);
  pooled.update_token_capacity = 64;
  const int64_t N = 32;  // within kParallelBranchesMaxBatch: the actor's passes on a side stream
  for (bool bf16 : {false, true}) {
    if (bf16 && !bf16_autocast_available()) continue;
    INFO("bf16 " << bf16);
    SacConfig overlap;
    overlap.fewer_passes = overlap.overlap_actor = true;
    overlap.bf16 = bf16;
    test::deterministic_setup(36);
    SacAgent eager(EncoderKind::hex_pma, pooled, overlap, torch::kCUDA);
    test::deterministic_setup(36);
    SacAgent again(EncoderKind::hex_pma, pooled, overlap, torch::kCUDA);
    test::deterministic_setup(36);
    SacAgent replayed_agent(EncoderKind::hex_pma, pooled, overlap, torch::kCUDA);
    GraphedUpdate graphed(replayed_agent, 2);
    SacConfig plain;
    plain.bf16 = bf16;
    for (int k = 0; k < 4; ++k) {
      torch::manual_seed(uint64_t(3000 + k));
      Batch b = random_batch(EncoderKind::hex_pma, pooled, N);
      const UpdateNoise noise = eager.draw_noise(N);
      double expected = 0;
      if (k == 0) {  // by hand, serially on one stream: the actor and the critic before their steps
        test::deterministic_setup(36);
        SacAgent before(EncoderKind::hex_pma, pooled, plain, torch::kCUDA);
        Batch pooled_batch = b;
        pooled_batch.obs.tokens_per_observation = pooled.update_token_capacity;
        torch::NoGradGuard no_grad;
        const Bf16Autocast autocast(bf16);
        const PolicySample pi = before.actor()->sample(pooled_batch.obs, noise.actor);
        auto [q1, q2] = before.critic()->heads(before.critic()->encoder->forward(pooled_batch.obs), pi.action);
        expected = actor_loss(pi.log_prob, q1, q2, before.log_alpha().exp()).item<double>();
      }
      const UpdateStats e = eager.update(b, noise);
      const UpdateStats a = again.update(b, noise);
      const UpdateStats g = graphed.update(b, noise);
      CHECK(torch::equal(e.actor_loss, a.actor_loss));
      CHECK(torch::equal(eager.actor_optimizer().flat_parameters(), again.actor_optimizer().flat_parameters()));
      if (k == 0) {
        std::cout << "overlap_actor, bf16 " << bf16 << ": actor loss " << e.actor_loss.item<double>()
                  << ", by hand " << expected << "\n";
        // bf16: the update's products read one flat buffer of copies, autocast's
        // its own casts, whose other alignments let cuBLAS pick other kernels
        // (other summation orders, bfloat16 roundings)
        CHECK(e.actor_loss.item<double>() == Approx(expected).epsilon(bf16 ? 1e-2 : 1e-5));
      }
      if (k == 2) {  // the first replay, from the eager agent's state
        REQUIRE(graphed.captured());
        const torch::Tensor r = replayed_agent.actor_optimizer().flat_parameters();
        const torch::Tensor x = eager.actor_optimizer().flat_parameters();
        CHECK(((r - x).abs().max() / x.abs().max()).item<double>() <= 1e-6);
        CHECK(std::abs((g.actor_loss - e.actor_loss).item<double>()) <= 1e-6 * std::abs(e.actor_loss.item<double>()));
      }
    }
  }
}

TEST_CASE("a bf16 update follows the fp32 update's gradients, repeats bit for bit and is captured in a graph",
          "[gpu]") {
  if (!cuda_or_skip()) return;
  if (!bf16_autocast_available()) {
    WARN("LibTorch 1.x: no bf16 autocast, skipped");
    return;
  }
  ModelConfig pooled = model_config(ModelSize::small);
  pooled.update_token_capacity = 64;
  ModelConfig dense = model_config(ModelSize::small);
  dense.pack_slots = false;  // what a graph captures of the other encoders
  const std::vector<std::pair<EncoderKind, ModelConfig>> cases = {{EncoderKind::hex_pma, pooled},
                                                                  {EncoderKind::impoola, dense}};
  SacConfig bf16;
  bf16.bf16 = true;
  const int64_t N = 32;
  for (const auto& [kind, c] : cases) {
    INFO(encoder_kind_name(kind));
    test::deterministic_setup(35);
    SacAgent fp32_agent(kind, c, SacConfig{}, torch::kCUDA);
    test::deterministic_setup(35);
    SacAgent bf16_agent(kind, c, bf16, torch::kCUDA);
    test::deterministic_setup(35);
    SacAgent bf16_again(kind, c, bf16, torch::kCUDA);
    test::deterministic_setup(35);
    SacAgent bf16_replayed(kind, c, bf16, torch::kCUDA);
    GraphedUpdate graphed(bf16_replayed, 2);
    for (int k = 0; k < 4; ++k) {
      torch::manual_seed(uint64_t(2000 + k));
      const Batch b = random_batch(kind, c, N);
      const UpdateNoise noise = fp32_agent.draw_noise(N);
      const UpdateStats f = fp32_agent.update(b, noise);
      const UpdateStats h = bf16_agent.update(b, noise);
      const UpdateStats again = bf16_again.update(b, noise);
      const UpdateStats g = graphed.update(b, noise);
      CHECK(torch::equal(h.critic_loss, again.critic_loss));  // deterministic kernels in bf16 too
      CHECK(torch::equal(bf16_agent.critic_optimizer().flat_parameters(),
                         bf16_again.critic_optimizer().flat_parameters()));
      if (k == 0) {  // from the same parameters: the losses and gradients of a lower precision
        const double loss = std::abs((h.critic_loss - f.critic_loss).item<double>()) /
                            std::abs(f.critic_loss.item<double>());
        const double critic = cosine(bf16_agent.critic_optimizer().flat_gradients(),
                                     fp32_agent.critic_optimizer().flat_gradients());
        const double actor = cosine(bf16_agent.actor_optimizer().flat_gradients(),
                                    fp32_agent.actor_optimizer().flat_gradients());
        std::cout << encoder_kind_name(kind) << " bf16 against fp32, first update: critic loss " << loss
                  << " (relative), gradient cosines critic " << critic << ", actor " << actor << "\n";
        CHECK(loss < 2e-2);
        CHECK(critic > 0.99);
        CHECK(actor > 0.95);
      }
      if (k == 2) {  // the first replay, from the eager agent's state
        REQUIRE(graphed.captured());
        const torch::Tensor replayed = bf16_replayed.critic_optimizer().flat_parameters();
        const torch::Tensor eager = bf16_agent.critic_optimizer().flat_parameters();
        const double diff = ((replayed - eager).abs().max() / eager.abs().max()).item<double>();
        std::cout << encoder_kind_name(kind) << " bf16 graph against eager, first replay: " << diff << "\n";
        CHECK(diff <= (kind == EncoderKind::impoola ? 1e-4 : 1e-6));
        CHECK(std::isfinite(g.actor_loss.item<double>()));
      }
    }
  }
}

TEST_CASE("a captured policy acts as the eager policy, follows the agent's updates and refuses another batch",
          "[gpu]") {
  if (!cuda_or_skip()) return;
  for (EncoderKind kind : all_encoder_kinds()) {
    INFO(encoder_kind_name(kind));
    test::deterministic_setup(37);
    ModelConfig c = model_config(ModelSize::small);
    // HEX-ATTN's and TRANSFORMER's packed slots are counted on the host
    c.pack_slots = kind != EncoderKind::hex_attn && kind != EncoderKind::transformer;
    SacAgent agent(kind, c, SacConfig{}, torch::kCUDA);
    GraphedPolicy policy(agent);  // HEX-PMA: every slot pooled, nothing dropped
    auto check_against_eager = [&] {
      const ObsBatch obs = test::random_obs(kind, c, 8).to(torch::kCUDA);  // new values each call
      const torch::Tensor graphed = policy.act(obs).clone();
      const torch::Tensor eager = agent.act(obs, /*deterministic=*/true);
      CHECK(graphed.sizes() == eager.sizes());
      // the pool's padding tokens change the products' shapes, hence their
      // summation order (float32, TF32 off)
      CHECK(test::max_abs_diff(graphed, eager) < 1e-5);
    };
    for (int call = 0; call < 4; ++call) check_against_eager();  // two warm-ups, the capture, a replay
    REQUIRE(policy.captured());
    for (int i = 0; i < 2; ++i) agent.update(random_batch(kind, c, 16));
    check_against_eager();  // the replay reads the updated weights
    CHECK_THAT(test::torch_error_message([&] { policy.act(test::random_obs(kind, c, 4).to(torch::kCUDA)); }),
               Catch::Contains("has shape [4") && Catch::Contains("the captured graph reads [8"));
  }
  // a pool past the observation's slots is refused by name
  SacAgent agent(EncoderKind::hex_pma, model_config(ModelSize::small), SacConfig{}, torch::kCUDA);
  CHECK_THAT(test::torch_error_message([&] { GraphedPolicy(agent, 100000); }),
             Catch::Contains("tokens_per_observation = 100000"));
}

#endif
