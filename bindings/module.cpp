// The extension module hexnav._hexnav (DESIGN section 4, "Python"): maps,
// single observations and the batch environment, whose buffers reach Python
// without a copy (NumPy views of host buffers, PyTorch tensors over CUDA
// buffers through DLPack).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/filesystem.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#if defined(HEXNAV_WITH_CUDA)
#include <cuda_runtime_api.h>
#endif

#include "core/error.h"
#include "env/batch_env.h"
#include "env/config.h"
#include "env/map_pool.h"
#include "env/map_view.h"
#include "maps/generators.h"
#include "maps/map.h"
#include "maps/map_io.h"
#include "maps/prepared.h"
#include "obs/cpu_obs.h"
#include "obs/features.h"

namespace nb = nanobind;
using namespace nb::literals;

namespace hexnav {
namespace {

[[noreturn]] void fail(const std::string& message) { throw Error(message); }

std::string repr_of(nb::handle h) { return nb::repr(h).c_str(); }
std::string type_name_of(nb::handle h) { return nb::type_name(h.type()).c_str(); }

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// ------------------------------------------------------------ arrays

nb::dlpack::dtype dlpack_dtype_of(DType t) {
  switch (t) {
    case DType::float32: return nb::dtype<float>();
    case DType::uint8: return nb::dtype<uint8_t>();
    case DType::int32: return nb::dtype<int32_t>();
    case DType::uint32: return nb::dtype<uint32_t>();
  }
  fail("internal: unknown buffer dtype");
}

// "float32", "int64", "bool", ... for an imported array's dtype.
std::string dtype_text(nb::dlpack::dtype d) {
  std::string base;
  switch (nb::dlpack::dtype_code(d.code)) {
    case nb::dlpack::dtype_code::Int: base = "int"; break;
    case nb::dlpack::dtype_code::UInt: base = "uint"; break;
    case nb::dlpack::dtype_code::Float: base = "float"; break;
    case nb::dlpack::dtype_code::Bfloat: base = "bfloat"; break;
    case nb::dlpack::dtype_code::Complex: base = "complex"; break;
    case nb::dlpack::dtype_code::Bool: return "bool";
    default: base = "dtype" + std::to_string(int(d.code)) + "_"; break;
  }
  std::string s = base + std::to_string(int(d.bits));
  if (d.lanes != 1) s += "x" + std::to_string(int(d.lanes));
  return s;
}

std::string device_text(int device_type, int device_id) {
  switch (device_type) {
    case nb::device::cpu::value: return "cpu";
    case nb::device::cuda::value: return "cuda:" + std::to_string(device_id);
    case nb::device::cuda_host::value: return "cuda_host";
    case nb::device::cuda_managed::value: return "cuda_managed:" + std::to_string(device_id);
    default: return "device type " + std::to_string(device_type);
  }
}

template <class T>
std::string shape_text(const T& a) {
  std::string s = "[";
  for (size_t i = 0; i < a.ndim(); ++i) s += (i ? ", " : "") + std::to_string(a.shape(i));
  return s + "]";
}

// A new NumPy array that owns its (zero-filled) memory.
template <class T>
struct OwnedArray {
  T* data = nullptr;
  nb::object array;
};

template <class T>
OwnedArray<T> new_numpy_array(std::vector<size_t> shape) {
  size_t n = 1;
  for (size_t d : shape) n *= d;
  T* data = new T[n ? n : 1]();
  nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<T*>(p); });
  nb::ndarray<nb::numpy, T> a(data, shape.size(), shape.data(), owner);
  return {data, a.cast(nb::rv_policy::reference)};
}

// ------------------------------------------------------------ maps

// A map as Python holds it: shared (an environment built with maps=[...]
// keeps its own reference), with what observe() needs prepared on first use.
struct PyMap {
  std::shared_ptr<const Map> map;
  std::shared_ptr<const PreparedMap> prepared;
  std::map<std::pair<int32_t, int32_t>, std::shared_ptr<const RasterStatics>> raster;  // by (G, static_resolution)

  explicit PyMap(Map m) : map(std::make_shared<const Map>(std::move(m))) {}
  explicit PyMap(std::shared_ptr<const Map> m) : map(std::move(m)) {}

  // Called with the GIL held (it serialises the lazy fills).
  const PreparedMap& prepared_map() {
    if (!prepared) prepared = std::make_shared<const PreparedMap>(prepare_map(*map));
    return *prepared;
  }
  const RasterStatics& raster_statics(const RasterConfig& c) {
    auto& slot = raster[{c.G, c.static_resolution}];
    if (!slot) slot = std::make_shared<const RasterStatics>(compute_raster_statics(view_of(prepared_map()), c));
    return *slot;
  }
};

nb::object ring_array(const Ring& ring) {
  OwnedArray<double> a = new_numpy_array<double>({ring.size(), 2});
  for (size_t i = 0; i < ring.size(); ++i) {
    a.data[2 * i] = ring[i].x;
    a.data[2 * i + 1] = ring[i].y;
  }
  return a.array;
}

nb::object triangle_array(const std::vector<Triangle>& triangles) {
  OwnedArray<float> a = new_numpy_array<float>({triangles.size(), 6});
  static_assert(sizeof(Triangle) == 6 * sizeof(float), "Triangle is six packed floats");
  if (!triangles.empty()) std::memcpy(a.data, triangles.data(), triangles.size() * sizeof(Triangle));
  return a.array;
}

nb::list obstacles_of(const Map& m) {
  nb::list out;
  for (const Polygon& p : m.geometry.obstacles) {
    nb::list holes;
    for (const Ring& h : p.holes) holes.append(ring_array(h));
    nb::dict d;
    d["outer"] = ring_array(p.outer);
    d["holes"] = holes;
    out.append(d);
  }
  return out;
}

