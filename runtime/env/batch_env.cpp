#include "env/batch_env.h"

#include "core/error.h"
#include "obs/features.h"

namespace hexnav {

BufferView BatchEnv::buffer(const std::string& name) {
  for (BufferView& b : buffers()) {
    if (b.name == name) return b;
  }
  throw Error("no buffer named \"" + name + "\"");
}

StepParams step_params_of(const EnvConfig& c, uint64_t seed) {
  StepParams sp;
  sp.alpha = c.task.alpha;
  sp.epsilon = c.task.epsilon;
  sp.t_max = c.task.t_max;
  sp.clearance = c.task.alpha / 4.0f;
  sp.tries_per_level = c.reset.tries_per_level;
  sp.fixed_difficulty = c.reset.fixed_difficulty;
  sp.seed = seed;
  return sp;
}

EnvStats stats_from_totals(const int64_t* t) {
  EnvStats s;
  s.steps = t[0];
  s.resets = t[1];
  s.collisions = t[2];
  s.successes = t[3];
  s.truncations = t[4];
  s.fresh_resets = t[5];
  return s;
}

std::vector<BufferView> state_layout(const EnvConfig& c) {
  const int64_t B = c.num_envs;
  auto view = [](const char* name, DType t, std::vector<int64_t> shape) { return make_buffer_view(name, t, shape); };
  return {
      view("state/position", DType::float32, {B, 2}), view("state/goal", DType::float32, {B, 2}),
      view("state/map_slot", DType::int32, {B}),      view("state/map_id", DType::int32, {B}),
      view("state/step_count", DType::int32, {B}),    view("state/episode", DType::uint32, {B}),
      view("state/difficulty", DType::float32, {B}),  view("outcome", DType::uint8, {B}),
      view("reward", DType::float32, {B}),            view("terminated", DType::uint8, {B}),
      view("truncated", DType::uint8, {B}),           view("final/position", DType::float32, {B, 2}),
      view("final/goal", DType::float32, {B, 2}),     view("final/map_id", DType::int32, {B}),
  };
}

EnvArrays env_arrays_of(const std::vector<BufferView>& buffers) {
  auto find = [&](const char* name) -> void* {
    for (const BufferView& b : buffers) {
      if (b.name == name) return b.data;
    }
    throw Error(std::string("internal: no buffer ") + name);
  };
  EnvArrays s;
  s.position = static_cast<Vec2*>(find("state/position"));
  s.goal = static_cast<Vec2*>(find("state/goal"));
  s.map_slot = static_cast<int32_t*>(find("state/map_slot"));
  s.map_id = static_cast<int32_t*>(find("state/map_id"));
  s.step_count = static_cast<int32_t*>(find("state/step_count"));
  s.episode = static_cast<uint32_t*>(find("state/episode"));
  s.difficulty = static_cast<float*>(find("state/difficulty"));
  s.outcome = static_cast<uint8_t*>(find("outcome"));
  s.reward = static_cast<float*>(find("reward"));
  s.terminated = static_cast<uint8_t*>(find("terminated"));
  s.truncated = static_cast<uint8_t*>(find("truncated"));
  s.final_position = static_cast<Vec2*>(find("final/position"));
  s.final_goal = static_cast<Vec2*>(find("final/goal"));
  s.final_map_id = static_cast<int32_t*>(find("final/map_id"));
  return s;
}

void check_state_observation_outputs(const EnvConfig& config, int64_t n, const std::vector<BufferView>& out,
                                     DeviceKind device) {
  const std::vector<BufferView> want = observation_layout(config, n);
  if (out.size() != want.size()) {
    throw Error("observe_states: " + std::to_string(out.size()) + " output buffers given, the observation needs " +
                std::to_string(want.size()));
  }
  auto shape_of = [](const std::vector<int64_t>& s) {
    std::string t = "[";
    for (size_t i = 0; i < s.size(); ++i) t += (i ? ", " : "") + std::to_string(s[i]);
    return t + "]";
  };
  for (size_t i = 0; i < want.size(); ++i) {
    const BufferView &o = out[i], &w = want[i];
    std::string problem;
    if (o.name != w.name) {
      problem = "is named \"" + o.name + "\"";
    } else if (o.dtype != w.dtype) {
      problem = std::string("has dtype ") + dtype_name(o.dtype) + ", expected " + dtype_name(w.dtype);
    } else if (o.shape != w.shape) {
      problem = "has shape " + shape_of(o.shape) + ", expected " + shape_of(w.shape);
    } else if (o.device != device) {
      problem = std::string("is on the ") + (o.device == DeviceKind::cpu ? "cpu" : "cuda") + ", the backend on the " +
                (device == DeviceKind::cpu ? "cpu" : "cuda");
    } else if (!o.data && n > 0) {
      problem = "is a null pointer";
    }
    if (!problem.empty()) throw Error("observe_states: output " + std::to_string(i) + " (" + w.name + ") " + problem);
  }
}

std::vector<BufferView> observation_layout(const EnvConfig& c, int64_t rows) {
  const int64_t B = rows < 0 ? c.num_envs : rows;
  auto view = [](const char* name, DType t, std::vector<int64_t> shape) { return make_buffer_view(name, t, shape); };
  std::vector<BufferView> out;
  switch (c.obs) {
    case ObsKind::none:
      break;
    case ObsKind::hex:
      out.push_back(view("obs/E", DType::float32, {B, c.hex.M, c.hex.K_cell, kTriangleFeatures}));
      out.push_back(view("obs/tri_mask", DType::uint8, {B, c.hex.M, c.hex.K_cell}));
      out.push_back(view("obs/centers", DType::float32, {B, c.hex.M, 2}));
      out.push_back(view("obs/cell_mask", DType::uint8, {B, c.hex.M}));
      out.push_back(view("obs/nav", DType::float32, {B, kNavFeatures}));
      break;
    case ObsKind::tris:
      out.push_back(view("obs/T", DType::float32, {B, c.tris.n_max, kTriangleFeatures}));
      out.push_back(view("obs/mask", DType::uint8, {B, c.tris.n_max}));
      out.push_back(view("obs/nav", DType::float32, {B, kNavFeatures}));
      break;
    case ObsKind::raster:
      out.push_back(view("obs/global", DType::float32, {B, 4, c.raster.G, c.raster.G}));
      out.push_back(view("obs/local", DType::float32, {B, 4, c.raster.P, c.raster.P}));
      out.push_back(view("obs/nav", DType::float32, {B, kNavFeatures}));
      break;
  }
  return out;
}

}  // namespace hexnav
