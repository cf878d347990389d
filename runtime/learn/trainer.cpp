#include "learn/trainer.h"

#include <ATen/CPUGeneratorImpl.h>
#include <torch/cuda.h>
#include <torch/torch.h>
#if defined(HEXNAV_TORCH_CUDA)
#include <c10/cuda/CUDAFunctions.h>
#endif

#include <signal.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/parallel.h"
#include "core/rng.h"
#include "env/batch_env.h"
#include "learn/checkpoint_files.h"
#include "learn/cpu_threads.h"
#include "learn/distributed.h"
#include "learn/graphed_update.h"
#include "learn/hindsight.h"
#include "learn/n_step.h"
#include "learn/parameter_report.h"
#include "learn/replay.h"
#include "learn/sac.h"
#include "maps/generators.h"
#include "tensors/torch_tensors.h"

namespace hexnav::learn {
namespace fs = std::filesystem;
namespace {

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// ------------------------------------------------------------- metrics

const char* kMetricColumns =
    "env_steps,wall_seconds,env_steps_per_s,updates_per_s,curriculum_mean,success_rate,collision_rate,"
    "timeout_rate,episode_length,critic_loss,actor_loss,temperature_loss,alpha,entropy,q1,discount,"
    "fresh_fraction,replay_bytes,updates,dropped_triangles";


// Sums over one metrics interval (device tensors for the losses, so no update reads the host).
struct Interval {
  int64_t episodes = 0, successes = 0, collisions = 0, timeouts = 0, length_sum = 0;
  int64_t updates = 0, env_steps = 0;
  double seconds = 0;
  torch::Tensor loss_sums;  // [7]: critic, actor, temperature, alpha, entropy, q1, discount
  torch::Tensor dropped_sum;  // 0-d float64: triangles the updates' token pools dropped (UpdateStats)
  int64_t fresh_before = 0, resets_before = 0;

  // The integer counters, in the order of a checkpoint's "interval_counts".
  template <class F>
  void for_each_count(F&& f) {
    for (int64_t* c : {&episodes, &successes, &collisions, &timeouts, &length_sum, &updates, &env_steps,
                       &fresh_before, &resets_before})
      f(*c);
  }
};


void load_archive(torch::serialize::InputArchive& ar, const std::vector<uint8_t>& bytes, torch::Device device) {
  std::istringstream in(std::string(bytes.begin(), bytes.end()));
  ar.load_from(in, device);
}

// The networks of a run: its size's, packed on occupied slots. A captured
// update reads no slot counts on the host: HEX-PMA pools its tokens at
// token_capacity, the other encoders run dense.
ModelConfig model_of(const TrainConfig& config, bool graphed) {
  ModelConfig m = model_config(config.size);
  const bool pooled = graphed && config.encoder == EncoderKind::hex_pma;
  m.pack_slots = !graphed || pooled;
  m.update_token_capacity = pooled ? config.token_capacity : 0;
  return m;
}

SacConfig sac_config_of(const TrainConfig& config) {
  SacConfig sac;
  sac.actor_lr = config.actor_lr;
  sac.critic_lr = config.critic_lr;
  sac.alpha_lr = config.alpha_lr;
  sac.initial_alpha = config.initial_alpha;
  sac.target_entropy = config.target_entropy;
  sac.tau = config.tau;
  sac.seed = config.seed;
  sac.bf16 = config.precision == "bf16";
  sac.fewer_passes = config.fewer_passes;
  sac.overlap_actor = config.overlap_actor;
  return sac;
}

// ------------------------------------------------------------- the run

// SIGINT and SIGTERM while a training runs: the first asks the loop to stop
// after a checkpoint, a second ends the process (the default action).
std::atomic<int> g_stop_signals{0};

extern "C" void on_stop_signal(int sig) {
  if (g_stop_signals.fetch_add(1) > 0) {
    ::signal(sig, SIG_DFL);
    ::raise(sig);  // delivered once the handler returns
  }
}

class StopSignals {
 public:
  explicit StopSignals(bool catch_them) : m_caught(catch_them) {
    if (!m_caught) return;
    g_stop_signals = 0;
    struct sigaction on_stop = {};
    on_stop.sa_handler = on_stop_signal;
    sigemptyset(&on_stop.sa_mask);
    on_stop.sa_flags = SA_RESTART;
    ::sigaction(SIGINT, &on_stop, &m_old_int);
    ::sigaction(SIGTERM, &on_stop, &m_old_term);
  }
  ~StopSignals() {
    if (!m_caught) return;
    ::sigaction(SIGINT, &m_old_int, nullptr);
    ::sigaction(SIGTERM, &m_old_term, nullptr);
  }
  StopSignals(const StopSignals&) = delete;
  StopSignals& operator=(const StopSignals&) = delete;
  bool requested() const { return m_caught && g_stop_signals.load() > 0; }

