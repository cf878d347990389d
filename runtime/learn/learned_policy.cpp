#include "learn/learned_policy.h"

#include <torch/torch.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "core/error.h"
#include "env/batch_env.h"
#include "learn/checkpoint_files.h"
#include "learn/sac.h"
#include "learn/trainer.h"
#include "maps/prepared.h"
#include "maps/map_view.h"
#include "obs/cpu_obs.h"
#include "obs/features.h"
#include "obs/obs_layout.h"
#include "tensors/torch_tensors.h"

namespace hexnav::learn {
namespace fs = std::filesystem;
namespace {

TrainConfig read_train_config(const std::string& run_dir) {
  std::error_code ec;
  if (!fs::is_directory(run_dir, ec)) throw Error("run folder " + run_dir + ": no such folder");
  std::ifstream in((fs::path(run_dir) / "config.json").string());
  if (!in) throw Error("run folder " + run_dir + ": no config.json (not a training run's folder)");
  std::stringstream text;
  text << in.rdbuf();
  try {
    return train_config_from_json(text.str());
  } catch (const Error& e) {
    throw Error("run folder " + run_dir + ": " + e.what());
  }
}

bool is_hex(EncoderKind kind) { return observation_kind_of(kind) == "hex"; }

std::string first_line(const std::string& s) { return s.substr(0, s.find('\n')); }

// The run's agent, its parameters read from the checkpoint.
struct LoadedAgent {
  TrainConfig train;
  ModelConfig model;
  std::unique_ptr<SacAgent> agent;
};

LoadedAgent load_agent(const LearnedPolicyOptions& o, const std::string& device) {
  LoadedAgent a;
  a.train = read_train_config(o.run_dir);
  a.model = model_config(a.train.size);
  if (o.M > 0 || o.K_cell > 0) {
    if (!is_hex(a.train.encoder)) {
      throw Error("run " + o.run_dir + ": M and K_cell are HEX sizes, but it trained " +
                  encoder_kind_name(a.train.encoder) + " (the truncation sweep needs hex-pma or hex-attn)");
    }
    if (o.M > 0) a.model.M = o.M;
    if (o.K_cell > 0) a.model.K_cell = o.K_cell;
  }
  if (device != "cpu" && device != "cuda") throw Error("device = \"" + device + "\" (expected cpu or cuda)");
  if (device == "cuda" && !torch::cuda::is_available()) {
    throw Error("device = cuda, but LibTorch sees no CUDA device (or was built without CUDA)");
  }
  const torch::Device dev = device == "cuda" ? torch::Device(torch::kCUDA) : torch::Device(torch::kCPU);
  const std::string checkpoint = resolve_checkpoint(o.run_dir, o.checkpoint);
  const CheckpointBlobs blobs = read_checkpoint(checkpoint);
  if (!blobs.count("agent")) throw Error("checkpoint " + checkpoint + " has no agent part");
  SacConfig sac;
  sac.seed = a.train.seed;
  a.agent = std::make_unique<SacAgent>(a.train.encoder, a.model, sac, dev);
  const std::vector<uint8_t>& bytes = blobs.at("agent");
  try {
    std::istringstream in(std::string(bytes.begin(), bytes.end()));
    torch::serialize::InputArchive ar;
    ar.load_from(in, dev);
    a.agent->load(ar);
  } catch (const c10::Error& e) {
    throw Error("checkpoint " + checkpoint + " does not fit run " + o.run_dir + "'s agent (" +
                encoder_kind_name(a.train.encoder) + ", size " + model_size_name(a.train.size) +
                "): is it another run's, of another encoder or size? LibTorch: " + first_line(e.what_without_backtrace()));
  }
  a.agent->actor()->eval();
  return a;
}

// The control runs' zeroed geometry, as the trainer feeds it.
ObsBatch control(ObsBatch obs, bool zero) { return zero ? zero_geometry(std::move(obs)) : obs; }

class LearnedPolicy final : public eval::Policy {
 public:
  explicit LearnedPolicy(LoadedAgent a) : m(std::move(a)) {
    TrainConfig t = m.train;
    m_obs = env_config_of(t);
    m_obs.hex.M = int32_t(m.model.M);
    m_obs.hex.K_cell = int32_t(m.model.K_cell);
  }

  void configure(EnvConfig& c) const override {
    if ((c.backend == Backend::cuda) != (m.agent->device().is_cuda())) {
      throw Error(std::string("the learned policy runs on ") + (m.agent->device().is_cuda() ? "cuda" : "cpu") +
                  ", the evaluation environment on " + (c.backend == Backend::cuda ? "cuda" : "cpu"));
    }
    c.obs = m_obs.obs;
    c.hex = m_obs.hex;
    c.tris = m_obs.tris;
    c.raster = m_obs.raster;
  }

  void step(BatchEnv& env, int32_t) override {
    const ObsBatch obs = control(obs_batch_from(as_tensors(env)), m.train.zero_geometry);
    const torch::Tensor actions = m.agent->act(obs, /*deterministic=*/true).contiguous();
    step_with(env, actions);
  }

