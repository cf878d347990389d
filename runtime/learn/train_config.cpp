#include "learn/train_config.h"

#include <cmath>
#include <limits>
#include <set>
#include <sstream>
#include <stdexcept>
#include <type_traits>

#include <nlohmann/json.hpp>
#include <torch/cuda.h>

#include "core/error.h"
#include "env/memory_budget.h"
#include "learn/autocast.h"
#include "learn/replay.h"

namespace hexnav::learn {

namespace {

// Every setting of TrainConfig once: its JSON name (that of config.json and
// --config) and its field. The JSON in both directions follows from it.
template <class Config, class F>
void for_each_train_setting(Config& c, F&& f) {
  f("encoder", c.encoder);
  f("size", c.size);
  f("device", c.device);
  f("seed", c.seed);
  f("envs", c.envs);
  f("regime", c.regime);
  f("generators", c.generators);
  f("budget", c.budget);
  f("pool_size", c.pool_size);
  f("refresh_steps", c.refresh_steps);
  f("bounded_seeds", c.bounded_seeds);
  f("t_max", c.t_max);
  f("fixed_difficulty", c.fixed_difficulty);
  f("no_sight_probability", c.no_sight_probability);
  f("num_threads", c.num_threads);
  f("steps", c.steps);
  f("batch", c.batch);
  f("updates_per_transition", c.updates_per_transition);
  f("replay", c.replay);
  f("warmup", c.warmup);
  f("actor_lr", c.actor_lr);
  f("critic_lr", c.critic_lr);
  f("alpha_lr", c.alpha_lr);
  f("initial_alpha", c.initial_alpha);
  f("target_entropy", c.target_entropy);
  f("tau", c.tau);
  f("discount_start", c.discount_start);
  f("discount_end", c.discount_end);
  f("discount_steps", c.discount_steps);
  f("hindsight_fraction", c.hindsight_fraction);
  f("n_step", c.n_step);
  f("out", c.out);
  f("log_every", c.log_every);
  f("checkpoint_every", c.checkpoint_every);
  f("keep_checkpoints", c.keep_checkpoints);
  f("progress", c.progress);
  f("zero_geometry", c.zero_geometry);
  f("cuda_graph", c.cuda_graph);
  f("token_capacity", c.token_capacity);
  f("precision", c.precision);
  f("fewer_passes", c.fewer_passes);
  f("overlap_actor", c.overlap_actor);
}

// A field as JSON (enums by their names) and back.
template <class T>
nlohmann::json json_value(const T& v) { return v; }
nlohmann::json json_value(EncoderKind v) { return encoder_kind_name(v); }
nlohmann::json json_value(ModelSize v) { return model_size_name(v); }
// Whole numbers for integer settings, numbers for real ones, booleans for
// flags: nlohmann's get would turn 16.5 into 16, true into 1 and 2^32 into 0.
template <class T>
void read_json_value(const nlohmann::json& j, T* v) {
  if constexpr (std::is_same_v<T, bool>) {
    if (!j.is_boolean()) throw std::invalid_argument("expected true or false, got " + j.dump());
  } else if constexpr (std::is_integral_v<T>) {
    bool fits = false;
    if (j.is_number_unsigned()) {  // nlohmann's kind for every integer >= 0
      fits = j.get<uint64_t>() <= uint64_t(std::numeric_limits<T>::max());
    } else if (j.is_number_integer()) {
      fits = j.get<int64_t>() >= int64_t(std::numeric_limits<T>::min());
    }
    if (!fits) {
      throw std::invalid_argument("expected a whole number in [" + std::to_string(std::numeric_limits<T>::min()) + ", " +
                                  std::to_string(std::numeric_limits<T>::max()) + "], got " + j.dump());
    }
  } else if constexpr (std::is_floating_point_v<T>) {
    if (!j.is_number()) throw std::invalid_argument("expected a number, got " + j.dump());
  }
  *v = j.get<T>();
}
void read_json_value(const nlohmann::json& j, EncoderKind* v) { *v = parse_encoder_kind(j.get<std::string>()); }
void read_json_value(const nlohmann::json& j, ModelSize* v) { *v = parse_model_size(j.get<std::string>()); }



}  // namespace

TrainConfig small_train_config(TrainConfig c) {
  c.size = ModelSize::small;
  c.batch = 32;
  c.replay = 20000;
  c.warmup = 1000;
  c.token_capacity = 64;  // of the small observation's 8 x 16 slots
  return c;
}

EnvConfig env_config_of(const TrainConfig& t) {
  const ModelConfig m = model_config(t.size);
  EnvConfig c;
  c.num_envs = t.envs;
  c.seed = t.seed;
  c.backend = t.device == "cuda" ? Backend::cuda : Backend::cpu;
  c.num_threads = t.num_threads;
  const std::string kind = observation_kind_of(t.encoder);
  c.obs = kind == "hex" ? ObsKind::hex : kind == "tris" ? ObsKind::tris : ObsKind::raster;
  c.hex.M = int32_t(m.M);
  c.hex.K_cell = int32_t(m.K_cell);
  c.tris.n_max = int32_t(m.N_max);
  c.raster.G = int32_t(m.G);
  c.raster.P = int32_t(m.P);
  c.generators = t.generators;
  c.budget = parse_budget(t.budget);
  c.regime = t.regime == "bounded" ? Regime::bounded : Regime::unbounded;
  c.pool_size = t.pool_size;
  c.refresh_steps = t.refresh_steps;
  c.bounded_seeds = t.bounded_seeds;
  c.task.t_max = t.t_max;
  c.reset.fixed_difficulty = t.fixed_difficulty;
  c.reset.no_sight_probability = t.no_sight_probability;
  return c;
}

void validate(const TrainConfig& c) {
  auto reject = [](const std::string& what) { throw Error("invalid training setting: " + what); };
  auto number_text = [](double v) {
    std::ostringstream s;
    s << v;
    return s.str();
  };
  if (c.device != "cpu" && c.device != "cuda") reject("device = \"" + c.device + "\" (expected cpu or cuda)");
  if (c.device == "cuda" && !torch::cuda::is_available()) {
    reject("device = cuda, but LibTorch sees no CUDA device (or was built without CUDA)");
  }
  if (c.regime != "bounded" && c.regime != "unbounded") reject("regime = \"" + c.regime + "\"");
  if (c.steps < 1) reject("steps = " + std::to_string(c.steps) + " must be >= 1");
  if (c.envs < 1) reject("envs = " + std::to_string(c.envs) + " must be >= 1");
  if (c.batch < 1) reject("batch = " + std::to_string(c.batch) + " must be >= 1");
  if (c.replay < c.envs) reject("replay = " + std::to_string(c.replay) + " must hold at least one step of envs");
  if (c.warmup < 0) reject("warmup = " + std::to_string(c.warmup) + " must be >= 0");
  if (!(c.updates_per_transition > 0 && std::isfinite(c.updates_per_transition))) {
    reject("updates_per_transition must be a finite number > 0");
  }
  if (c.batch > c.replay) {
    reject("batch = " + std::to_string(c.batch) + " must be <= replay = " + std::to_string(c.replay) +
           " (an update samples its batch from the replay; a larger one would never train)");
  }
  if (c.updates_per_transition > kMaxUpdatesPerTransition) {
    reject("updates_per_transition = " + number_text(c.updates_per_transition) + " must be <= " +
           number_text(kMaxUpdatesPerTransition) + " (each environment step would wait for that many updates)");
  }
  for (double v : {c.actor_lr, c.critic_lr, c.alpha_lr, c.initial_alpha, c.tau}) {
    if (!(v > 0 && std::isfinite(v))) reject("learning rates, initial_alpha and tau must be finite numbers > 0");
  }
  if (c.tau > 1) reject("tau = " + number_text(c.tau) + " must be <= 1 (the online critic's share in each target update)");
  if (!std::isfinite(c.target_entropy)) reject("target_entropy = " + number_text(c.target_entropy) + " must be finite");
  if (!(c.discount_start > 0 && c.discount_start < 1 && c.discount_end > 0 && c.discount_end < 1)) {
    reject("discounts must lie in (0, 1)");
  }
  if (c.discount_steps < 1) reject("discount_steps must be >= 1");
  if (!(c.hindsight_fraction >= 0 && c.hindsight_fraction <= 1)) {
    reject("hindsight_fraction = " + std::to_string(c.hindsight_fraction) + " must lie in [0, 1]");
  }
  if (c.n_step < 1 || c.n_step > kMaxNStep) {
    reject("n_step = " + std::to_string(c.n_step) + " must lie in [1, " + std::to_string(kMaxNStep) + "]");
  }
  if (c.n_step > 1 && c.hindsight_fraction > 0) {
    reject("n_step = " + std::to_string(c.n_step) + " with hindsight_fraction = " + std::to_string(c.hindsight_fraction) +
           ": n-step returns over relabelled goals are not supported (use one of the two)");
  }
  if (c.log_every < 1 || c.checkpoint_every < 1) reject("log_every and checkpoint_every must be >= 1");
  if (c.keep_checkpoints < 1) reject("keep_checkpoints must be >= 1");
  if (c.out.empty()) reject("out (the run folder) is empty");
  if (c.precision != "fp32" && c.precision != "tf32" && c.precision != "bf16")
    reject("precision = \"" + c.precision + "\": fp32, tf32 or bf16");
  if (c.overlap_actor && !c.fewer_passes)
    reject("overlap_actor = true needs fewer_passes = true (the actor loss reads the critic loss's encoding)");
  if (c.precision == "bf16" && (c.device != "cuda" || !bf16_autocast_available()))
    reject("precision = \"bf16\" needs device = cuda and LibTorch 2.x (this run: device = " + c.device +
           (bf16_autocast_available() ? ")" : ", LibTorch 1.x)"));
  {
    const ModelConfig m = model_config(c.size);
    if (c.token_capacity < 1 || c.token_capacity > m.M * m.K_cell)
      reject("token_capacity = " + std::to_string(c.token_capacity) + " must be 1 to " +
             std::to_string(m.M * m.K_cell) + " (the " + model_size_name(c.size) + " observation's triangle slots)");
  }
  learn::validate(model_config(c.size));
  const EnvConfig env = env_config_of(c);
  validate_config(env);
  // The trainer's own memory, before it allocates: a lower bound (the
  // networks' activations, which depend on the encoder and the batch's
  // occupancy, are not counted), against the environment's host limit.
  const int64_t limit = host_memory_limit(env);
  if (limit > 0) {
    double obs_row = 0;
    for (const BufferView& v : observation_layout(env, 1)) obs_row += double(v.bytes());
    // once: a checkpoint streams the replay's archive to its files
    const double replay = double(c.replay) * double(kReplayRowBytes);
    const double batches = 2.0 * double(c.batch) * obs_row;  // the observations of s and s'
    const double total = replay + batches + estimate_memory(env).host_bytes();
    if (total > double(limit)) {
      const auto gib = [&](double b) { return number_text(b / double(int64_t(1) << 30)) + " GiB"; };
      reject("the trainer needs at least " + gib(total) + " of host memory, over the limit of " + gib(double(limit)) +
             (env.memory_limit_bytes > 0 ? " (memory_limit_bytes)" : " (half the physical memory)") + ": replay = " +
             std::to_string(c.replay) + " transitions take " + gib(replay) + " (" + std::to_string(kReplayRowBytes) +
             " bytes each), batch = " +
             std::to_string(c.batch) + " takes " + gib(batches) + " of observations (" + number_text(obs_row) +
             " bytes each, for s and s'); lower replay or batch");
    }
  }
}

std::string train_config_json(const TrainConfig& c) {
  nlohmann::json j;
  for_each_train_setting(c, [&](const char* name, const auto& field) { j[name] = json_value(field); });
  return j.dump(2);
}

TrainConfig train_config_from_json(const std::string& text, TrainConfig c) {
  nlohmann::json j;
  std::set<std::string> keys;  // a repeated setting is an error, not nlohmann's silent last-wins
  int depth = 0;
  const nlohmann::json::parser_callback_t once = [&](int d, nlohmann::json::parse_event_t event, nlohmann::json& parsed) {
    depth = d;
    if (event == nlohmann::json::parse_event_t::key && depth == 1 && !keys.insert(parsed.get<std::string>()).second) {
      throw Error("training configuration: \"" + parsed.get<std::string>() + "\" is given twice (each setting once)");
    }
    return true;
  };
  try {
    j = nlohmann::json::parse(text, once);
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    throw Error(std::string("training configuration: not valid JSON (") + e.what() + ")");
  }
  if (!j.is_object()) throw Error("training configuration: expected a JSON object");
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string& k = it.key();
    const nlohmann::json& v = it.value();
    try {
      bool known = false;
      for_each_train_setting(c, [&](const char* name, auto& field) {
        if (k != name) return;
        read_json_value(v, &field);
        known = true;
      });
      if (!known) throw Error("training configuration: unknown setting \"" + k + "\"");
    } catch (const nlohmann::json::exception& e) {
      throw Error("training configuration: \"" + k + "\" = " + v.dump() + " has the wrong type (" + e.what() + ")");
    } catch (const std::invalid_argument& e) {
      throw Error("training configuration: \"" + k + "\": " + e.what());
    }
  }
  return c;
}

}  // namespace hexnav::learn