 private:
  bool m_caught;
  struct sigaction m_old_int = {}, m_old_term = {};
};

// The folder of rank r's own files: the run folder itself for rank 0 (the
// layout of a one-process run), ranks/rank-<r>/ beside it for the others.
fs::path rank_folder(const std::string& out, int32_t rank) {
  return rank == 0 ? fs::path(out) : fs::path(out) / "ranks" / ("rank-" + std::to_string(rank));
}

// Rank r's seeds of what is its own (rank 0: the one-process seeds).
uint64_t rank_seed(uint64_t seed, int32_t rank, uint64_t salt) { return seed ^ (uint64_t(rank) * salt); }

class Run {
 public:
  // pg: the process group of a data-parallel run (nullptr: one process);
  // device: this rank's training device (its GPU, bound already).
  Run(const TrainConfig& config, ProcessGroup* pg, const DistributedOptions& options, torch::Device device)
      : m_config(config),
        m_pg(pg),
        m_rank(pg ? pg->rank() : 0),
        m_world(pg ? pg->world_size() : 1),
        m_local_envs(config.envs / m_world),
        m_local_batch(config.batch / m_world),
        m_time_updates(pg && options.time_collectives),
        m_device(concrete_device(device)),
        m_graphed(device.is_cuda() && config.cuda_graph && cuda_graphs_built() && pg == nullptr),
        m_model(model_of(config, m_graphed)) {
    set_cpu_threads(resolve_threads(config.num_threads));  // ATen's default would follow OMP_NUM_THREADS, whatever it is
    if (device.is_cuda()) {
      at::globalContext().setAllowTF32CuBLAS(config.precision == "tf32");
      at::globalContext().setAllowTF32CuDNN(config.precision == "tf32");
    }
    torch::manual_seed(config.seed);  // the same initial parameters on every rank (rank 0's are broadcast too)
    EnvConfig env = env_config_of(config);
    env.num_envs = int32_t(m_local_envs);
    env.rank = m_rank;
    m_env = make_batch_env(env);
    m_epsilon = env.task.epsilon;
    SacConfig sac = sac_config_of(config);
    sac.seed = rank_seed(config.seed, m_rank, 0x94d049bb133111ebull);
    m_agent = std::make_unique<SacAgent>(config.encoder, m_model, sac, m_device);
    if (m_graphed) m_graphed_update = std::make_unique<GraphedUpdate>(*m_agent);
    m_replay = std::make_unique<Replay>(config.replay / m_world, int32_t(m_local_envs), m_device);
    m_action_generator =
        at::make_generator<at::CPUGeneratorImpl>(rank_seed(config.seed ^ 0x9e3779b97f4a7c15ull, m_rank, 0xbf58476d1ce4e5b9ull));
    m_tensors = as_tensors(*m_env);
    const int64_t B = m_local_envs;
    m_episode_length = torch::zeros({B}, torch::TensorOptions().dtype(torch::kInt64).device(m_device));
    m_first_bad_update = torch::full({}, -1, torch::TensorOptions().dtype(torch::kInt64).device(m_device));
    m_interval.loss_sums = torch::zeros({7}, torch::TensorOptions().dtype(torch::kFloat64).device(m_device));
    m_interval.dropped_sum = torch::zeros({}, torch::TensorOptions().dtype(torch::kFloat64).device(m_device));
    // rebuilt batches: two sets of observation tensors of `batch` rows
    for (const BufferView& v : observation_layout(m_env->config(), m_local_batch)) {
      m_obs_out[v.name.substr(4)] = zeros_for(v, m_device);
      m_next_obs_out[v.name.substr(4)] = zeros_for(v, m_device);
    }
    m_env->reserve_states(m_local_batch);
    if (m_pg) {
      // Rank 0's initial parameters everywhere (each optimiser's flat
      // buffer holds its parameters), then the target critic as their copy;
      // each optimiser's gradients are summed over the ranks and divided by
      // the world size between its backward and its step.
      for (DeviceAdam* opt : {&m_agent->actor_optimizer(), &m_agent->critic_optimizer(), &m_agent->alpha_optimizer()}) {
        m_pg->broadcast(opt->flat_parameters(), 0);
      }
      torch::NoGradGuard no_grad;
      auto target = m_agent->target_critic()->parameters(), online = m_agent->critic()->parameters();
      for (size_t i = 0; i < target.size(); ++i) target[i].copy_(online[i]);
      ProcessGroup* group = m_pg;
      const double world = double(m_world);
      m_agent->set_gradient_reducer([group, world](torch::Tensor& flat_gradients) {
        group->all_reduce_sum(flat_gradients);
        if (world > 1) flat_gradients.div_(world);
      });
    }
  }

  const TrainConfig& config() const { return m_config; }

  void start_folder() {
    check_writable_folder(m_config.out);
    fs::create_directories(checkpoints_folder());
    write_file_atomically((own_folder() / "config.json").string(), train_config_json(m_config) + "\n");
    if (m_rank != 0) return;  // metrics, curves and the model report are rank 0's
    write_file_atomically(metrics_path(), std::string(kMetricColumns) + "\n");
    write_file_atomically((fs::path(m_config.out) / "model.txt").string(),
                          format_parameter_report(parameter_report(m_config.encoder, m_model)));
  }

  // Continues from a checkpoint folder.
  // Continues from this rank's checkpoint folder `checkpoint` (its parts
  // `blobs`, read already) and the agent's part (rank 0's, shared).
  void restore(const std::string& checkpoint, const CheckpointBlobs& blobs, const std::vector<uint8_t>& agent) {
    for (const char* name : {"env", "replay", "trainer"}) {
      if (!blobs.count(name)) throw Error("checkpoint " + checkpoint + " has no " + name + " part");
    }
    m_env->restore_state(parse_env_state(blobs.at("env")));
    m_tensors = as_tensors(*m_env);
    try {
      torch::serialize::InputArchive ar;
      load_archive(ar, agent, m_device);
      m_agent->load(ar);
    } catch (const c10::Error& e) {
      throw Error("checkpoint " + checkpoint + " does not hold the networks that " + m_config.out +
                  "/config.json describes (encoder " + encoder_kind_name(m_config.encoder) + ", size " +
                  model_size_name(m_config.size) + "; was config.json edited?): " + e.what_without_backtrace());
    }
    {
      torch::serialize::InputArchive ar;
      load_archive(ar, blobs.at("replay"), m_device);
      m_replay->load(ar, *m_env);
    }
    torch::serialize::InputArchive ar;
    load_archive(ar, blobs.at("trainer"), torch::kCPU);
    auto scalar = [&](const char* name) {
      torch::Tensor t;
      ar.read(name, t);
      return t;
    };
    m_env_steps = scalar("env_steps").item<int64_t>();
    m_updates = scalar("updates").item<int64_t>();
    m_carried = scalar("carried").item<double>();
    m_wall_before = scalar("wall_seconds").item<double>();
    m_action_generator.set_state(scalar("action_generator"));
    m_episode_length.copy_(scalar("episode_length"));
    m_first_bad_update.copy_(scalar("first_bad_update"));
    const torch::Tensor counts = scalar("interval_counts");
    int64_t n = 0;
    m_interval.for_each_count([&](int64_t&) { ++n; });
    if (counts.numel() != n) {
      throw Error("checkpoint " + checkpoint + ": interval_counts holds " + std::to_string(counts.numel()) +
                  " counters, expected " + std::to_string(n));
    }
    const int64_t* c = counts.data_ptr<int64_t>();
    m_interval.for_each_count([&](int64_t& x) { x = *c++; });
    m_interval.seconds = scalar("interval_seconds").item<double>();
    m_interval.loss_sums.copy_(scalar("interval_losses"));
    {  // absent from checkpoints before issue 31, whose updates dropped nothing
      torch::Tensor dropped;
      if (ar.try_read("interval_dropped", dropped)) m_interval.dropped_sum.copy_(dropped);
    }
    const torch::Tensor ids = scalar("map_ids_used");
    m_map_ids_used.clear();
    for (int64_t i = 0; i < ids.numel(); ++i) m_map_ids_used.insert(ids.data_ptr<int32_t>()[i]);
    if (m_rank != 0) {
      // the agent's sampling generator is this rank's own (rank 0's is in the agent part)
      const torch::Tensor state = scalar("agent_generator");
      std::lock_guard<std::mutex> lock(m_agent->generator().mutex());
      m_agent->generator().set_state(state);
      return;  // metrics.csv is rank 0's
    }
    // metrics rows past the checkpoint are logged again; the header is
    // written anew (a deleted or damaged file starts from it)
    std::ifstream in(metrics_path());
    std::string line, kept = std::string(kMetricColumns) + "\n";
    const auto header_commas = std::count(kept.begin(), kept.end(), ',');
    while (std::getline(in, line)) {
      char* end = nullptr;
      const long long steps = std::strtoll(line.c_str(), &end, 10);
      if (end == line.c_str() || *end != ',' || steps > m_env_steps) continue;
      // a row of a run logged before dropped_triangles (the last column, issue 31): its updates dropped none
      const bool before_dropped = std::count(line.begin(), line.end(), ',') == header_commas - 1;
      kept += line + (before_dropped ? ",0\n" : "\n");
    }
    write_file_atomically(metrics_path(), kept);
  }