// One ring from an array-like of shape [n, 2].
// Coordinates are numbers: NumPy would read True as 1 and "0.1" as 0.1.
void check_coordinates(nb::handle obj, nb::handle np, const std::string& where) {
  if (nb::isinstance(obj, np.attr("ndarray"))) {
    const std::string kind = nb::cast<std::string>(obj.attr("dtype").attr("kind"));
    if (kind != "f" && kind != "i" && kind != "u") {
      fail(where + ": vertices must be numbers, got an array of dtype " + repr_of(obj.attr("dtype")));
    }
    return;
  }
  if (!nb::hasattr(obj, "__iter__") || nb::isinstance<nb::str>(obj)) return;  // ascontiguousarray says what it is
  size_t i = 0;
  for (nb::handle vertex : obj) {
    if (nb::hasattr(vertex, "__iter__") && !nb::isinstance<nb::str>(vertex) && !nb::isinstance<nb::bytes>(vertex)) {
      size_t k = 0;
      for (nb::handle x : vertex) {
        const bool is_bool = PyBool_Check(x.ptr()) || nb::isinstance(x, np.attr("bool_"));
        const bool is_number = !is_bool && (PyLong_Check(x.ptr()) || PyFloat_Check(x.ptr()) ||
                                            nb::isinstance(x, np.attr("number")));
        if (!is_number) {
          fail(where + ", vertex " + std::to_string(i) + ": " + (k == 0 ? "x" : "y") + " = " + repr_of(x) +
               " is a " + type_name_of(x) + ", not a number");
        }
        ++k;
      }
    }
    ++i;
  }
}

Ring ring_from(nb::handle obj, const std::string& where) {
  nb::object np = nb::module_::import_("numpy");
  check_coordinates(obj, np, where);
  nb::object arr;
  try {
    arr = np.attr("ascontiguousarray")(obj, "dtype"_a = np.attr("float64"));
  } catch (nb::python_error& e) {
    fail(where + ": cannot be read as an array of [x, y] vertices (" + std::string(e.what()) + ")");
  }
  nb::ndarray<const double, nb::c_contig, nb::device::cpu> a;
  if (!nb::try_cast(arr, a, false) || a.ndim() != 2 || a.shape(1) != 2) {
    fail(where + ": vertices must have shape [n, 2], got shape " + repr_of(arr.attr("shape")));
  }
  Ring ring(a.shape(0));
  for (size_t i = 0; i < ring.size(); ++i) ring[i] = {a.data()[2 * i], a.data()[2 * i + 1]};
  return ring;
}

// make_map(obstacles): each obstacle is {"outer": ring, "holes": [ring, ...]}
// or a bare ring.
std::vector<Polygon> polygons_from(nb::handle obstacles) {
  if (nb::isinstance<nb::str>(obstacles) || !nb::hasattr(obstacles, "__iter__")) {
    fail("make_map: obstacles must be a list of polygons, got " + type_name_of(obstacles));
  }
  std::vector<Polygon> out;
  size_t i = 0;
  for (nb::handle item : obstacles) {
    const std::string where = "obstacle " + std::to_string(i);
    Polygon p;
    if (nb::isinstance<nb::dict>(item)) {
      nb::dict d = nb::borrow<nb::dict>(item);
      for (auto [key, value] : d) {
        const std::string k = nb::isinstance<nb::str>(key) ? std::string(nb::borrow<nb::str>(key).c_str()) : repr_of(key);
        if (k != "outer" && k != "holes") fail("make_map: " + where + ": unknown key \"" + k + "\" (known: outer, holes)");
        (void)value;
      }
      if (!d.contains("outer")) fail("make_map: " + where + ": has no \"outer\" ring");
      p.outer = ring_from(d["outer"], "make_map: " + where + ", ring 0");
      if (d.contains("holes")) {
        nb::object holes = d["holes"];
        if (nb::isinstance<nb::str>(holes) || !nb::hasattr(holes, "__iter__")) {
          fail("make_map: " + where + ": holes must be a list of rings, got " + type_name_of(holes));
        }
        size_t j = 1;
        for (nb::handle h : d["holes"]) p.holes.push_back(ring_from(h, "make_map: " + where + ", ring " + std::to_string(j++)));
      }
    } else {
      p.outer = ring_from(item, "make_map: " + where + ", ring 0");
    }
    out.push_back(std::move(p));
    ++i;
  }
  return out;
}

// ------------------------------------------------------------ settings

