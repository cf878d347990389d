#include "env/batch_env.h"

#include <cmath>
#include <cstring>
#include <sstream>
#include <unordered_map>

#include "core/error.h"
#include "maps/map_view.h"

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
  sp.clearance = sampler_clearance(c.task);
  sp.tries_per_level = c.reset.tries_per_level;
  sp.fixed_difficulty = c.reset.fixed_difficulty;
  sp.no_sight_probability = c.reset.no_sight_probability;
  sp.goal_in_start_component = c.reset.goal_in_start_component;
  sp.seed = seed;
  sp.rank = c.rank;
  return sp;
}

StatePlacement check_set_state(int32_t B, const MapPool& pool, const int32_t* env_indices, const float* positions,
                               const float* goals, const int32_t* map_ids, int64_t n) {
  if (n < 0) throw Error("set_state: n = " + std::to_string(n) + " must be >= 0");
  if (n > 0 && (!env_indices || !positions || !goals || !map_ids)) throw Error("set_state: an input is a null pointer");
  std::unordered_map<int32_t, int32_t> slot_of_id;  // the pool's maps
  for (int32_t slot = pool.size() - 1; slot >= 0; --slot) slot_of_id[pool.map_id(slot)] = slot;
  std::vector<int64_t> row_of_env(size_t(B), -1);
  StatePlacement p;
  for (int64_t i = 0; i < n; ++i) {
    const int32_t e = env_indices[i], id = map_ids[i];
    const Vec2 x{positions[2 * i], positions[2 * i + 1]}, g{goals[2 * i], goals[2 * i + 1]};
    std::ostringstream msg;
    msg << "set_state: ";
    auto point = [](Vec2 v) {
      std::ostringstream s;
      s << "(" << v.x << ", " << v.y << ")";
      return s.str();
    };
    const auto slot = slot_of_id.find(id);
    if (e < 0 || e >= B) {
      msg << "env_indices[" << i << "] = " << e << " is not an environment (must be in [0, " << B << "))";
    } else if (row_of_env[size_t(e)] >= 0) {
      msg << "env_indices[" << i << "] = " << e << " repeats env_indices[" << row_of_env[size_t(e)] << "]";
    } else if (!(std::isfinite(x.x) && std::isfinite(x.y))) {
      msg << "positions[" << i << "] = " << point(x) << " is not finite";
    } else if (!(std::isfinite(g.x) && std::isfinite(g.y))) {
      msg << "goals[" << i << "] = " << point(g) << " is not finite";
    } else if (slot == slot_of_id.end()) {
      msg << "map_ids[" << i << "] = " << id << " is not one of the " << pool.size()
          << " maps the pool holds now (unknown, or not resident: state/map_id lists maps in use)";
    } else if (x == g) {
      msg << "row " << i << ": the goal " << point(g) << " equals the position, which has no ego frame";
    } else {
      const MapView view = view_of(pool.map(slot->second));
      // clearance 0: inside the closed square D and in no closed obstacle triangle
      if (!has_clearance(view, x, 0.0f)) {
        msg << "positions[" << i << "] = " << point(x) << " is outside D = [0,1]^2 or in or on an obstacle of map "
            << id;
      } else if (!has_clearance(view, g, 0.0f)) {
        msg << "goals[" << i << "] = " << point(g) << " is outside D = [0,1]^2 or in or on an obstacle of map " << id;
      } else {
        row_of_env[size_t(e)] = i;
        p.env.push_back(e);
        p.slot.push_back(slot->second);
        p.map_id.push_back(id);
        p.position.push_back(x);
        p.goal.push_back(g);
        continue;
      }
    }
    throw Error(msg.str());
  }
  return p;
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

namespace {

constexpr uint64_t kEnvStateMagic = 0x31657461746e7668ull;  // "hvntate1"

struct ByteWriter {
  std::vector<uint8_t> out;
  template <class T>
  void put(const T& v) {
    const auto* p = reinterpret_cast<const uint8_t*>(&v);
    out.insert(out.end(), p, p + sizeof(T));
  }
  template <class T>
  void put_vector(const std::vector<T>& v) {
    put(uint64_t(v.size()));
    const auto* p = reinterpret_cast<const uint8_t*>(v.data());
    out.insert(out.end(), p, p + v.size() * sizeof(T));
  }
};

struct ByteReader {
  const std::vector<uint8_t>& in;
  size_t at = 0;
  void need(size_t n) const {
    if (in.size() - at < n) {
      throw Error("environment state: truncated at byte " + std::to_string(at) + " of " + std::to_string(in.size()));
    }
  }
  template <class T>
  T get() {
    need(sizeof(T));
    T v;
    std::memcpy(&v, in.data() + at, sizeof(T));
    at += sizeof(T);
    return v;
  }
  template <class T>
  std::vector<T> get_vector() {
    const uint64_t n = get<uint64_t>();
    if (n > (in.size() - at) / sizeof(T)) need(size_t(-1));
    std::vector<T> v(static_cast<size_t>(n));
    if (n) std::memcpy(v.data(), in.data() + at, size_t(n) * sizeof(T));  // an empty vector's data() may be null
    at += size_t(n) * sizeof(T);
    return v;
  }
};

}  // namespace

std::vector<uint8_t> serialize_env_state(const EnvState& st) {
  ByteWriter w;
  w.put(kEnvStateMagic);
  w.put(st.seed);
  w.put(st.step_calls);
  w.put(uint8_t(st.refresh_due));
  w.put(st.curriculum);
  for (int64_t t : st.totals) w.put(t);
  w.put(uint64_t(st.buffers.size()));
  for (const auto& b : st.buffers) w.put_vector(b);
  w.put(st.pool.stream_seed);
  w.put_vector(st.pool.slot_ids);
  w.put_vector(st.pool.used);
  w.put_vector(st.pool.unused);
  w.put(st.pool.unused_head);
  w.put(st.pool.next_to_take);
  w.put(uint8_t(st.pool.refreshed));
  return w.out;
}

EnvState parse_env_state(const std::vector<uint8_t>& bytes) {
  ByteReader r{bytes};
  if (r.get<uint64_t>() != kEnvStateMagic) throw Error("environment state: not a hexnav environment state");
  EnvState st;
  st.seed = r.get<uint64_t>();
  st.step_calls = r.get<int64_t>();
  st.refresh_due = r.get<uint8_t>() != 0;
  st.curriculum = r.get<Curriculum>();
  for (int64_t& t : st.totals) t = r.get<int64_t>();
  const uint64_t buffers = r.get<uint64_t>();
  if (buffers > 64) throw Error("environment state: " + std::to_string(buffers) + " buffers");
  for (uint64_t i = 0; i < buffers; ++i) st.buffers.push_back(r.get_vector<uint8_t>());
  st.pool.stream_seed = r.get<uint64_t>();
  st.pool.slot_ids = r.get_vector<int32_t>();
  st.pool.used = r.get_vector<uint8_t>();
  st.pool.unused = r.get_vector<int32_t>();
  st.pool.unused_head = r.get<int32_t>();
  st.pool.next_to_take = r.get<int64_t>();
  st.pool.refreshed = r.get<uint8_t>() != 0;
  if (r.at != bytes.size()) throw Error("environment state: " + std::to_string(bytes.size() - r.at) + " bytes left over");
  return st;
}

void check_env_state_fits(const EnvConfig& config, const EnvState& st) {
  const std::vector<BufferView> layout = state_layout(config);
  if (st.buffers.size() != layout.size()) {
    throw Error("restore_state: the state has " + std::to_string(st.buffers.size()) + " buffers, this environment " +
                std::to_string(layout.size()));
  }
  for (size_t i = 0; i < layout.size(); ++i) {
    if (int64_t(st.buffers[i].size()) != layout[i].bytes()) {
      throw Error("restore_state: buffer " + layout[i].name + " has " + std::to_string(st.buffers[i].size()) +
                  " bytes, this environment's " + std::to_string(layout[i].bytes()) +
                  " (another number of environments?)");
    }
  }
}

std::vector<BufferView> state_layout(const EnvConfig& c) { return layout_of<EnvArrays>(c.num_envs); }

EnvArrays env_arrays_of(const std::vector<BufferView>& buffers) { return bind_buffers<EnvArrays>(buffers); }

ObsSettings obs_settings_of(const EnvConfig& c) {
  ObsSettings s;
  s.kind = c.obs;
  s.hex = c.hex;
  s.tris = c.tris;
  s.raster = c.raster;
  s.task = c.task;
  return s;
}

std::vector<BufferView> observation_layout(const EnvConfig& c, int64_t rows) {
  return observation_layout(obs_settings_of(c), rows < 0 ? c.num_envs : rows);
}

std::vector<BufferView> buffer_layout(const EnvConfig& c) {
  std::vector<BufferView> out = state_layout(c);
  for (BufferView& v : observation_layout(c)) out.push_back(std::move(v));
  return out;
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

}  // namespace hexnav