  TrainResult run_to(int64_t total_steps) {
    const double t0 = now_seconds();
    m_segment_start = t0;
    const int64_t B = m_config.envs;
    const StopSignals signals(/*catch_them=*/m_pg == nullptr);
    bool stopped = false;
    while (m_env_steps < total_steps && !stopped) {
      vector_step();
      m_env_steps += B;
      m_interval.env_steps += B;
      updates_after_step();
      stopped = signals.requested();
      const bool log_due = m_env_steps / m_config.log_every != (m_env_steps - B) / m_config.log_every;
      const bool ckpt_due =
          m_env_steps / m_config.checkpoint_every != (m_env_steps - B) / m_config.checkpoint_every;
      const bool last = m_env_steps >= total_steps || stopped;
      if (log_due || ckpt_due || last) check_finite();
      if (log_due || last) log_row();
      if (ckpt_due || last) write_checkpoint_now();
      if (m_config.progress && m_rank == 0) progress(total_steps);
    }
    if (m_config.progress && m_rank == 0) std::cerr << "\n";
    TrainResult r;
    r.env_steps = m_env_steps;
    r.updates = m_updates;
    r.wall_seconds = m_wall_before + (now_seconds() - t0);
    r.curriculum_mean = m_pg ? m_last_curriculum_mean : m_env->curriculum().mean;
    r.success_rate = m_last_success_rate;
    r.last_checkpoint = m_last_checkpoint;
    r.world_size = m_world;
    r.stopped = stopped;
    if (m_pg) r.backend = m_pg->backend();
    if (m_time_updates && m_rank == 0) write_collective_timing();
    return r;
  }

 private:
  std::string metrics_path() const { return (fs::path(m_config.out) / "metrics.csv").string(); }
  fs::path own_folder() const { return rank_folder(m_config.out, m_rank); }
  fs::path checkpoints_folder() const { return own_folder() / "checkpoints"; }

  ObsBatch control(ObsBatch obs) const {
    return m_config.zero_geometry ? zero_geometry(std::move(obs)) : obs;
  }

  double discount() const {
    const double f = std::min(1.0, double(m_env_steps) / double(std::max<int64_t>(1, m_config.discount_steps)));
    return m_config.discount_start + (m_config.discount_end - m_config.discount_start) * f;
  }

  void vector_step() {
    const int64_t B = m_local_envs;
    torch::Tensor actions;
    if (m_env_steps < m_config.warmup) {
      actions = (torch::rand({B, 2}, m_action_generator, torch::kFloat32) * 2 - 1).to(m_device);
    } else {
      actions = m_agent->act(control(obs_batch_from(m_tensors)), /*deterministic=*/false).contiguous();
    }
    const torch::Tensor ids = m_tensors["state/map_id"].clone();
    const torch::Tensor x = m_tensors["state/position"].clone();
    const torch::Tensor g = m_tensors["state/goal"].clone();
    // the rows' map ids (for pins) and steps in episode (for hindsight goals), in one copy to the host
    const torch::Tensor host_t = torch::stack({ids, m_episode_length.to(torch::kInt32)}).to(torch::kCPU).contiguous();
    const int32_t* host = host_t.data_ptr<int32_t>();
    const std::vector<int32_t> host_ids(host, host + B), steps(host + B, host + 2 * B);
    try {
      step_with(*m_env, actions);
    } catch (const Error&) {
      // the actor's own output refused by the environment: the training
      // diverged, however long before the next metrics row
      if (torch::isfinite(actions).all().item<bool>()) throw;
      if (!m_pg) check_finite();  // names the update whose loss first was not finite
      throw Error("training diverged: the actor's actions are not finite at environment step " +
                  std::to_string(m_env_steps) + "; the last good checkpoint is " +
                  (m_last_checkpoint.empty() ? "none" : m_last_checkpoint));
    }
    const torch::Tensor outcome = m_tensors["outcome"].to(torch::kInt64);
    const torch::Tensor done = outcome != 0;
    const torch::Tensor x2 = torch::where(done.unsqueeze(1), m_tensors["final/position"], m_tensors["state/position"]);
    const torch::Tensor term = m_tensors["terminated"].to(torch::kFloat32);
    m_map_ids_used.insert(host_ids.begin(), host_ids.end());
    m_replay->add(*m_env, ids, x, g, actions, m_tensors["reward"], x2, term, host_ids, steps);
    // episode statistics (outcome: 1 success, 2 collision, 3 timeout)
    m_episode_length += 1;
    const torch::Tensor counts = torch::stack({done.sum(), (outcome == 1).sum(), (outcome == 2).sum(),
                                               (outcome == 3).sum(), (m_episode_length * done).sum()})
                                     .to(torch::kCPU);
    const int64_t* c = counts.data_ptr<int64_t>();
    m_interval.episodes += c[0];
    m_interval.successes += c[1];
    m_interval.collisions += c[2];
    m_interval.timeouts += c[3];
    m_interval.length_sum += c[4];
    m_episode_length.masked_fill_(done, 0);
  }

