// Single observations from Python: observe(map, agent, goal, obs, **settings),
// computed by the CPU builders.
#include <cstring>

#include "common.h"
#include "obs/features.h"

using namespace nb::literals;

namespace hexnav {
namespace {


// observe(map, agent, goal, obs="hex", **settings): the observation of one
// agent ([2]) or of n agents on the same map ([n, 2]), computed by the CPU
// builders, as NumPy arrays (with a leading n when batched).
nb::dict observe(PyMap& map, nb::handle agent, nb::handle goal, nb::handle obs, const nb::kwargs& kwargs) {
  EnvConfig c;
  apply_setting(c, *find_env_setting("obs"), "obs", obs);
  c.regime = Regime::bounded;  // one map, no pool: the memory estimate counts only it
  c.bounded_seeds = 1;
  c.generators = {c.generators.front()};
  for (auto [key, value] : kwargs) {
    const std::string name = nb::str(key).c_str();
    const Setting* s = find_env_setting(name);
    if (!s || !s->observation) {
      fail("observe: unknown setting \"" + name + "\" (known: " + observation_keyword_names() + ")");
    }
    apply_setting(c, *s, name, value);
  }
  try {
    validate_config(c);
  } catch (const Error& e) {
    fail(std::string("observe: ") + e.what());
  }
  if (c.obs == ObsKind::none) fail("observe: obs = \"none\" has no observation");

  nb::object np = nb::module_::import_("numpy");
  auto points = [&](nb::handle h, const char* what) {
    nb::object arr;
    try {
      arr = np.attr("ascontiguousarray")(h, "dtype"_a = np.attr("float32"));
    } catch (nb::python_error& e) {
      fail(std::string("observe: ") + what + " cannot be read as [x, y] (" + e.what() + ")");
    }
    return arr;
  };
  nb::object agent_arr = points(agent, "agent"), goal_arr = points(goal, "goal");
  nb::ndarray<const float, nb::c_contig, nb::device::cpu> a, g;
  if (!nb::try_cast(agent_arr, a, false) || !nb::try_cast(goal_arr, g, false)) fail("observe: internal conversion failed");
  const bool batched = a.ndim() == 2;
  if (!((a.ndim() == 1 && a.shape(0) == 2) || (a.ndim() == 2 && a.shape(1) == 2))) {
    fail("observe: agent must have shape [2] or [n, 2], got " + shape_text(a));
  }
  const size_t n = batched ? a.shape(0) : 1;
  const bool goal_shared = g.ndim() == 1 && g.shape(0) == 2;
  if (!goal_shared && !(g.ndim() == 2 && g.shape(1) == 2 && g.shape(0) == n)) {
    fail("observe: goal must have shape [2] or the agent's [n, 2], got " + shape_text(g));
  }
  const Vec2* agents = reinterpret_cast<const Vec2*>(a.data());
  const Vec2* goals = reinterpret_cast<const Vec2*>(g.data());
  // as the CLI's observe: finite points inside D = [0, 1]^2
  auto check_point = [&](const Vec2* p, size_t count, const char* what) {
    for (size_t i = 0; i < count; ++i) {
      const Vec2 q = p[i];
      const std::string name = std::string(what) + (batched || count > 1 ? "[" + std::to_string(i) + "]" : "");
      std::ostringstream v;
      v << "(" << q.x << ", " << q.y << ")";
      if (!(std::isfinite(q.x) && std::isfinite(q.y))) {
        fail("observe: " + name + " = " + v.str() + " is not finite (as float32)");
      }
      if (!(q.x >= 0.0f && q.x <= 1.0f && q.y >= 0.0f && q.y <= 1.0f)) {
        fail("observe: " + name + " = " + v.str() + " is outside D = [0, 1]^2");
      }
    }
  };
  check_point(agents, n, "agent");
  check_point(goals, goal_shared ? 1 : n, "goal");

  const PreparedMap& prepared = map.prepared_map();
  const MapView view = view_of(prepared);
  const RasterStatics* statics = c.obs == ObsKind::raster ? &map.raster_statics(c.raster) : nullptr;

  auto shape_of = [&](std::vector<size_t> row) {
    if (batched) row.insert(row.begin(), n);
    return row;
  };
  nb::dict out;
  const size_t M = size_t(c.hex.M), K = size_t(c.hex.K_cell), N = size_t(c.tris.n_max);
  const size_t G = size_t(c.raster.G), P = size_t(c.raster.P), F = size_t(kTriangleFeatures);
  switch (c.obs) {
    case ObsKind::hex: {
      auto E = new_numpy_array<float>(shape_of({M, K, F}));
      auto tri_mask = new_numpy_array<uint8_t>(shape_of({M, K}));
      auto centers = new_numpy_array<float>(shape_of({M, 2}));
      auto cell_mask = new_numpy_array<uint8_t>(shape_of({M}));
      auto nav = new_numpy_array<float>(shape_of({size_t(kNavFeatures)}));
      {
        nb::gil_scoped_release release;
        HexScratch scratch;
        for (size_t i = 0; i < n; ++i) {
          build_hex_observation(view, agents[i], goals[goal_shared ? 0 : i], c.hex, scratch, E.data + i * M * K * F,
                                tri_mask.data + i * M * K, centers.data + i * M * 2, cell_mask.data + i * M,
                                nav.data + i * kNavFeatures);
        }
      }
      out["E"] = E.array;
      out["tri_mask"] = tri_mask.array;
      out["centers"] = centers.array;
      out["cell_mask"] = cell_mask.array;
      out["nav"] = nav.array;
      break;
    }
    case ObsKind::tris: {
      auto T = new_numpy_array<float>(shape_of({N, F}));
      auto mask = new_numpy_array<uint8_t>(shape_of({N}));
      auto nav = new_numpy_array<float>(shape_of({size_t(kNavFeatures)}));
      {
        nb::gil_scoped_release release;
        TrisScratch scratch;
        for (size_t i = 0; i < n; ++i) {
          build_tris_observation(view, agents[i], goals[goal_shared ? 0 : i], c.tris, scratch, T.data + i * N * F,
                                 mask.data + i * N, nav.data + i * kNavFeatures);
        }
      }
      out["T"] = T.array;
      out["mask"] = mask.array;
      out["nav"] = nav.array;
      break;
    }
    case ObsKind::raster: {
      auto global = new_numpy_array<float>(shape_of({4, G, G}));
      auto local = new_numpy_array<float>(shape_of({4, P, P}));
      auto nav = new_numpy_array<float>(shape_of({size_t(kNavFeatures)}));
      {
        nb::gil_scoped_release release;
        for (size_t i = 0; i < n; ++i) {
          build_raster_observation(view, *statics, agents[i], goals[goal_shared ? 0 : i], c.raster, c.task,
                                   global.data + i * 4 * G * G, local.data + i * 4 * P * P,
                                   nav.data + i * kNavFeatures);
        }
      }
      out["global"] = global.array;
      out["local"] = local.array;
      out["nav"] = nav.array;
      break;
    }
    case ObsKind::none:
      break;
  }
  return out;
}

}  // namespace

void register_observations(nb::module_& m) {
  // the settings' docstring, from the table (env/settings.h)
  static const std::string observe_doc =
      "The observation of an agent (agent, goal: [2]) or of n agents ([n, 2]) on a map, as a dict of NumPy "
      "arrays (leading n when batched), computed by the CPU builders. Settings (defaults as the environment's): " +
      observation_keyword_names() + ".";
  m.def("observe", &observe, "map"_a, "agent"_a, "goal"_a, "obs"_a = "hex", "settings"_a, observe_doc.c_str());
}

}  // namespace hexnav