 private:
  LoadedAgent m;
  EnvConfig m_obs;
};

}  // namespace

std::string resolve_checkpoint(const std::string& run_dir, const std::string& checkpoint) {
  std::error_code ec;
  if (!checkpoint.empty()) {
    if (!fs::is_directory(checkpoint, ec)) {
      throw Error("checkpoint " + checkpoint + ": no such folder (expected a run's checkpoints/step-N folder)");
    }
    return checkpoint;
  }
  const std::vector<std::string> all = list_checkpoints((fs::path(run_dir) / "checkpoints").string());
  std::string failures;
  for (auto it = all.rbegin(); it != all.rend(); ++it) {
    try {
      read_checkpoint(*it);
      return *it;
    } catch (const Error& e) {
      failures += std::string("\n  ") + e.what();
    }
  }
  if (all.empty()) throw Error("run folder " + run_dir + ": no complete checkpoint under checkpoints/");
  throw Error("run folder " + run_dir + ": no checkpoint reads back whole:" + failures);
}

std::unique_ptr<eval::Policy> load_learned_policy(const LearnedPolicyOptions& o) {
  return std::make_unique<LearnedPolicy>(load_agent(o, o.device));
}

eval::Saliency policy_saliency(const LearnedPolicyOptions& o, const Map& map, Vec2 agent, Vec2 goal) {
  LoadedAgent a = load_agent(o, "cpu");
  const std::string kind = observation_kind_of(a.train.encoder);
  if (kind != "hex" && kind != "tris") {
    throw Error("saliency: run " + o.run_dir + " trained " + encoder_kind_name(a.train.encoder) +
                ", a raster encoder (explain draws triangle saliency: hex-pma, hex-attn, transformer)");
  }
  const EnvConfig env = env_config_of(a.train);
  const PreparedMap prepared = prepare_map(map);
  const MapView view = view_of(prepared);
  eval::Saliency s;
  s.obs = kind;
  s.hex = env.hex;
  s.hex.M = int32_t(a.model.M);
  s.hex.K_cell = int32_t(a.model.K_cell);
  s.agent = agent;
  s.goal = goal;
  // the observation as observe_states builds it (observation_layout's
  // buffers, one row), with the map triangle of every row
  ObsSettings settings = obs_settings_of(env);
  settings.hex = s.hex;
  std::vector<BufferView> buffers = observation_layout(settings, 1);
  const std::map<std::string, torch::Tensor> tensors = new_cpu_tensors(buffers);
  ObsScratch scratch;
  KeptTriangles kept;
  build_observation(settings, bind_observation_outputs(settings, buffers), 0, view, nullptr, agent, goal, scratch,
                    &kept);
  s.triangle_id = kept.triangle;
  s.cell_of_row = kept.cell;
  ObsBatch obs = obs_batch_from(tensors);
  if (kind == "hex") {
    const torch::Tensor cell_mask = obs.cell_mask.reshape({-1});
    s.cell_mask.assign(cell_mask.data_ptr<uint8_t>(), cell_mask.data_ptr<uint8_t>() + cell_mask.numel());
  }
  const torch::Tensor features = (kind == "hex" ? obs.E : obs.T).requires_grad_(true);
  // a control run sees no geometry; its gradient is still taken at the zeros it saw
  if (a.train.zero_geometry) obs = zero_geometry(std::move(obs));
  const torch::Tensor seen = a.train.zero_geometry ? features * 0 : features;
  if (kind == "hex") obs.E = seen; else obs.T = seen;
  check_obs_batch(obs, a.train.encoder, a.model);
  auto [mean, log_std] = a.agent->actor()->forward(obs);
  const PolicySample sample = squashed_gaussian_sample(mean, log_std, torch::zeros_like(mean));
  sample.log_prob.sum().backward();
  const torch::Tensor per_triangle = features.grad().abs().sum(-1).reshape({-1}).contiguous();
  s.triangle.assign(per_triangle.data_ptr<float>(), per_triangle.data_ptr<float>() + per_triangle.numel());
  for (size_t i = 0; i < s.triangle.size(); ++i) {
    if (s.triangle_id[i] < 0) s.triangle[i] = 0;  // padding rows (their features are zero, not the map's)
  }
  if (kind == "hex") {
    const size_t K = size_t(s.hex.K_cell);
    s.cell.assign(size_t(s.hex.M), 0.0f);
    for (size_t m = 0; m < s.cell.size(); ++m) {
      for (size_t k = 0; k < K; ++k) s.cell[m] += s.triangle[m * K + k];
    }
  }
  const torch::Tensor action = sample.mean_action.detach().reshape({-1});
  s.action = {action[0].item<float>(), action[1].item<float>()};
  s.log_prob = sample.log_prob.sum().item<double>();
  return s;
}

}  // namespace hexnav::learn