  void updates_after_step() {
    // replay size, warm-up, batch and the update count are global (every rank's shard is as full)
    if (m_replay->size() * m_world < std::max(m_config.warmup, m_config.batch) || m_env_steps < m_config.warmup) return;
    m_carried += m_config.updates_per_transition * double(m_config.envs);
    const int64_t n = int64_t(std::floor(m_carried));
    m_carried -= double(n);
    for (int64_t k = 0; k < n; ++k) update_once();
  }

  void update_once() {
    if (m_time_updates) {
      synchronize_device();
      const auto t0 = std::chrono::steady_clock::now();
      const CollectiveStats before = m_pg->stats();
      update_batch();
      synchronize_device();
      m_update_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      m_update_all_reduce_seconds += m_pg->stats().all_reduce_seconds - before.all_reduce_seconds;
      m_update_all_reduce_bytes += m_pg->stats().all_reduce_bytes - before.all_reduce_bytes;
      m_update_all_reduces += m_pg->stats().all_reduces - before.all_reduces;
      ++m_timed_updates;
      return;
    }
    update_batch();
  }

  void synchronize_device() {
    if (m_device.is_cuda()) torch::cuda::synchronize();
  }

  // The collectives' share of the update (DistributedOptions::time_collectives): collectives.json.
  void write_collective_timing() {
    nlohmann::json j;
    const double n = double(std::max<int64_t>(1, m_timed_updates));
    j["world_size"] = m_world;
    j["backend"] = m_pg->backend();
    j["device"] = m_config.device;
    j["encoder"] = encoder_kind_name(m_config.encoder);
    j["size"] = model_size_name(m_config.size);
    j["batch_per_rank"] = m_local_batch;
    j["updates_timed"] = m_timed_updates;
    j["all_reduces_per_update"] = double(m_update_all_reduces) / n;
    j["all_reduce_bytes_per_update"] = double(m_update_all_reduce_bytes) / n;
    j["all_reduce_ms_per_update"] = 1e3 * m_update_all_reduce_seconds / n;
    j["update_ms"] = 1e3 * m_update_seconds / n;
    j["all_reduce_fraction_of_update"] = m_update_seconds > 0 ? m_update_all_reduce_seconds / m_update_seconds : 0.0;
    write_file_atomically((fs::path(m_config.out) / "collectives.json").string(), j.dump(2) + "\n");
    std::fprintf(stderr, "collectives: %.0f all-reduces of %.0f bytes per update, %.3f ms of %.3f ms per update (%s, %d ranks)\n",
                 double(m_update_all_reduces) / n, double(m_update_all_reduce_bytes) / n,
                 1e3 * m_update_all_reduce_seconds / n, 1e3 * m_update_seconds / n, m_pg->backend().c_str(), m_world);
  }

  void update_batch() {
    const torch::Tensor host_idx = sample_indices(m_config.seed, m_rank, m_updates, m_local_batch, m_replay->size());
    const torch::Tensor idx = host_idx.to(m_device);
    const torch::Tensor ids = m_replay->map_id.index_select(0, idx).contiguous();
    const torch::Tensor x = m_replay->x.index_select(0, idx).contiguous();
    torch::Tensor g = m_replay->g.index_select(0, idx).contiguous();
    torch::Tensor term = m_replay->term.index_select(0, idx);
    torch::Tensor x2 = m_replay->x2.index_select(0, idx);
    torch::Tensor reward = m_replay->r.index_select(0, idx);
    torch::Tensor action = m_replay->a.index_select(0, idx);
    const torch::Tensor gamma = torch::full({}, discount(), torch::TensorOptions().dtype(torch::kFloat32).device(m_device));
    torch::Tensor bootstrap_discount = gamma;
    if (m_config.hindsight_fraction > 0) relabel_goals(host_idx, x, x2, &g, &action, &reward, &term);
    if (m_config.n_step > 1) {
      const NStepTargets t = n_step_targets_of(host_idx, idx);
      reward = t.reward;
      term = t.terminated;
      x2 = t.x2;
      bootstrap_discount = t.discount;
    }
    // a terminated transition's x' is not bootstrapped from; one exactly at
    // its goal has no ego frame, so it is observed from x instead
    x2 = torch::where((x2 == g).all(1, true), x, x2).contiguous();
    observe_states_with(*m_env, ids, x, g, &m_obs_out);
    observe_states_with(*m_env, ids, x2, g, &m_next_obs_out);
    Batch batch;
    batch.obs = control(obs_from(m_obs_out));
    batch.next_obs = control(obs_from(m_next_obs_out));
    batch.action = action;
    batch.reward = reward;
    batch.terminated = term;
    batch.discount = bootstrap_discount;
    const UpdateNoise noise = m_agent->draw_noise(m_local_batch);
    const UpdateStats s = m_graphed_update ? m_graphed_update->update(batch, noise) : m_agent->update(batch, noise);
    const torch::Tensor row = torch::stack({s.critic_loss, s.actor_loss, s.temperature_loss, s.alpha, s.entropy, s.q1,
                                            gamma})
                                  .to(torch::kFloat64);
    m_interval.loss_sums += row;
    m_interval.dropped_sum += s.dropped_triangles.to(torch::kFloat64);
    const torch::Tensor finite = torch::isfinite(row.narrow(0, 0, 6)).all();
    m_first_bad_update = torch::where((m_first_bad_update < 0) & finite.logical_not(),
                                      torch::full({}, m_updates, m_first_bad_update.options()), m_first_bad_update);
    ++m_updates;
    ++m_interval.updates;
  }

  static std::vector<int64_t> rows_of(const torch::Tensor& host_idx) {
    const torch::Tensor i = host_idx.to(torch::kInt64).contiguous();
    return std::vector<int64_t>(i.data_ptr<int64_t>(), i.data_ptr<int64_t>() + i.numel());
  }

  // Hindsight goals (learn/hindsight.h) for the sampled rows `host_idx` (on the host).
  void relabel_goals(const torch::Tensor& host_idx, const torch::Tensor& x,
                     const torch::Tensor& x2, torch::Tensor* g, torch::Tensor* action, torch::Tensor* reward,
                     torch::Tensor* term) {
    const std::vector<int64_t> later = hindsight_rows(rows_of(host_idx), m_replay->step_in_episode, m_replay->ring(),
                                                      m_config.hindsight_fraction, m_config.seed, m_rank, m_updates);
    torch::Tensor source = torch::tensor(later, torch::kInt64);
    const torch::Tensor drawn = source >= 0;
    source = torch::where(drawn, source, host_idx).to(m_device);
    Transitions t{x, *g, *action, *reward, *term, x2};
    t = relabel_goals_to(t, m_replay->x2.index_select(0, source), drawn.to(m_device), m_epsilon);
    *g = t.goal;
    *action = t.action;
    *reward = t.reward;
    *term = t.terminated;
  }

