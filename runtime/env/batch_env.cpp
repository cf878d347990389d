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

std::vector<BufferView> observation_layout(const EnvConfig& c) {
  const int64_t B = c.num_envs;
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