// Reads Python values into EnvConfig fields; every rejected value names the
// setting and what it got. Ranges (M >= 1, s > 0, ...) are validate_config's.
int64_t int_setting(nb::handle v, const std::string& name, int64_t lo, int64_t hi) {
  if (PyBool_Check(v.ptr()) || PyFloat_Check(v.ptr())) fail(name + " = " + repr_of(v) + " must be an integer");
  PyObject* index = PyNumber_Index(v.ptr());
  if (!index) {
    PyErr_Clear();
    fail(name + " = " + repr_of(v) + " must be an integer");
  }
  int overflow = 0;
  const long long x = PyLong_AsLongLongAndOverflow(index, &overflow);
  Py_DECREF(index);
  if (overflow || x < lo || x > hi) {
    fail(name + " = " + repr_of(v) + " is outside [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  }
  return x;
}

int32_t int32_setting(nb::handle v, const std::string& name) {
  return int32_t(int_setting(v, name, INT32_MIN, INT32_MAX));
}

uint64_t uint64_setting(nb::handle v, const std::string& name) {
  if (PyBool_Check(v.ptr()) || PyFloat_Check(v.ptr())) fail(name + " = " + repr_of(v) + " must be an integer");
  PyObject* index = PyNumber_Index(v.ptr());
  if (!index) {
    PyErr_Clear();
    fail(name + " = " + repr_of(v) + " must be a non-negative integer");
  }
  const unsigned long long x = PyLong_AsUnsignedLongLong(index);
  Py_DECREF(index);
  if (PyErr_Occurred()) {
    PyErr_Clear();
    fail(name + " = " + repr_of(v) + " must be an integer in [0, 2^64)");
  }
  return x;
}

float float_setting(nb::handle v, const std::string& name) {
  if (PyBool_Check(v.ptr()) || nb::isinstance<nb::str>(v)) fail(name + " = " + repr_of(v) + " must be a number");
  const double x = PyFloat_AsDouble(v.ptr());
  if (x == -1.0 && PyErr_Occurred()) {
    PyErr_Clear();
    fail(name + " = " + repr_of(v) + " must be a number");
  }
  return float(x);
}

std::string str_setting(nb::handle v, const std::string& name) {
  if (!nb::isinstance<nb::str>(v)) fail(name + " = " + repr_of(v) + " must be a string");
  return nb::borrow<nb::str>(v).c_str();
}

ObsKind obs_kind_of(nb::handle v) {
  if (v.is_none()) return ObsKind::none;
  const std::string s = str_setting(v, "obs");
  if (s == "hex") return ObsKind::hex;
  if (s == "tris") return ObsKind::tris;
  if (s == "raster") return ObsKind::raster;
  if (s == "none") return ObsKind::none;
  fail("obs = \"" + s + "\" is not an observation kind (known: hex, tris, raster, none)");
}

const char* obs_kind_name(ObsKind k) {
  switch (k) {
    case ObsKind::none: return "none";
    case ObsKind::hex: return "hex";
    case ObsKind::tris: return "tris";
    case ObsKind::raster: return "raster";
  }
  return "?";
}

// Settings of the observation builders, shared by _BatchEnv and observe().
const std::vector<std::string>& observation_setting_names() {
  static const std::vector<std::string> names = {"s", "R", "M", "K_cell", "K", "n_max", "G", "P", "rho",
                                                 "static_resolution", "epsilon"};
  return names;
}

const std::vector<std::string>& env_setting_names() {
  static const std::vector<std::string> names = {
      "num_envs", "device", "obs", "generators", "budget", "regime", "seed", "bounded_seeds", "seed_base", "map_stream", "rank", "map_store_bytes",
      "pool_size", "refresh_steps", "num_threads", "generator_threads", "memory_limit_bytes", "fixed_difficulty", "alpha", "epsilon",
      "t_max", "tries_per_level", "s", "R", "M", "K_cell", "K", "n_max", "G", "P", "rho", "static_resolution",
      "observe_on_step", "maps"};
  return names;
}

std::string known_list(const std::vector<std::string>& names) {
  std::string s;
  for (const std::string& n : names) s += (s.empty() ? "" : ", ") + n;
  return s;
}

// Applies one observation setting; false when `name` is not one.
bool apply_observation_setting(EnvConfig& c, const std::string& name, nb::handle v) {
  if (name == "s") {
    c.hex.s = c.tris.s = float_setting(v, name);
  } else if (name == "R") {
    c.hex.R = int32_setting(v, name);
  } else if (name == "M") {
    c.hex.M = int32_setting(v, name);
  } else if (name == "K_cell" || name == "K") {
    c.hex.K_cell = int32_setting(v, name);
  } else if (name == "n_max") {
    c.tris.n_max = int32_setting(v, name);
  } else if (name == "G") {
    c.raster.G = int32_setting(v, name);
  } else if (name == "P") {
    c.raster.P = int32_setting(v, name);
  } else if (name == "rho") {
    c.raster.rho = float_setting(v, name);
  } else if (name == "static_resolution") {
    c.raster.static_resolution = int32_setting(v, name);
  } else if (name == "epsilon") {
    c.task.epsilon = float_setting(v, name);
  } else {
    return false;
  }
  return true;
}

struct EnvSettings {
  EnvConfig config;
  std::vector<nb::object> maps;  // the Python Map objects behind config.maps
};

EnvSettings env_settings_from(const nb::kwargs& kwargs) {
  EnvSettings out;
  EnvConfig& c = out.config;
  bool device_given = false;
  for (auto [key, value] : kwargs) {
    const std::string name = nb::str(key).c_str();
    if (apply_observation_setting(c, name, value)) continue;
    if (name == "num_envs") {
      c.num_envs = int32_setting(value, name);
    } else if (name == "device") {
      device_given = true;
      if (value.is_none()) {
        c.backend = cuda_available() ? Backend::cuda : Backend::cpu;
      } else {
        const std::string d = str_setting(value, name);
        if (d == "cpu") {
          c.backend = Backend::cpu;
        } else if (d == "cuda") {
          c.backend = Backend::cuda;
        } else {
          fail("device = \"" + d + "\" is not a device (known: cpu, cuda, or None for cuda where a device answers)");
        }
      }
    } else if (name == "obs") {
      c.obs = obs_kind_of(value);
    } else if (name == "generators") {
      c.generators.clear();
      if (nb::isinstance<nb::str>(value)) {
        c.generators.push_back(nb::borrow<nb::str>(value).c_str());
      } else {
        if (!nb::hasattr(value, "__iter__")) fail("generators = " + repr_of(value) + " must be a list of names");
        for (nb::handle g : value) c.generators.push_back(str_setting(g, "generators item"));
      }
    } else if (name == "budget") {
      c.budget = parse_budget(str_setting(value, name));
    } else if (name == "regime") {
      const std::string r = str_setting(value, name);
      if (r == "bounded") {
        c.regime = Regime::bounded;
      } else if (r == "unbounded") {
        c.regime = Regime::unbounded;
      } else {
        fail("regime = \"" + r + "\" is not a regime (known: bounded, unbounded)");
      }
    } else if (name == "seed") {
      c.seed = uint64_setting(value, name);
    } else if (name == "bounded_seeds") {
      c.bounded_seeds = int32_setting(value, name);
    } else if (name == "seed_base") {
      c.seed_base = uint64_setting(value, name);
    } else if (name == "map_stream") {
      const std::string v = nb::isinstance<nb::str>(value) ? nb::cast<std::string>(value) : repr_of(value);
      if (v == "training") {
        c.map_stream = MapStream::training;
      } else if (v == "held-out") {
        c.map_stream = MapStream::held_out;
      } else {
        fail("map_stream = " + repr_of(value) + " is not a map stream (known: 'training', 'held-out')");
      }
    } else if (name == "rank") {
      c.rank = int32_setting(value, name);
    } else if (name == "map_store_bytes") {
      c.map_store_bytes = int64_t(uint64_setting(value, name));
    } else if (name == "memory_limit_bytes") {
      c.memory_limit_bytes = int_setting(value, name, 0, INT64_MAX);
    } else if (name == "pool_size") {
      c.pool_size = int32_setting(value, name);
    } else if (name == "refresh_steps") {
      c.refresh_steps = int32_setting(value, name);
    } else if (name == "num_threads") {
      c.num_threads = int32_setting(value, name);
    } else if (name == "generator_threads") {
      c.generator_threads = int32_setting(value, name);
    } else if (name == "fixed_difficulty") {
      c.reset.fixed_difficulty = value.is_none() ? -1.0f : float_setting(value, name);
    } else if (name == "alpha") {
      c.task.alpha = float_setting(value, name);
    } else if (name == "t_max") {
      c.task.t_max = int32_setting(value, name);
    } else if (name == "observe_on_step") {
      if (!PyBool_Check(value.ptr())) fail("observe_on_step = " + repr_of(value) + " must be True or False");
      c.observe_on_step = value.ptr() == Py_True;
    } else if (name == "tries_per_level") {
      c.reset.tries_per_level = int32_setting(value, name);
    } else if (name == "maps") {
      if (value.is_none()) continue;
      if (!nb::hasattr(value, "__iter__")) fail("maps = " + repr_of(value) + " must be a list of hexnav.Map");
      size_t i = 0;
      for (nb::handle m : value) {
        PyMap* pm = nullptr;
        if (!nb::try_cast(m, pm, false) || !pm) {
          fail("maps[" + std::to_string(i) + "] is a " + type_name_of(m) + ", not a hexnav.Map");
        }
        c.maps.push_back(pm->map);
        out.maps.push_back(nb::borrow(m));
        ++i;
      }
      if (c.maps.empty()) fail("maps = [] is empty (leave it out to generate maps)");
    } else {
      fail("unknown environment setting \"" + name + "\" (known: " + known_list(env_setting_names()) + ")");
    }
  }
  if (!device_given) c.backend = cuda_available() ? Backend::cuda : Backend::cpu;
  return out;
}

const char* regime_name(Regime r) { return r == Regime::bounded ? "bounded" : "unbounded"; }

nb::dict config_dict(const EnvConfig& c) {
  nb::dict d;
  d["num_envs"] = c.num_envs;
  d["device"] = c.backend == Backend::cuda ? "cuda" : "cpu";
  d["obs"] = obs_kind_name(c.obs);
  nb::list generators;
  for (const std::string& g : c.generators) generators.append(g);
  d["generators"] = generators;
  d["budget"] = budget_name(c.budget);
  d["regime"] = c.maps.empty() ? regime_name(c.regime) : "bounded";
  d["explicit_maps"] = c.maps.size();
  d["seed"] = c.seed;
  d["bounded_seeds"] = c.bounded_seeds;
  d["seed_base"] = c.seed_base;
  d["map_stream"] = c.map_stream == MapStream::training ? "training" : "held-out";
  d["rank"] = c.rank;
  d["map_store_bytes"] = c.map_store_bytes;
  d["memory_limit_bytes"] = c.memory_limit_bytes;
  d["pool_size"] = c.pool_size;
  d["refresh_steps"] = c.refresh_steps;
  d["num_threads"] = c.num_threads;
  d["generator_threads"] = c.generator_threads;
  d["fixed_difficulty"] = c.reset.fixed_difficulty < 0.0f ? nb::none() : nb::cast(c.reset.fixed_difficulty);
  d["alpha"] = c.task.alpha;
  d["epsilon"] = c.task.epsilon;
  d["t_max"] = c.task.t_max;
  d["tries_per_level"] = c.reset.tries_per_level;
  d["s"] = c.hex.s;
  d["R"] = c.hex.R;
  d["M"] = c.hex.M;
  d["K_cell"] = c.hex.K_cell;
  d["n_max"] = c.tris.n_max;
  d["G"] = c.raster.G;
  d["P"] = c.raster.P;
  d["rho"] = c.raster.rho;
  d["static_resolution"] = c.raster.static_resolution;
  d["observe_on_step"] = c.observe_on_step;
  return d;
}

// ------------------------------------------------------------ observe

// observe(map, agent, goal, obs="hex", **settings): the observation of one
// agent ([2]) or of n agents on the same map ([n, 2]), computed by the CPU
// builders, as NumPy arrays (with a leading n when batched).
nb::dict observe(PyMap& map, nb::handle agent, nb::handle goal, nb::handle obs, const nb::kwargs& kwargs) {
  EnvConfig c;
  c.obs = obs_kind_of(obs);
  c.regime = Regime::bounded;  // one map, no pool: the memory estimate counts only it
  c.bounded_seeds = 1;
  c.generators = {c.generators.front()};
  for (auto [key, value] : kwargs) {
    const std::string name = nb::str(key).c_str();
    if (!apply_observation_setting(c, name, value)) {
      fail("observe: unknown setting \"" + name + "\" (known: " + known_list(observation_setting_names()) + ")");
    }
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

// ------------------------------------------------------------ batch env

class PyBatchEnv {
 public:
  explicit PyBatchEnv(EnvSettings settings) : m_maps(std::move(settings.maps)), m_created(now_seconds()) {
    nb::gil_scoped_release release;  // map generation can take a while
    m_env = make_batch_env(settings.config);
    m_views = m_env->buffers();
    m_episode_seed = settings.config.seed;
  }

  ~PyBatchEnv() {
    nb::gil_scoped_release release;  // joins generator threads, frees device memory
    m_env.reset();
  }

  BatchEnv& env() { return *m_env; }
  const EnvConfig& config() const { return m_env->config(); }
  bool on_cuda() const { return m_env->config().backend == Backend::cuda; }
  const std::vector<BufferView>& views() const { return m_views; }
  std::mutex& mutex() { return m_mutex; }
  double age_seconds() const { return now_seconds() - m_created; }

  // The seed of the last reset (the constructor's at first): it names the
  // unbounded regime's map stream.
  uint64_t episode_seed() const { return m_episode_seed; }
  void reset(uint64_t seed) {
    m_env->reset(seed);
    m_episode_seed = seed;
  }

  // Which device index the CUDA backend's buffers live on.
  int32_t device_index() const { return m_views.empty() ? 0 : m_views.front().device_index; }

 private:
  std::unique_ptr<BatchEnv> m_env;
  std::vector<BufferView> m_views;
  std::vector<nb::object> m_maps;  // keeps the Python maps alive (their C++ maps are shared anyway)
  std::mutex m_mutex;              // one call into the env at a time (the GIL is released inside)
  double m_created;
  uint64_t m_episode_seed = 0;
};

#if defined(HEXNAV_WITH_CUDA)
void cuda_check(cudaError_t e, const char* what) {
  if (e != cudaSuccess) fail(std::string(what) + ": " + cudaGetErrorString(e));
}
#endif

// Waits until every queued CUDA operation is done: actions written by another
// stream (PyTorch's) are complete before the env's stream reads them.
void wait_for_device() {
#if defined(HEXNAV_WITH_CUDA)
  cuda_check(cudaDeviceSynchronize(), "step: waiting for the actions to be ready");
#endif
}

// Checks a step's actions without copying them: float32, [B, 2], C-contiguous,
// on the backend's device. Returns the imported array (keeping it alive).
nb::ndarray<nb::ro> checked_actions(PyBatchEnv& self, nb::handle actions) {
  const int32_t B = self.config().num_envs;
  const bool cuda = self.on_cuda();
  const std::string want = "float32 [" + std::to_string(B) + ", 2] C-contiguous " +
                           (cuda ? std::string("CUDA tensor on cuda:") + std::to_string(self.device_index())
                                 : std::string("array on the cpu"));
  nb::ndarray<nb::ro> a;
  if (!nb::try_cast(actions, a, false)) {
    fail("step: actions must be a " + want + " (a NumPy array or a DLPack tensor), got a " + type_name_of(actions));
  }
  const std::string got = dtype_text(a.dtype()) + " " + shape_text(a) + " on " + device_text(a.device_type(), a.device_id());
  const bool dtype_ok = a.dtype() == nb::dtype<float>();
  const bool shape_ok = a.ndim() == 2 && a.shape(0) == size_t(B) && a.shape(1) == 2;
  const bool contiguous = shape_ok && a.stride(1) == 1 && (B == 1 || a.stride(0) == 2);
  bool device_ok;
  if (cuda) {
    device_ok = (a.device_type() == nb::device::cuda::value || a.device_type() == nb::device::cuda_managed::value) &&
                a.device_id() == self.device_index();
  } else {
    device_ok = a.device_type() == nb::device::cpu::value || a.device_type() == nb::device::cuda_host::value;
  }
  if (!dtype_ok || !shape_ok || !device_ok) fail("step: actions must be a " + want + ", got " + got);
  if (!contiguous) fail("step: actions must be C-contiguous (" + want + "), got a strided " + got);
  return a;
}

void step(PyBatchEnv& self, nb::handle actions, bool sync) {
  nb::ndarray<nb::ro> a = checked_actions(self, actions);
  const float* data = static_cast<const float*>(a.data());
  {
    nb::gil_scoped_release release;
    std::lock_guard<std::mutex> lock(self.mutex());
    if (self.on_cuda() && sync) wait_for_device();
    self.env().step(data);
    if (self.on_cuda() && sync) self.env().synchronize();
  }
}

// An array over `v` (memory the env owns) holding a reference to `owner`:
// NumPy for host buffers (read-only where `read_only`), a PyTorch tensor
// (DLPack) for CUDA buffers.
nb::object array_of(nb::handle owner, const BufferView& v, bool read_only) {
  std::vector<size_t> shape(v.shape.begin(), v.shape.end());
  if (v.device == DeviceKind::cpu && read_only) {
    nb::ndarray<nb::numpy, nb::ro> a(v.data, shape.size(), shape.data(), owner, nullptr, dlpack_dtype_of(v.dtype),
                                     nb::device::cpu::value, 0);
    return a.cast(nb::rv_policy::reference);
  }
  if (v.device == DeviceKind::cpu) {
    nb::ndarray<nb::numpy> a(v.data, shape.size(), shape.data(), owner, nullptr, dlpack_dtype_of(v.dtype),
                             nb::device::cpu::value, 0);
    return a.cast(nb::rv_policy::reference);
  }
  nb::ndarray<nb::pytorch> a(v.data, shape.size(), shape.data(), owner, nullptr, dlpack_dtype_of(v.dtype),
                             nb::device::cuda::value, v.device_index);
  try {
    return a.cast(nb::rv_policy::reference);
  } catch (nb::python_error& e) {
    fail("the CUDA buffers are handed out as PyTorch tensors, and PyTorch could not be used (" +
         std::string(e.what()) + ")");
  }
}

// The env's buffers as arrays over its own memory (each holds a reference
// to the env object, so the memory outlives neither). The state is written
// only by the environment: a slot or position written from Python would be
// read by the next step, so host state views are read-only.
nb::dict buffers(PyBatchEnv& self) {
  nb::handle owner = nb::find(&self);
  nb::dict out;
  for (const BufferView& v : self.views()) out[v.name.c_str()] = array_of(owner, v, v.name.rfind("state/", 0) == 0);
  return out;
}

// Arrays over `views`, named without the prefix `strip`.
nb::dict arrays_of(PyBatchEnv& self, const std::vector<BufferView>& views, const std::string& strip = "") {
  nb::handle owner = nb::find(&self);
  nb::dict out;
  for (const BufferView& v : views) {
    const std::string name = v.name.compare(0, strip.size(), strip) == 0 ? v.name.substr(strip.size()) : v.name;
    out[name.c_str()] = array_of(owner, v, false);
  }
  return out;
}

// An input array of observe_states: `dtype` [n] or [n, 2], C-contiguous, on the env's device.
nb::ndarray<nb::ro> checked_state_input(PyBatchEnv& self, nb::handle h, const char* name, nb::dlpack::dtype dtype,
                                        const char* dtype_name, int64_t n, bool pairs) {
  const bool cuda = self.on_cuda();
  const std::string want = std::string(dtype_name) + " [" + (n < 0 ? std::string("N") : std::to_string(n)) +
                           (pairs ? ", 2]" : "]") + " C-contiguous " +
                           (cuda ? "CUDA tensor on cuda:" + std::to_string(self.device_index()) : "array on the cpu");
  nb::ndarray<nb::ro> a;
  if (!nb::try_cast(h, a, false)) {
    fail(std::string("observe_states: ") + name + " must be a " + want + ", got a " + type_name_of(h));
  }
  const bool shape_ok = a.ndim() == (pairs ? 2u : 1u) && (n < 0 || a.shape(0) == size_t(n)) &&
                        (!pairs || a.shape(1) == 2);
  const bool contiguous = shape_ok && a.stride(a.ndim() - 1) == 1 && (!pairs || a.shape(0) <= 1 || a.stride(0) == 2);
  const bool device_ok = cuda ? a.device_type() == nb::device::cuda::value && a.device_id() == self.device_index()
                              : a.device_type() == nb::device::cpu::value;
  if (a.dtype() != dtype || !shape_ok || !device_ok || !contiguous) {
    fail(std::string("observe_states: ") + name + " must be a " + want + ", got " + dtype_text(a.dtype()) + " " +
         shape_text(a) + (contiguous || !shape_ok ? "" : " (strided)") + " on " +
         device_text(a.device_type(), a.device_id()));
  }
  return a;
}

nb::dict observe_states(PyBatchEnv& self, nb::handle map_ids, nb::handle positions, nb::handle goals) {
  nb::ndarray<nb::ro> ids = checked_state_input(self, map_ids, "map_ids", nb::dtype<int32_t>(), "int32", -1, false);
  const int64_t n = int64_t(ids.shape(0));
  nb::ndarray<nb::ro> x = checked_state_input(self, positions, "positions", nb::dtype<float>(), "float32", n, true);
  nb::ndarray<nb::ro> g = checked_state_input(self, goals, "goals", nb::dtype<float>(), "float32", n, true);
  std::vector<BufferView> out;
  {
    nb::gil_scoped_release release;
    std::lock_guard<std::mutex> lock(self.mutex());
    if (self.on_cuda()) wait_for_device();
    out = self.env().state_observation_buffers(n);
    self.env().observe_states(static_cast<const int32_t*>(ids.data()), static_cast<const float*>(x.data()),
                              static_cast<const float*>(g.data()), n, out);
    if (self.on_cuda()) self.env().synchronize();
  }
  return arrays_of(self, out, "obs/");
}

// set_state's inputs: NumPy arrays on the cpu of the dtype and shape, on
// both backends.
nb::ndarray<nb::ro, nb::device::cpu> host_state_input(nb::handle h, const char* name, nb::dlpack::dtype dtype,
                                                      const char* dtype_name, int64_t n, bool pairs) {
  const std::string want = std::string(dtype_name) + " [" + (n < 0 ? std::string("N") : std::to_string(n)) +
                           (pairs ? ", 2]" : "]") + " C-contiguous array on the cpu";
  nb::ndarray<nb::ro, nb::device::cpu> a;
  if (!nb::try_cast(h, a, false)) {
    fail(std::string("set_state: ") + name + " must be a " + want + ", got a " + type_name_of(h));
  }
  const bool shape_ok = a.ndim() == (pairs ? 2u : 1u) && (n < 0 || a.shape(0) == size_t(n)) &&
                        (!pairs || a.shape(1) == 2);
  const bool contiguous = shape_ok && (a.shape(0) <= 1 || a.stride(0) == (pairs ? 2 : 1)) &&
                          (!pairs || a.stride(1) == 1);
  if (a.dtype() != dtype || !shape_ok || !contiguous) {
    fail(std::string("set_state: ") + name + " must be a " + want + ", got " + dtype_text(a.dtype()) + " " +
         shape_text(a) + (contiguous || !shape_ok ? "" : " (strided)"));
  }
  return a;
}

void set_state(PyBatchEnv& self, nb::handle env_indices, nb::handle positions, nb::handle goals, nb::handle map_ids) {
  auto e = host_state_input(env_indices, "env_indices", nb::dtype<int32_t>(), "int32", -1, false);
  const int64_t n = int64_t(e.shape(0));
  auto x = host_state_input(positions, "positions", nb::dtype<float>(), "float32", n, true);
  auto g = host_state_input(goals, "goals", nb::dtype<float>(), "float32", n, true);
  auto ids = host_state_input(map_ids, "map_ids", nb::dtype<int32_t>(), "int32", n, false);
  nb::gil_scoped_release release;
  std::lock_guard<std::mutex> lock(self.mutex());
  self.env().set_state(static_cast<const int32_t*>(e.data()), static_cast<const float*>(x.data()),
                       static_cast<const float*>(g.data()), static_cast<const int32_t*>(ids.data()), n);
}

nb::dict map_store_stats(PyBatchEnv& self) {
  const MapStoreStats s = self.env().map_store().stats();
  nb::dict d;
  d["maps"] = s.maps;
  d["bytes"] = s.bytes;
  d["pins"] = s.pins;
  d["max_bytes"] = s.max_bytes;
  return d;
}

void change_pins(PyBatchEnv& self, nb::handle ids, bool pin) {
  nb::ndarray<nb::ro, nb::device::cpu> a;
  if (!nb::try_cast(ids, a, false) || a.dtype() != nb::dtype<int32_t>() || a.ndim() != 1 ||
      (a.shape(0) > 1 && a.stride(0) != 1)) {
    fail(std::string(pin ? "pin_maps" : "unpin_maps") + ": map ids must be a contiguous int32 [N] array on the cpu");
  }
  std::lock_guard<std::mutex> lock(self.mutex());
  const int32_t* p = static_cast<const int32_t*>(a.data());
  if (pin) {
    self.env().map_store().pin(p, int64_t(a.shape(0)));
  } else {
    self.env().map_store().unpin(p, int64_t(a.shape(0)));
  }
}

nb::dict buffer_pointers(PyBatchEnv& self) {
  nb::dict out;
  for (const BufferView& v : self.views()) out[v.name.c_str()] = reinterpret_cast<uintptr_t>(v.data);
  return out;
}

nb::dict stats(PyBatchEnv& self) {
  EnvStats s;
  {
    nb::gil_scoped_release release;
    std::lock_guard<std::mutex> lock(self.mutex());
    s = self.env().stats();
  }
  const double age = self.age_seconds();
  nb::dict d;
  d["steps"] = s.steps;
  d["resets"] = s.resets;
  d["collisions"] = s.collisions;
  d["successes"] = s.successes;
  d["truncations"] = s.truncations;
  d["fresh_resets"] = s.fresh_resets;
  d["fresh_fraction"] = s.fresh_fraction();
  d["maps_generated"] = s.maps_generated;
  d["generation_seconds"] = s.generation_seconds;
  d["reset_seconds"] = s.reset_seconds;
  // maps generated (since the env was built, including its initial pool) per
  // second of wall time since then
  d["maps_per_second"] = age > 0 ? double(s.maps_generated) / age : 0.0;
  d["seconds"] = age;
  return d;
}

// The map behind a global map id (state/map_id, final/map_id): explicit maps
// by index; generated maps regenerated from their generator and seed.
PyMap map_of(PyBatchEnv& self, int64_t map_id) {
  const EnvConfig& c = self.config();
  if (!c.maps.empty()) {
    if (map_id < 0 || map_id >= int64_t(c.maps.size())) {
      fail("map_of: map id " + std::to_string(map_id) + " is outside [0, " + std::to_string(c.maps.size()) + ")");
    }
    return PyMap(c.maps[size_t(map_id)]);
  }
  std::string generator;
  uint64_t seed;
  if (c.regime == Regime::bounded) {
    const int64_t total = int64_t(c.generators.size()) * c.bounded_seeds;
    if (map_id < 0 || map_id >= total) {
      fail("map_of: map id " + std::to_string(map_id) + " is outside the bounded set [0, " + std::to_string(total) + ")");
    }
    generator = c.generators[size_t(map_id / c.bounded_seeds)];
    seed = c.seed_base + uint64_t(map_id % c.bounded_seeds);
  } else {
    if (map_id < 0) fail("map_of: map id " + std::to_string(map_id) + " is negative");
    generator = stream_generator(c, map_id);
    seed = stream_map_seed(c, self.episode_seed(), map_id);
  }
  nb::gil_scoped_release release;
  return PyMap(generate_map(generator, seed, c.budget));
}

}  // namespace
}  // namespace hexnav

NB_MODULE(_hexnav, m) {
  using namespace hexnav;
  m.doc() = "hexnav: batched 2D navigation environments with geometric observations (C++ core)";
#if defined(HEXNAV_VERSION)
  m.attr("__version__") = HEXNAV_VERSION;
#endif

  nb::exception<Error>(m, "Error", PyExc_ValueError);

  m.def("cuda_available", &cuda_available, "Whether a CUDA device answers (False when built without CUDA).");
  m.def("generator_names", [] { return generator_names(); }, "The map generator families.");

  nb::class_<PyMap>(m, "Map", "An obstacle map inside D = [0,1]^2 with its triangulations (always valid).")
      .def_prop_ro("obstacles", [](const PyMap& p) { return obstacles_of(*p.map); },
                   "Obstacle polygons as [{'outer': float64 [n,2], 'holes': [float64 [m,2], ...]}, ...] "
                   "(outer counter-clockwise, holes clockwise).")
      .def_prop_ro("obstacle_triangles", [](const PyMap& p) { return triangle_array(p.map->geometry.obstacle_triangles); },
                   "float32 [T, 6]: rows (ax, ay, bx, by, cx, cy), counter-clockwise, in the stored order.")
      .def_prop_ro("free_triangles", [](const PyMap& p) { return triangle_array(p.map->geometry.free_triangles); },
                   "float32 [F, 6]: the free space's triangulation.")
      .def_prop_ro("obstacle_of_triangle",
                   [](const PyMap& p) {
                     const std::vector<int32_t>& v = p.map->geometry.obstacle_of_triangle;
                     OwnedArray<int32_t> a = new_numpy_array<int32_t>({v.size()});
                     if (!v.empty()) std::memcpy(a.data, v.data(), v.size() * sizeof(int32_t));
                     return a.array;
                   },
                   "int32 [T]: the obstacle polygon of each obstacle triangle.")
      .def_prop_ro("meta", [](const PyMap& p) { return nb::module_::import_("json").attr("loads")(p.map->meta_json); },
                   "The map's meta object (generator, seed, budget for generated maps).")
      .def("to_json", [](const PyMap& p) { return map_to_json(*p.map); }, "The map in the hexnav-map/1 JSON format.")
      .def("save", [](const PyMap& p, const std::filesystem::path& path) { save_map(*p.map, path.string()); }, "path"_a,
           "Writes the map as hexnav-map/1 JSON (atomically: a temporary file, then a rename).")
      .def("__getstate__", [](const PyMap& p) { return map_to_json(*p.map); })
      .def("__setstate__", [](PyMap& p, const std::string& text) { new (&p) PyMap(parse_map(text, "<pickle>")); })
      .def("__repr__", [](const PyMap& p) {
        const ProcessedGeometry& g = p.map->geometry;
        return "hexnav.Map(obstacles=" + std::to_string(g.obstacles.size()) +
               ", obstacle_triangles=" + std::to_string(g.obstacle_triangles.size()) +
               ", free_triangles=" + std::to_string(g.free_triangles.size()) + ")";
      });

  m.def(
      "load_map", [](const std::filesystem::path& path) { return PyMap(load_map(path.string())); }, "path"_a,
      "Reads and validates a map file (hexnav-map/1 JSON or a GeoJSON FeatureCollection of Polygons).");
  m.def(
      "parse_map", [](const std::string& text, const std::string& where) { return PyMap(parse_map(text, where)); },
      "text"_a, "where"_a = "<string>", "Parses and validates map text; `where` names the source in errors.");
  m.def(
      "generate_map",
      [](const std::string& generator, nb::handle seed, const std::string& budget) {
        const uint64_t s = uint64_setting(seed, "generate_map: seed");
        const Budget b = parse_budget(budget);
        nb::gil_scoped_release release;
        return PyMap(generate_map(generator, s, b));
      },
      "generator"_a, "seed"_a, "budget"_a = "complex",
      "Map `seed` of a generator family; budget 'simple' (6x10), 'complex' (64x256) or 'PxT'.");
  m.def(
      "make_map",
      [](nb::handle obstacles, const std::string& where) {
        std::vector<Polygon> polygons = polygons_from(obstacles);
        nb::gil_scoped_release release;
        return PyMap(make_map(polygons, where));
      },
      "obstacles"_a, "where"_a = "<python>",
      "Validates and processes raw polygons ({'outer': [[x,y],...], 'holes': [...]} or bare rings) into a Map.");

  m.def("observe", &observe, "map"_a, "agent"_a, "goal"_a, "obs"_a = "hex", "settings"_a,
        "The observation of an agent (agent, goal: [2]) or of n agents ([n, 2]) on a map, as a dict of NumPy "
        "arrays (leading n when batched), computed by the CPU builders. Settings: s, R, M, K_cell, n_max, G, P, "
        "rho, static_resolution, epsilon (defaults as the environment's).");

  nb::class_<PyBatchEnv>(m, "_BatchEnv",
                         "The batch environment (low level): B environments stepped by the CPU or CUDA backend. "
                         "Settings are keyword arguments with the names of EnvConfig.")
      .def(
          "__init__", [](PyBatchEnv* self, const nb::kwargs& kwargs) { new (self) PyBatchEnv(env_settings_from(kwargs)); },
          "Builds the environments (and their maps) and resets them with `seed`. Settings (EnvConfig, defaults "
          "of DESIGN sections 2-3): num_envs, device ('cpu', 'cuda', None = cuda where a device answers), obs "
          "('hex', 'tris', 'raster', 'none'), generators, budget, regime ('bounded', 'unbounded'), seed, "
          "bounded_seeds, seed_base, map_stream ('training', 'held-out'), rank, map_store_bytes, pool_size, "
          "refresh_steps, num_threads, generator_threads, fixed_difficulty "
          "(None = the curriculum), alpha, epsilon, t_max, tries_per_level, s, R, M, K_cell, n_max, G, P, rho, "
          "static_resolution, observe_on_step (False: step() leaves the observation to observe()), maps (a list of "
          "hexnav.Map: exactly these maps). Unknown names and impossible values "
          "raise hexnav.Error.")
      .def_prop_ro("num_envs", [](PyBatchEnv& s) { return s.config().num_envs; })
      .def_prop_ro("device", [](PyBatchEnv& s) { return s.on_cuda() ? "cuda" : "cpu"; })
      .def_prop_ro("device_index", [](PyBatchEnv& s) { return s.device_index(); })
      .def_prop_ro(
          "cuda_stream",
          [](PyBatchEnv& s) -> nb::object {
            void* stream = s.env().native_stream();
            if (!stream) return nb::none();
            return nb::int_(reinterpret_cast<uintptr_t>(stream));
          },
          "The CUDA stream the backend queues its work on (an int cudaStream_t, e.g. for "
          "torch.cuda.ExternalStream), None on the CPU backend.")
      .def("config", [](PyBatchEnv& s) { return config_dict(s.config()); }, "The resolved settings.")
      .def(
          "reset",
          [](PyBatchEnv& s, nb::handle seed) {
            const uint64_t v = seed.is_none() ? s.config().seed : uint64_setting(seed, "seed");
            nb::gil_scoped_release release;
            std::lock_guard<std::mutex> lock(s.mutex());
            s.reset(v);
          },
          "seed"_a = nb::none(),
          "Resets every environment (the constructor's seed unless one is given) and computes the observation.")
      .def("step", &step, "actions"_a, "sync"_a = true,
           "One step of every environment. actions: float32 [B, 2] C-contiguous, ego frame: a NumPy array (cpu) or "
           "a DLPack CUDA tensor (cuda); never copied. Rejected actions (wrong shape, dtype, device; NaN or "
           "infinite) raise hexnav.Error and change no state. CUDA with sync=True (default): waits for the device "
           "before (the actions are complete) and after (outputs ready, a non-finite action raised here). With "
           "sync=False nothing waits: the caller orders its streams against cuda_stream (the actions complete "
           "before the step, outputs read after it), keeps the actions alive and unchanged until the step has "
           "run, and a non-finite action is raised by a later call (synchronize()).")
      .def(
          "observe",
          [](PyBatchEnv& s) {
            nb::gil_scoped_release release;
            std::lock_guard<std::mutex> lock(s.mutex());
            s.env().observe();
            if (s.on_cuda()) s.env().synchronize();
          },
          "Recomputes the observation buffers for the current state.")
      .def(
          "synchronize",
          [](PyBatchEnv& s) {
            nb::gil_scoped_release release;
            std::lock_guard<std::mutex> lock(s.mutex());
            s.env().synchronize();
          },
          "Waits for queued work and raises any error it reported (CUDA: a non-finite action).")
      .def("buffers", &buffers,
           "dict name -> array over the env's own memory (no copy): NumPy on cpu, PyTorch CUDA tensors on cuda. "
           "Names: state/position, state/goal, state/map_slot, state/map_id, state/step_count, state/episode, "
           "state/difficulty, outcome (0 running, 1 success, 2 collision, 3 timeout), reward, terminated, truncated, "
           "final/position, final/goal, final/map_id, obs/...")
      .def("buffer_pointers", &buffer_pointers, "dict name -> the address of the C++ buffer (an int).")
      .def(
          "curriculum",
          [](PyBatchEnv& s) {
            Curriculum c;
            {
              nb::gil_scoped_release release;
              std::lock_guard<std::mutex> lock(s.mutex());
              c = s.env().curriculum();
            }
            nb::dict d;
            d["ema"] = c.ema;
            d["mean"] = c.mean;
            return d;
          },
          "The adaptive curriculum: {'ema': success EMA, 'mean': difficulty mean}.")
      .def("stats", &stats,
           "Counters since the last reset (steps, resets, collisions, successes, truncations, fresh_resets, "
           "fresh_fraction) and map generation (maps_generated, generation_seconds, maps_per_second).")
      .def("map_of", &map_of, "map_id"_a, "The Map behind a global map id (explicit maps, or regenerated).")
      .def("observe_states", &observe_states, "map_ids"_a, "positions"_a, "goals"_a,
           "Observations of N given states (map id, position, goal), bit for bit the environment's own: map_ids "
           "int32 [N], positions and goals float32 [N, 2], on the env's device (NumPy on cpu, CUDA tensors on "
           "cuda). Returns a dict like the observation (E, tri_mask, ... with N rows) over env-owned memory, "
           "overwritten by the next call. The maps must be in the map store (pinned, or in the pool). Bad input "
           "raises hexnav.Error naming the row and value, and writes nothing.")
      .def("set_state", &set_state, "env_indices"_a, "positions"_a, "goals"_a, "map_ids"_a,
           "Places environments in given states, the validated way to change state (the state/ buffers are the "
           "environment's own): env_indices int32 [N], positions and goals float32 [N, 2], map_ids int32 [N] (maps "
           "the pool holds now, as state/map_id names them), NumPy arrays on both devices. Step count 0; episode, "
           "difficulty and the step outputs kept; the observation is recomputed. An index outside [0, B) or "
           "repeated, a point not finite, outside D or in or on an obstacle, a goal at its position, or a map "
           "not in the pool raises hexnav.Error naming the row and value, and nothing is written.")
      .def("map_store_stats", &map_store_stats,
           "The map store: {'maps': resident, 'bytes': their host bytes, 'pins', 'max_bytes': the bound (0: none)}.")
      .def("pin_maps", [](PyBatchEnv& s, nb::handle ids) { change_pins(s, ids, true); }, "map_ids"_a,
           "Pins resident maps (int32 [N]) so they stay resolvable after the pool replaces them.")
      .def("unpin_maps", [](PyBatchEnv& s, nb::handle ids) { change_pins(s, ids, false); }, "map_ids"_a,
           "Releases pins taken by pin_maps; a map is freed with its last pin.");
}