  // n-step returns (learn/n_step.h) for the sampled rows.
  NStepTargets n_step_targets_of(const torch::Tensor& host_idx, const torch::Tensor& idx) {
    const std::vector<int64_t> spans =
        n_step_spans(rows_of(host_idx), m_replay->step_in_episode, m_replay->ring(), m_config.n_step);
    return n_step_targets({m_replay->r, m_replay->term, m_replay->x2}, m_replay->ring(), idx,
                          torch::tensor(spans, torch::kInt64).to(m_device), m_config.n_step, discount());
  }

  static ObsBatch obs_from(const std::map<std::string, torch::Tensor>& out) {
    std::map<std::string, torch::Tensor> named;
    for (const auto& [k, v] : out) named["obs/" + k] = v;
    return obs_batch_from(named);
  }

  // Stops the run on a non-finite loss or parameter, keeping the last good checkpoint.
  void check_finite() {
    int64_t bad = m_first_bad_update.item<int64_t>();
    if (m_pg) {
      // every rank stops together: a loss that is not finite on one rank's
      // batch stops them all (the averaged gradients reach every replica)
      bool parameters_bad = false;
      for (auto* module : {static_cast<torch::nn::Module*>(m_agent->actor().get()),
                           static_cast<torch::nn::Module*>(m_agent->critic().get())}) {
        for (const auto& p : module->named_parameters()) parameters_bad |= !torch::isfinite(p.value()).all().item<bool>();
      }
      torch::Tensor flags = torch::tensor(std::vector<int64_t>{bad, parameters_bad ? 1 : 0}, torch::kInt64);
      m_pg->all_reduce_max(flags);
      const int64_t any_bad = flags[0].item<int64_t>();
      if (any_bad >= 0 && bad < 0) {
        throw Error("training diverged: a loss was not finite on another rank at update " + std::to_string(any_bad) +
                    " (before environment step " + std::to_string(m_env_steps) + "); the last good checkpoint is " +
                    (m_last_checkpoint.empty() ? "none" : m_last_checkpoint));
      }
      if (flags[1].item<int64_t>() == 0 && any_bad < 0) return;
    }
    if (bad >= 0) {
      throw Error("training diverged: a loss was not finite at update " + std::to_string(bad) +
                  " (before environment step " + std::to_string(m_env_steps) +
                  "); the last good checkpoint is " + (m_last_checkpoint.empty() ? "none" : m_last_checkpoint));
    }
    for (auto* module : {static_cast<torch::nn::Module*>(m_agent->actor().get()),
                         static_cast<torch::nn::Module*>(m_agent->critic().get())}) {
      for (const auto& p : module->named_parameters()) {
        if (!torch::isfinite(p.value()).all().item<bool>()) {
          throw Error("training diverged: parameter " + p.key() + " is not finite at environment step " +
                      std::to_string(m_env_steps) + "; the last good checkpoint is " +
                      (m_last_checkpoint.empty() ? "none" : m_last_checkpoint));
        }
      }
    }
  }

  void log_row() {
    const EnvStats st = m_env->stats();
    const double seconds = now_seconds() - m_segment_start + m_interval.seconds;
    torch::Tensor sums = m_interval.loss_sums.to(torch::kCPU);
    const int64_t resets = st.resets - m_interval.resets_before;
    const int64_t fresh_resets = st.fresh_resets - m_interval.fresh_before;
    double curriculum = double(m_env->curriculum().mean);
    int64_t replay_bytes = m_replay->bytes();
    Interval in = m_interval;  // its counts: this rank's, or (data-parallel) every rank's
    double fresh = resets > 0 ? double(fresh_resets) / double(resets) : 0.0;
    if (m_pg) {
      // every rank's episodes and resets; the means of curriculum and losses over ranks
      const double W = double(m_world);
      torch::Tensor all = torch::cat({torch::tensor(std::vector<double>{double(in.episodes), double(in.successes),
                                                                        double(in.collisions), double(in.timeouts),
                                                                        double(in.length_sum), curriculum,
                                                                        double(fresh_resets), double(resets),
                                                                        double(replay_bytes)},
                                                    torch::kFloat64),
                                      sums});
      m_pg->all_reduce_sum(all);
      const double* a = all.data_ptr<double>();
      in.episodes = int64_t(a[0]);
      in.successes = int64_t(a[1]);
      in.collisions = int64_t(a[2]);
      in.timeouts = int64_t(a[3]);
      in.length_sum = int64_t(a[4]);
      curriculum = a[5] / W;
      fresh = a[7] > 0 ? a[6] / a[7] : 0.0;
      replay_bytes = int64_t(a[8]);
      sums = all.narrow(0, 9, 7) / W;
      m_last_curriculum_mean = curriculum;
    }
    const double* l = sums.data_ptr<double>();
    const double dropped = m_interval.dropped_sum.item<double>();  // rank 0's (data-parallel updates pack exactly)
    const double u = double(std::max<int64_t>(1, in.updates));
    const double e = double(std::max<int64_t>(1, in.episodes));
    auto nan_if_none = [&](double v) { return in.updates ? v : NAN; };
    m_last_success_rate = double(in.successes) / e;
    const EnvStats kept = st;
    auto next_interval = [&] {
      m_interval = Interval{};
      m_interval.loss_sums = torch::zeros({7}, torch::TensorOptions().dtype(torch::kFloat64).device(m_device));
      m_interval.dropped_sum = torch::zeros({}, torch::TensorOptions().dtype(torch::kFloat64).device(m_device));
      m_interval.fresh_before = kept.fresh_resets;
      m_interval.resets_before = kept.resets;
      m_segment_start = now_seconds();
    };
    if (m_rank != 0) {  // metrics.csv is rank 0's
      next_interval();
      return;
    }
    char row[1024];
    std::snprintf(row, sizeof row,
                  "%lld,%.3f,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%lld,%lld,%.6g\n",
                  (long long)m_env_steps, m_wall_before + (now_seconds() - m_run_start),
                  double(in.env_steps) / std::max(seconds, 1e-9), double(in.updates) / std::max(seconds, 1e-9),
                  curriculum, m_last_success_rate, double(in.collisions) / e,
                  double(in.timeouts) / e, double(in.length_sum) / e, nan_if_none(l[0] / u),
                  nan_if_none(l[1] / u), nan_if_none(l[2] / u), nan_if_none(l[3] / u), nan_if_none(l[4] / u),
                  nan_if_none(l[5] / u), discount(), fresh, (long long)replay_bytes, (long long)m_updates,
                  nan_if_none(dropped / u));
    std::ofstream(metrics_path(), std::ios::app) << row;
    next_interval();
  }

  // One process: checkpoints/step-N holds everything. Data-parallel: rank 0's
  // checkpoints/step-N holds the agent (networks, optimisers: the same on
  // every rank), the world size and rank 0's own parts; rank r's
  // ranks/rank-r/checkpoints/step-N holds its env, replay shard, trainer
  // state and sampling generator. The shards are written first; rank 0's
  // folder, written after a barrier, marks the whole checkpoint complete,
  // and the shards of older ones are pruned only after a second barrier.
  void write_checkpoint_now() {
    // Each part streams to its files as it is serialised: the replay is never
    // held a second time as one archive in memory.
    const std::string name = checkpoint_folder_name(m_env_steps);
    const std::string dir = (checkpoints_folder() / name).string();
    CheckpointWriter writer(dir);
    const auto stream_to = [&writer](const char* blob) {
      return [&writer, blob](const void* data, size_t n) {
        writer.write(blob, data, n);
        return n;
      };
    };
    const std::vector<uint8_t> env = serialize_env_state(m_env->save_state());
    writer.write("env", env.data(), env.size());
    if (m_rank == 0) {
      torch::serialize::OutputArchive ar;
      m_agent->save(ar);
      ar.save_to(stream_to("agent"));
    }
    if (m_pg && m_rank == 0) {
      nlohmann::json world;
      world["world_size"] = m_world;
      world["backend"] = m_pg->backend();
      const std::string text = world.dump();
      writer.write("world", text.data(), text.size());
    }
    {
      torch::serialize::OutputArchive ar;
      m_replay->save(ar);
      ar.save_to(stream_to("replay"));
    }
    torch::serialize::OutputArchive ar;
    ar.write("env_steps", torch::tensor(m_env_steps, torch::kInt64));
    ar.write("updates", torch::tensor(m_updates, torch::kInt64));
    ar.write("carried", torch::tensor(m_carried, torch::kFloat64));
    ar.write("wall_seconds", torch::tensor(m_wall_before + (now_seconds() - m_run_start), torch::kFloat64));
    ar.write("action_generator", m_action_generator.get_state());
    ar.write("episode_length", m_episode_length.to(torch::kCPU));
    ar.write("first_bad_update", m_first_bad_update.to(torch::kCPU));
    std::vector<int64_t> counts;
    m_interval.for_each_count([&](int64_t& x) { counts.push_back(x); });
    ar.write("interval_counts", torch::tensor(counts, torch::kInt64));
    ar.write("interval_seconds", torch::tensor(m_interval.seconds + (now_seconds() - m_segment_start), torch::kFloat64));
    ar.write("interval_losses", m_interval.loss_sums.to(torch::kCPU));
    ar.write("interval_dropped", m_interval.dropped_sum.to(torch::kCPU));
    std::vector<int32_t> used(m_map_ids_used.begin(), m_map_ids_used.end());
    ar.write("map_ids_used", torch::tensor(used, torch::kInt32));
    if (m_rank != 0) ar.write("agent_generator", m_agent->generator().get_state());
    ar.save_to(stream_to("trainer"));
    if (m_rank != 0) writer.commit();
    if (m_pg) m_pg->barrier();  // every shard is complete
    if (m_rank == 0) {
      writer.commit();
      prune_checkpoints(checkpoints_folder().string(), m_config.keep_checkpoints);
    }
    if (m_pg) m_pg->barrier();  // rank 0's folder is complete: older shards may go
    if (m_rank != 0) prune_checkpoints(checkpoints_folder().string(), m_config.keep_checkpoints);
    m_last_checkpoint = (fs::path(m_config.out) / "checkpoints" / name).string();
    // the map ids this rank's environments used (ID-Seen evaluation of an unbounded run)
    nlohmann::json ids = used;
    write_file_atomically((own_folder() / "map_ids.json").string(), ids.dump() + "\n");
  }

  void progress(int64_t total) {
    const double elapsed = now_seconds() - m_run_start;
    const double rate = double(m_env_steps - m_steps_at_start) / std::max(elapsed, 1e-9);
    const double eta = rate > 0 ? double(total - m_env_steps) / rate : 0;
    std::fprintf(stderr, "\r[%lld/%lld] %.0f env-steps/s, ETA %.0f s, curriculum %.3f, success %.3f   ",
                 (long long)m_env_steps, (long long)total, rate, eta, double(m_env->curriculum().mean),
                 m_last_success_rate);
  }

  TrainConfig m_config;
  ProcessGroup* m_pg = nullptr;  // data-parallel runs
  int32_t m_rank = 0, m_world = 1;
  int64_t m_local_envs, m_local_batch;  // this rank's share of envs and batch
  bool m_time_updates = false;
  int64_t m_timed_updates = 0, m_update_all_reduces = 0, m_update_all_reduce_bytes = 0;
  double m_update_seconds = 0, m_update_all_reduce_seconds = 0;
  double m_last_curriculum_mean = 0;
  torch::Device m_device;
  bool m_graphed;  // updates replayed as a CUDA graph (TrainConfig::cuda_graph)
  ModelConfig m_model;
  std::unique_ptr<BatchEnv> m_env;
  std::unique_ptr<SacAgent> m_agent;
  std::unique_ptr<GraphedUpdate> m_graphed_update;  // reads m_agent's tensors: destroyed first
  std::unique_ptr<Replay> m_replay;
  at::Generator m_action_generator;
  std::map<std::string, torch::Tensor> m_tensors, m_obs_out, m_next_obs_out;
  torch::Tensor m_episode_length, m_first_bad_update;
  float m_epsilon = 0;  // the task's goal radius (hindsight rewards)
  Interval m_interval;
  std::set<int32_t> m_map_ids_used;
  int64_t m_env_steps = 0, m_updates = 0;
  double m_carried = 0, m_wall_before = 0, m_last_success_rate = 0;
  double m_run_start = now_seconds(), m_segment_start = now_seconds();
  int64_t m_steps_at_start = 0;
  std::string m_last_checkpoint;

 public:
  void mark_start() {
    m_run_start = now_seconds();
    m_segment_start = m_run_start;
    m_steps_at_start = m_env_steps;
  }
};

}  // namespace


namespace {

// Where a data-parallel run may not go: envs and batch split evenly, a rank
// holds at least one step of its envs, at most 2^24 environments a rank.
void validate_world(const TrainConfig& c, int32_t world) {
  if (world <= 1) return;
  auto reject = [&](const std::string& what) {
    throw Error("invalid training setting for world size " + std::to_string(world) + ": " + what);
  };
  const std::string w = std::to_string(world);
  if (c.envs % world != 0) reject("envs = " + std::to_string(c.envs) + " is not a multiple of " + w + " (each rank steps envs / world size environments)");
  if (c.batch % world != 0) reject("batch = " + std::to_string(c.batch) + " is not a multiple of " + w + " (each rank draws batch / world size transitions)");
  if (c.replay / world < c.envs / world) reject("replay = " + std::to_string(c.replay) + " leaves a rank less than one step of its envs");
  if (c.envs / world > (int64_t(1) << 24)) reject("envs / world size must be <= 2^24");
}

// The first setting in which two configuration JSONs differ.
std::string first_difference(const std::string& mine, const std::string& theirs) {
  const nlohmann::json a = nlohmann::json::parse(mine), b = nlohmann::json::parse(theirs);
  for (auto it = a.begin(); it != a.end(); ++it) {
    if (!b.contains(it.key()) || b.at(it.key()) != it.value()) {
      return "\"" + it.key() + "\" = " + it.value().dump() + " here, " +
             (b.contains(it.key()) ? b.at(it.key()).dump() : std::string("absent")) + " on rank 0";
    }
  }
  return "the settings' text";
}

// Binds this rank's GPU before any CUDA work: device LOCAL_RANK (Gloo may
// share one GPU among ranks; NCCL needs one GPU per process).
torch::Device bind_device(const TrainConfig& c, const DataParallel& parallel) {
  if (c.device != "cuda") return torch::kCPU;
  if (!parallel.launch) return torch::Device(torch::kCUDA);
  const LaunchInfo& l = *parallel.launch;
  const int64_t count = int64_t(torch::cuda::device_count());
  const bool nccl = parallel.options.backend == "nccl" || (parallel.options.backend == "auto" && nccl_available());
  int64_t index = l.local_rank;
  if (index >= count) {
    if (nccl) {
      throw Error("rank " + std::to_string(l.rank) + ": LOCAL_RANK = " + std::to_string(l.local_rank) + " but this host has " +
                  std::to_string(count) + " CUDA device(s): NCCL needs a GPU per process (--dist-backend gloo shares GPUs)");
    }
    index %= count;
  }
#if defined(HEXNAV_TORCH_CUDA)
  c10::cuda::set_device(c10::DeviceIndex(index));
#endif
  return torch::Device(torch::kCUDA, c10::DeviceIndex(index));
}

// Runs `body` on a data-parallel rank: an error of this rank's own is
// reported to the others (they stop, naming it) and carries "rank R: ".
template <class Body>
TrainResult as_rank(ProcessGroup& pg, Body body) {
  try {
    return body();
  } catch (const std::exception& e) {
    const std::string what = e.what();
    pg.report_failure(what);
    if (what.rfind("rank ", 0) == 0) throw;
    throw Error("rank " + std::to_string(pg.rank()) + ": " + what);
  }
}

// The world size a checkpoint was written by (no "world" part: one process).
int32_t world_size_of(const CheckpointBlobs& blobs) {
  if (!blobs.count("world")) return 1;
  const std::vector<uint8_t>& b = blobs.at("world");
  return nlohmann::json::parse(b.begin(), b.end()).at("world_size").get<int32_t>();
}

std::string world_mismatch(const std::string& run_dir, int32_t saved, int32_t now) {
  const std::string n = std::to_string(saved);
  return "resume: the run in " + run_dir + " was trained by " + n + " process" + (saved == 1 ? "" : "es") +
         " (world size " + n + "), this launch has world size " + std::to_string(now) +
         ": resume it with the same number of processes (" +
         (saved == 1 ? std::string("hexnav train --resume, without --nproc or torchrun")
                     : "hexnav train --nproc " + n + " --resume, or torchrun --nproc-per-node " + n) + ")";
}

struct Chosen {
  std::string checkpoint;  // its folder
  CheckpointBlobs blobs;
};

// The newest checkpoint of `run_dir` that reads back whole.
Chosen newest_readable_checkpoint(const std::string& run_dir) {
  const std::vector<std::string> checkpoints = list_checkpoints((fs::path(run_dir) / "checkpoints").string());
  if (checkpoints.empty()) throw Error("resume: " + run_dir + " has no complete checkpoint");
  std::string failures;
  std::vector<std::string> damaged;
  for (auto it = checkpoints.rbegin(); it != checkpoints.rend(); ++it) {
    try {
      Chosen chosen{*it, read_checkpoint(*it)};
      // the damaged newer ones are set aside (kept, no longer counted or
      // pruned in place of a good one), with a warning
      for (const std::string& bad : damaged) {
        const std::string aside = bad + ".damaged";
        remove_tree(aside);
        std::error_code ec;
        fs::rename(bad, aside, ec);
        std::cerr << "hexnav: warning: checkpoint " << bad << " does not read back; resuming from " << *it
                  << (ec ? "" : "; the damaged one is kept as " + aside) << failures << "\n";
      }
      return chosen;
    } catch (const Error& e) {
      failures += std::string("\n  ") + e.what();
      damaged.push_back(*it);
    }
  }
  throw Error("resume: no checkpoint of " + run_dir + " reads back whole:" + failures);
}

// A resume's --steps must go past the checkpoint it continues.
void check_more_steps(int64_t steps, const std::string& checkpoint) {
  const int64_t at = checkpoint_env_steps(checkpoint);
  if (steps > 0 && steps <= at) {
    throw Error("resume: --steps " + std::to_string(steps) + " is not past the run's " + std::to_string(at) +
                " environment steps (checkpoint " + checkpoint + "): give more steps to train further");
  }
}

TrainConfig read_run_config(const std::string& run_dir, int64_t steps) {
  std::ifstream in((fs::path(run_dir) / "config.json").string());
  if (!in) throw Error("resume: " + run_dir + " has no config.json (not a run folder)");
  std::stringstream text;
  text << in.rdbuf();
  TrainConfig config = train_config_from_json(text.str());
  config.out = run_dir;
  if (steps > 0) config.steps = steps;
  return config;
}

}  // namespace

TrainResult train(const TrainConfig& config, const DataParallel& parallel) {
  if (!parallel.launch) {
    validate(config);
    check_new_run_folder(config.out);
    const RunFolderLock lock(config.out);
    if (!list_checkpoints((fs::path(config.out) / "checkpoints").string()).empty()) {
      throw Error("output folder " + config.out + " holds a run already: resume it with --resume, or choose another");
    }
    Run run(config, nullptr, parallel.options, bind_device(config, parallel));
    run.start_folder();
    run.mark_start();
    return run.run_to(config.steps);
  }
  std::unique_ptr<ProcessGroup> pg = ProcessGroup::join(*parallel.launch, parallel.options);
  return as_rank(*pg, [&] {
    // every rank trains rank 0's settings; a launch that gave them others is an error
    TrainConfig mine = config;
    mine.progress = false;
    const std::string text = train_config_json(mine);
    const std::string root = pg->shared("config", text);
    if (root != text) {
      throw Error("rank " + std::to_string(pg->rank()) + "'s settings differ from rank 0's (every rank needs the same " +
                  "command line): " + first_difference(text, root));
    }
    validate(config);
    validate_world(config, pg->world_size());
    // rank 0 judges the folder before any rank writes into it (the others' folders lie inside)
    std::string refused;
    if (pg->rank() == 0) {
      try {
        check_new_run_folder(config.out);
      } catch (const Error& e) {
        refused = e.what();
      }
    }
    refused = pg->shared("new-folder", refused);
    if (!refused.empty()) throw Error(pg->rank() == 0 ? refused : "rank 0 refused the output folder: " + refused);
    const RunFolderLock lock(rank_folder(config.out, pg->rank()).string());
    const fs::path own = rank_folder(config.out, pg->rank()) / "checkpoints";
    if (!list_checkpoints(own.string()).empty()) {
      throw Error("output folder " + config.out + " holds a run already (" + own.string() +
                  "): resume it with --resume, or choose another");
    }
    const torch::Device device = bind_device(config, parallel);
    pg->start_collectives(device);
    Run run(config, pg.get(), parallel.options, device);
    run.start_folder();
    run.mark_start();
    TrainResult r = run.run_to(config.steps);
    pg->barrier();  // every rank has finished
    return r;
  });
}

TrainResult resume(const std::string& run_dir, int64_t steps, const DataParallel& parallel) {
  if (!parallel.launch) {
    TrainConfig config = read_run_config(run_dir, steps);
    validate(config);
    const RunFolderLock lock(run_dir);
    remove_partial_checkpoints((fs::path(run_dir) / "checkpoints").string());
    Chosen chosen = newest_readable_checkpoint(run_dir);
    check_more_steps(steps, chosen.checkpoint);
    const int32_t saved = world_size_of(chosen.blobs);
    if (saved != 1) throw Error(world_mismatch(run_dir, saved, 1));
    if (!chosen.blobs.count("agent")) throw Error("checkpoint " + chosen.checkpoint + " has no agent part");
    Run run(config, nullptr, parallel.options, bind_device(config, parallel));
    run.restore(chosen.checkpoint, chosen.blobs, chosen.blobs.at("agent"));
    write_file_atomically((fs::path(run_dir) / "config.json").string(), train_config_json(config) + "\n");
    run.mark_start();
    return run.run_to(config.steps);
  }
  std::unique_ptr<ProcessGroup> pg = ProcessGroup::join(*parallel.launch, parallel.options);
  return as_rank(*pg, [&] {
    const int32_t rank = pg->rank(), world = pg->world_size();
    // Rank 0 chooses the checkpoint; every rank resumes rank 0's settings.
    Chosen chosen;
    nlohmann::json plan;
    if (rank == 0) {
      try {
        const TrainConfig config = read_run_config(run_dir, steps);
        validate(config);
        check_writable_folder(run_dir);
        chosen = newest_readable_checkpoint(run_dir);
        check_more_steps(steps, chosen.checkpoint);
        const int32_t saved = world_size_of(chosen.blobs);
        if (saved != world) throw Error(world_mismatch(run_dir, saved, world));
        if (!chosen.blobs.count("agent")) throw Error("checkpoint " + chosen.checkpoint + " has no agent part");
        plan["config"] = train_config_json(config);
        plan["checkpoint"] = fs::path(chosen.checkpoint).filename().string();
      } catch (const Error& e) {
        plan["error"] = e.what();
      }
    }
    plan = nlohmann::json::parse(pg->shared("resume", plan.dump()));
    if (plan.contains("error")) {
      throw Error(rank == 0 ? plan.at("error").get<std::string>()
                            : "rank 0 cannot resume " + run_dir + ": " + plan.at("error").get<std::string>());
    }
    TrainConfig config = train_config_from_json(plan.at("config").get<std::string>());
    config.out = run_dir;
    validate(config);
    validate_world(config, world);
    const RunFolderLock lock(rank_folder(run_dir, rank).string());
    const std::string name = plan.at("checkpoint").get<std::string>();
    if (rank != 0) {
      const fs::path shards = rank_folder(run_dir, rank) / "checkpoints";
      check_writable_folder(shards.string());
      const std::string shard = (shards / name).string();
      try {
        chosen = {shard, read_checkpoint(shard)};
      } catch (const Error& e) {
        throw Error("cannot resume from " + name + ": this rank's shard does not read back (" + e.what() + ")");
      }
      // shards newer than the checkpoint (a write that rank 0 never completed) go
      for (const std::string& other : list_checkpoints(shards.string())) {
        if (fs::path(other).filename().string() <= name) continue;
        if (const std::string failed = remove_tree(other); !failed.empty()) throw Error(failed);
      }
    }
    const torch::Device device = bind_device(config, parallel);
    pg->start_collectives(device);
    Run run(config, pg.get(), parallel.options, device);
    std::vector<uint8_t> agent = rank == 0 ? chosen.blobs.at("agent") : std::vector<uint8_t>{};
    pg->broadcast_bytes(agent, 0);
    run.restore(chosen.checkpoint, chosen.blobs, agent);
    write_file_atomically((rank_folder(run_dir, rank) / "config.json").string(), train_config_json(config) + "\n");
    run.mark_start();
    TrainResult r = run.run_to(config.steps);
    pg->barrier();
    return r;
  });
}

}  // namespace hexnav::learn
