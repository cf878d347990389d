#include "env/settings.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <sstream>
#include <utility>

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "env/memory_budget.h"
#include "maps/generators.h"

namespace hexnav {
namespace {

[[noreturn]] void reject(const Setting& s, const std::string& what) {
  throw Error("invalid environment setting: " + s.message_name() + " " + what);
}

// The shortest text that reads back as the same float ("0.15", not
// "0.150000006").
std::string float_text(double v) {
  const float f = float(v);
  if (std::isnan(f)) return "nan";
  if (std::isinf(f)) return f > 0 ? "inf" : "-inf";
  char buffer[64];
  const auto r = std::to_chars(buffer, buffer + sizeof buffer, f);
  return std::string(buffer, r.ptr);
}

// A bound as text: whole numbers in full (1048576, not 1.04858e+06).
std::string number_text(double v) {
  if (std::isfinite(v) && v == std::floor(v) && std::fabs(v) < 1e18) return std::to_string(int64_t(v));
  std::ostringstream s;
  s << v;
  return s.str();
}

std::string joined(const std::vector<std::string>& words, const char* separator = ", ") {
  std::string s;
  for (const std::string& w : words) s += (s.empty() ? "" : separator) + w;
  return s;
}

const char* type_word(const Setting& s) {
  switch (s.type) {
    case SettingType::flag: return "true or false";
    case SettingType::integer: return "an integer";
    case SettingType::real: return "a number";
    case SettingType::choice: return "a word";
    case SettingType::text: return "text";
    case SettingType::text_list: return "a list of words";
  }
  return "?";
}

[[noreturn]] void wrong_type(const Setting& s, const SettingValue& v) {
  std::string shown = std::holds_alternative<std::monostate>(v) ? "None" : setting_text(s, v);
  throw Error(s.name + " = " + shown + " must be " + type_word(s));
}

// The storage range of an integer setting.
std::pair<long double, long double> storage_range(SettingStorage t) {
  switch (t) {
    case SettingStorage::int32: return {INT32_MIN, INT32_MAX};
    case SettingStorage::int64: return {(long double)INT64_MIN, (long double)INT64_MAX};
    case SettingStorage::uint64: return {0, (long double)UINT64_MAX};
    case SettingStorage::none: break;
  }
  return {0, 0};
}

std::string storage_range_text(SettingStorage t) {
  switch (t) {
    case SettingStorage::int32: return "[" + std::to_string(INT32_MIN) + ", " + std::to_string(INT32_MAX) + "]";
    case SettingStorage::int64: return "[" + std::to_string(INT64_MIN) + ", " + std::to_string(INT64_MAX) + "]";
    case SettingStorage::uint64: return "[0, 2^64)";
    case SettingStorage::none: break;
  }
  return "";
}

// Reads a whole number for an integer field of type T: int64_t and uint64_t
// values both arrive; outside T's range is an error naming the setting.
template <class T>
T whole_number(const Setting& s, const SettingValue& v) {
  if (const auto* i = std::get_if<int64_t>(&v)) {
    if (std::is_unsigned<T>::value ? *i < 0
                                   : (*i < int64_t(std::numeric_limits<T>::min()) ||
                                      *i > int64_t(std::numeric_limits<T>::max()))) {
      throw Error(s.name + " = " + std::to_string(*i) + " is outside " + storage_range_text(s.storage));
    }
    return T(*i);
  }
  if (const auto* u = std::get_if<uint64_t>(&v)) {
    if (*u > uint64_t(std::numeric_limits<T>::max())) {
      throw Error(s.name + " = " + std::to_string(*u) + " is outside " + storage_range_text(s.storage));
    }
    return T(*u);
  }
  wrong_type(s, v);
}

double real_number(const Setting& s, const SettingValue& v) {
  if (const auto* d = std::get_if<double>(&v)) return *d;
  if (const auto* i = std::get_if<int64_t>(&v)) return double(*i);
  if (const auto* u = std::get_if<uint64_t>(&v)) return double(*u);
  wrong_type(s, v);
}

// ------------------------------------------------------------ entries

// A field of EnvConfig reached through `field`, which returns a reference
// to it (one lambda serves both reading and writing).
template <class T, class Field>
void bind_field(Setting& s, Field field) {
  s.get = [field](const EnvConfig& c) -> SettingValue {
    const T& v = field(const_cast<EnvConfig&>(c));
    if constexpr (std::is_same<T, bool>::value) {
      return v;
    } else if constexpr (std::is_same<T, float>::value) {
      return double(v);
    } else if constexpr (std::is_same<T, uint64_t>::value) {
      return v;
    } else if constexpr (std::is_integral<T>::value) {
      return int64_t(v);
    } else {
      return v;  // std::string, std::vector<std::string>
    }
  };
  s.set = [field, s_copy = s](EnvConfig& c, const SettingValue& v) {
    const Setting& s = s_copy;
    T& out = field(c);
    if constexpr (std::is_same<T, bool>::value) {
      const bool* b = std::get_if<bool>(&v);
      if (!b) wrong_type(s, v);
      out = *b;
    } else if constexpr (std::is_same<T, float>::value) {
      if (std::holds_alternative<std::monostate>(v)) {
        out = -1.0f;  // None: a negative value (env_settings() lets only fixed_difficulty have one)
      } else {
        out = float(real_number(s, v));
      }
    } else if constexpr (std::is_integral<T>::value) {
      out = whole_number<T>(s, v);
    } else if constexpr (std::is_same<T, std::string>::value) {
      const std::string* t = std::get_if<std::string>(&v);
      if (!t) wrong_type(s, v);
      out = *t;
    } else {
      if (const auto* list = std::get_if<std::vector<std::string>>(&v)) {
        out = *list;
      } else if (const auto* one = std::get_if<std::string>(&v)) {
        out = {*one};
      } else {
        wrong_type(s, v);
      }
    }
  };
}

template <class T, class Field>
Setting make(const char* name, const char* group, const char* help, Field field) {
  Setting s;
  s.name = name;
  s.group = group;
  s.help = help;
  if constexpr (std::is_same<T, bool>::value) {
    s.type = SettingType::flag;
  } else if constexpr (std::is_same<T, float>::value) {
    s.type = SettingType::real;
  } else if constexpr (std::is_integral<T>::value) {
    s.type = SettingType::integer;
    s.storage = std::is_same<T, int32_t>::value   ? SettingStorage::int32
                : std::is_same<T, int64_t>::value ? SettingStorage::int64
                                                  : SettingStorage::uint64;
  } else if constexpr (std::is_same<T, std::string>::value) {
    s.type = SettingType::text;
  } else {
    s.type = SettingType::text_list;
  }
  bind_field<T>(s, field);
  return s;
}

// An enum field written as one word of `words`.
template <class E, class Field>
Setting make_choice(const char* name, const char* group, const char* help, const char* noun,
                    std::vector<std::pair<std::string, E>> words, Field field) {
  Setting s;
  s.name = name;
  s.group = group;
  s.help = help;
  s.type = SettingType::choice;
  s.choice_noun = noun;
  for (const auto& w : words) s.choices.push_back(w.first);
  s.get = [field, words](const EnvConfig& c) -> SettingValue {
    const E v = field(const_cast<EnvConfig&>(c));
    for (const auto& w : words) {
      if (w.second == v) return w.first;
    }
    throw Error("internal: no name for a value of setting " + std::string(words.front().first));
  };
  s.set = [field, words, s_name = s.name, noun = s.choice_noun, known = joined(s.choices)](EnvConfig& c,
                                                                                           const SettingValue& v) {
    const std::string* t = std::get_if<std::string>(&v);
    if (!t) throw Error(s_name + " must be one of " + known);
    for (const auto& w : words) {
      if (w.first == *t) {
        field(c) = w.second;
        return;
      }
    }
    throw Error(s_name + " = \"" + *t + "\" is not " + noun + " (known: " + known + ")");
  };
  return s;
}

std::vector<Setting> build_table() {
  std::vector<Setting> t;
  auto add = [&t](Setting s) -> Setting& {
    t.push_back(std::move(s));
    return t.back();
  };

  // batch
  add(make<int32_t>("num_envs", "batch", "Environments stepped together (B)",
                    [](EnvConfig& c) -> int32_t& { return c.num_envs; }))
      .lo = 1;
  add(make<uint64_t>("seed", "batch", "Episode seed: the reset streams and the unbounded regime's map stream",
                     [](EnvConfig& c) -> uint64_t& { return c.seed; }));
  add(make_choice<Backend>("device", "batch",
                           "The backend that steps the environments (Python leaves it out: None)", "a device",
                           {{"cpu", Backend::cpu}, {"cuda", Backend::cuda}},
                           [](EnvConfig& c) -> Backend& { return c.backend; }))
      .none_means = "cuda where a device answers, else cpu";
  {
    Setting& s = add(make<int32_t>("num_threads", "batch", "CPU backend threads, 0 = all cores",
                                   [](EnvConfig& c) -> int32_t& { return c.num_threads; }));
    s.lo = 0;
    s.thread_count = true;
  }
  add(make<int64_t>("memory_limit_bytes", "batch",
                    "Bound on the estimated memory of buffers, pool and maps, bytes; 0 = half the machine's "
                    "(and the device's) memory",
                    [](EnvConfig& c) -> int64_t& { return c.memory_limit_bytes; }))
      .lo = 0;

  // task
  {
    Setting& s = add(make<float>("alpha", "task", "Step length per unit action, world units",
                                 [](EnvConfig& c) -> float& { return c.task.alpha; }));
    s.lo = 0;
    s.lo_open = true;
  }
  {
    Setting& s = add(make<float>("epsilon", "task", "Goal radius, world units",
                                 [](EnvConfig& c) -> float& { return c.task.epsilon; }));
    s.lo = 0;
    s.lo_open = true;
    s.observation = true;
  }
  add(make<int32_t>("t_max", "task", "Steps before truncation",
                    [](EnvConfig& c) -> int32_t& { return c.task.t_max; }))
      .lo = 1;

  // reset
  {
    Setting& s = add(make<int32_t>("tries_per_level", "reset", "Reset sampler tries per difficulty level",
                                   [](EnvConfig& c) -> int32_t& { return c.reset.tries_per_level; }));
    s.lo = 1;
    s.hi = kMaxTriesPerLevel;
  }
  {
    Setting& s = add(make<float>("fixed_difficulty", "reset",
                                 "Every reset at this difficulty t in [0, 1]; negative (None) = the adaptive curriculum",
                                 [](EnvConfig& c) -> float& { return c.reset.fixed_difficulty; }));
    s.lo = 0;
    s.hi = 1;
    s.negative_means = "the curriculum";
    s.none_means = "the adaptive curriculum";
  }
  {
    Setting& s = add(make<float>("no_sight_probability", "reset",
                                 "A reset at difficulty t asks for no line of sight with probability this x t",
                                 [](EnvConfig& c) -> float& { return c.reset.no_sight_probability; }));
    s.lo = 0;
    s.hi = 1;
  }
  add(make<bool>("goal_in_start_component", "reset",
                 "Goals drawn from the start's connected component of the free space (every task has a path)",
                 [](EnvConfig& c) -> bool& { return c.reset.goal_in_start_component; }));

  // observation
  add(make_choice<ObsKind>("obs", "observation", "Observation kind", "an observation kind",
                           {{"hex", ObsKind::hex}, {"tris", ObsKind::tris}, {"raster", ObsKind::raster},
                            {"none", ObsKind::none}},
                           [](EnvConfig& c) -> ObsKind& { return c.obs; }))
      .none_means = "none";
  add(make<bool>("observe_on_step", "observation",
                 "step() and reset() recompute the observation (off: the caller asks with observe())",
                 [](EnvConfig& c) -> bool& { return c.observe_on_step; }));

  // hex (s is also TRIS's feature scale: one setting sets both)
  {
    Setting& s = add(make<float>("s", "hex", "HEX cell circumradius and TRIS feature scale, world units",
                                 [](EnvConfig& c) -> float& { return c.hex.s; }));
    s.lo = 0;
    s.lo_open = true;
    s.observation = true;
    auto set_hex = s.set;
    s.set = [set_hex](EnvConfig& c, const SettingValue& v) {
      set_hex(c, v);
      c.tris.s = c.hex.s;
    };
  }
  {
    Setting& s = add(make<int32_t>("R", "hex", "HEX ring radius: the cells at hex distance <= R exist",
                                   [](EnvConfig& c) -> int32_t& { return c.hex.R; }));
    s.lo = 0;
    s.hi = 64;
    s.observation = true;
  }
  {
    Setting& s = add(make<int32_t>("M", "hex", "HEX occupied cells kept, nearest first",
                                   [](EnvConfig& c) -> int32_t& { return c.hex.M; }));
    s.lo = 1;
    s.hi = kMaxCellsKept;
    s.observation = true;
  }
  {
    Setting& s = add(make<int32_t>("K_cell", "hex", "HEX triangles kept per cell, largest first",
                                   [](EnvConfig& c) -> int32_t& { return c.hex.K_cell; }));
    s.lo = 1;
    s.hi = kMaxTrianglesPerCell;
    s.aliases = {"K"};
    s.observation = true;
  }

  // tris
  {
    Setting& s = add(make<int32_t>("n_max", "tris", "TRIS nearest obstacle triangles kept",
                                   [](EnvConfig& c) -> int32_t& { return c.tris.n_max; }));
    s.label = "N_max";
    s.lo = 1;
    s.hi = kMaxTrisTriangles;
    s.observation = true;
  }

  // raster
  {
    Setting& s = add(make<int32_t>("G", "raster", "RASTER global map resolution",
                                   [](EnvConfig& c) -> int32_t& { return c.raster.G; }));
    s.lo = 1;
    s.hi = kMaxRasterSide;
    s.observation = true;
  }
  {
    Setting& s = add(make<int32_t>("P", "raster", "RASTER local crop resolution",
                                   [](EnvConfig& c) -> int32_t& { return c.raster.P; }));
    s.lo = 1;
    s.hi = kMaxRasterSide;
    s.observation = true;
  }
  {
    Setting& s = add(make<float>("rho", "raster", "RASTER local crop half-width, world units",
                                 [](EnvConfig& c) -> float& { return c.raster.rho; }));
    s.lo = 0;
    s.lo_open = true;
    s.observation = true;
  }
  {
    Setting& s = add(make<int32_t>("static_resolution", "raster",
                                   "RASTER per-map grid the local crop reads bilinearly",
                                   [](EnvConfig& c) -> int32_t& { return c.raster.static_resolution; }));
    s.label = "raster static_resolution";
    s.lo = 2;
    s.hi = kMaxStaticResolution;
    s.observation = true;
  }

  // maps
  {
    Setting& s = add(make<int32_t>("generator_threads", "maps", "Host threads generating maps, 0 = all cores",
                                   [](EnvConfig& c) -> int32_t& { return c.generator_threads; }));
    s.lo = 0;
    s.thread_count = true;
  }
  {
    Setting& s = add(make<std::vector<std::string>>("generators", "maps", "Training generator families",
                                                    [](EnvConfig& c) -> std::vector<std::string>& {
                                                      return c.generators;
                                                    }));
    s.choices = generator_names();
    s.unlisted_choices = test_generator_names();
    s.choice_noun = "generator";
    s.generated_maps_only = true;
  }
  {
    Setting s;
    s.name = "budget";
    s.group = "maps";
    s.help = "Map budget: simple (6x10), complex (64x256) or PxT (P polygons of at most T triangles)";
    s.type = SettingType::text;
    s.generated_maps_only = true;
    s.get = [](const EnvConfig& c) -> SettingValue { return budget_name(c.budget); };
    s.set = [](EnvConfig& c, const SettingValue& v) {
      const std::string* t = std::get_if<std::string>(&v);
      if (!t) throw Error("budget must be text: simple, complex or PxT");
      c.budget = parse_budget(*t);
    };
    add(std::move(s));
  }
  add(make_choice<Regime>("regime", "maps",
                          "unbounded: a refreshed pool fed by a stream of map seeds; bounded: a fixed set of maps",
                          "a regime", {{"bounded", Regime::bounded}, {"unbounded", Regime::unbounded}},
                          [](EnvConfig& c) -> Regime& { return c.regime; }))
      .generated_maps_only = true;
  {
    Setting& s = add(make<int32_t>("bounded_seeds", "maps",
                                   "Bounded: map seeds [seed_base, seed_base + n) of each generator",
                                   [](EnvConfig& c) -> int32_t& { return c.bounded_seeds; }));
    s.lo = 1;
    s.generated_maps_only = true;
  }
  add(make<uint64_t>("seed_base", "maps", "Bounded: the first map seed",
                     [](EnvConfig& c) -> uint64_t& { return c.seed_base; }))
      .generated_maps_only = true;
  add(make_choice<MapStream>("map_stream", "maps",
                             "Unbounded: the stream's map seeds (training, or held-out for ID-Unseen evaluation)",
                             "a map stream", {{"training", MapStream::training}, {"held-out", MapStream::held_out}},
                             [](EnvConfig& c) -> MapStream& { return c.map_stream; }))
      .generated_maps_only = true;
  {
    Setting& s = add(make<int32_t>("rank", "maps",
                                   "Data-parallel rank: its own map stream and reset streams",
                                   [](EnvConfig& c) -> int32_t& { return c.rank; }));
    s.lo = 0;
    s.hi = 255;
    s.generated_maps_only = true;
  }
  {
    Setting& s = add(make<int32_t>("pool_size", "maps", "Unbounded: maps resident at once",
                                   [](EnvConfig& c) -> int32_t& { return c.pool_size; }));
    s.lo = 1;
    s.generated_maps_only = true;
  }
  {
    Setting& s = add(make<int32_t>("refresh_steps", "maps", "Unbounded: used maps replaced every this many steps",
                                   [](EnvConfig& c) -> int32_t& { return c.refresh_steps; }));
    s.lo = 1;
    s.generated_maps_only = true;
  }
  {
    Setting& s = add(make<int64_t>("map_store_bytes", "maps",
                                   "Bound on the host bytes of the maps the map store holds, 0 = none",
                                   [](EnvConfig& c) -> int64_t& { return c.map_store_bytes; }));
    s.lo = 0;
    s.generated_maps_only = true;
  }

  // None / null: refused unless the setting says what it means (a word of
  // a choice, or a negative real).
  for (Setting& s : t) {
    s.set = [set = s.set, name = s.name, none_means = s.none_means, choices = s.choices,
             type = s.type](EnvConfig& c, const SettingValue& v) {
      if (!std::holds_alternative<std::monostate>(v)) return set(c, v);
      if (type == SettingType::choice && std::find(choices.begin(), choices.end(), none_means) != choices.end()) {
        return set(c, none_means);
      }
      if (type == SettingType::real && !none_means.empty()) return set(c, v);
      throw Error(name + " = None is not allowed");
    };
  }
  return t;
}

}  // namespace

std::string Setting::flag() const {
  std::string f = "--" + name;
  for (char& ch : f) {
    if (ch == '_') ch = '-';
  }
  return f;
}

const std::vector<Setting>& env_settings() {
  static const std::vector<Setting> table = build_table();
  return table;
}

const Setting* find_env_setting(const std::string& name) {
  for (const Setting& s : env_settings()) {
    if (s.name == name) return &s;
    for (const std::string& a : s.aliases) {
      if (a == name) return &s;
    }
  }
  return nullptr;
}

std::string env_setting_names() {
  std::vector<std::string> names;
  for (const Setting& s : env_settings()) {
    names.push_back(s.name);
    for (const std::string& a : s.aliases) names.push_back(a);
  }
  return joined(names);
}

std::string setting_text(const Setting& s, const SettingValue& v) {
  struct Visit {
    const Setting& s;
    std::string operator()(std::monostate) const { return "none"; }
    std::string operator()(bool b) const { return b ? "true" : "false"; }
    std::string operator()(int64_t i) const { return std::to_string(i); }
    std::string operator()(uint64_t u) const { return std::to_string(u); }
    std::string operator()(double d) const { return float_text(d); }
    std::string operator()(const std::string& t) const { return t; }
    std::string operator()(const std::vector<std::string>& l) const { return joined(l, ","); }
  };
  return std::visit(Visit{s}, v);
}

SettingValue setting_value_from_text(const Setting& s, const std::string& text) {
  auto bad = [&](const std::string& rule) -> Error { return Error(s.name + " = \"" + text + "\" " + rule); };
  switch (s.type) {
    case SettingType::flag:
      if (text == "true" || text == "1" || text == "on") return true;
      if (text == "false" || text == "0" || text == "off") return false;
      throw bad("must be true or false");
    case SettingType::integer: {
      const char* begin = text.data();
      const char* end = begin + text.size();
      if (s.storage == SettingStorage::uint64) {
        uint64_t u = 0;
        const auto r = std::from_chars(begin, end, u);
        if (text.empty() || r.ec != std::errc() || r.ptr != end) {
          throw bad("must be an unsigned integer in [0, 2^64 - 1]");
        }
        return u;
      }
      int64_t i = 0;
      const auto r = std::from_chars(begin, end, i);
      const auto [lo, hi] = storage_range(s.storage);
      if (text.empty() || r.ec != std::errc() || r.ptr != end || (long double)i < lo || (long double)i > hi) {
        throw bad("must be an integer in " + storage_range_text(s.storage));
      }
      return i;
    }
    case SettingType::real: {
      if (text == "none" && !s.none_means.empty()) return std::monostate{};
      char* end = nullptr;
      const double d = std::strtod(text.c_str(), &end);
      if (text.empty() || end != text.c_str() + text.size()) throw bad("must be a number");
      return double(float(d));  // the value the float field will hold
    }
    case SettingType::choice:
    case SettingType::text:
      return text;
    case SettingType::text_list: {
      std::vector<std::string> out;
      std::stringstream in(text);
      for (std::string item; std::getline(in, item, ',');) {
        if (!item.empty()) out.push_back(item);
      }
      return out;
    }
  }
  throw bad("has an unknown type");
}

void check_setting(const Setting& s, const SettingValue& v) {
  if (s.type == SettingType::text_list) {
    const auto* list = std::get_if<std::vector<std::string>>(&v);
    if (!list || s.choices.empty()) return;
    if (list->empty()) throw Error("invalid environment setting: the " + s.choice_noun + " list is empty");
    for (const std::string& w : *list) {
      bool known = false;
      for (const std::string& c : s.choices) known = known || c == w;
      for (const std::string& c : s.unlisted_choices) known = known || c == w;
      if (!known) {
        throw Error("invalid environment setting: unknown " + s.choice_noun + " \"" + w + "\" (known: " +
                    joined(s.choices) + ")");
      }
    }
    return;
  }
  if (s.type == SettingType::integer) {
    const long double x = std::holds_alternative<uint64_t>(v) ? (long double)std::get<uint64_t>(v)
                                                              : (long double)std::get<int64_t>(v);
    const std::string shown = setting_text(s, v);
    if (s.lo && x < *s.lo) reject(s, "= " + shown + " must be >= " + number_text(*s.lo));
    if (s.hi && x > *s.hi) reject(s, "= " + shown + " must be <= " + number_text(*s.hi));
    if (s.thread_count) {
      const int64_t cap = int64_t(kThreadsPerCore) * core_count();
      if (x > cap) {
        reject(s, "= " + shown + " must be <= " + std::to_string(cap) + " (" + std::to_string(kThreadsPerCore) +
                      " x the " + std::to_string(core_count()) + " cores; 0 = all cores)");
      }
    }
    return;
  }
  if (s.type == SettingType::real) {
    const double x = std::get<double>(v);
    // shown as the C++ stream prints a float (fixed_difficulty = 2, alpha = nan)
    std::ostringstream shown_stream;
    shown_stream << float(x);
    const std::string shown = shown_stream.str();
    if (!s.negative_means.empty() && x < 0) return;
    const bool in_range = (!s.lo || (s.lo_open ? x > *s.lo : x >= *s.lo)) && (!s.hi || x <= *s.hi);
    if (in_range && std::isfinite(x)) return;
    if (s.lo_open && !s.hi) reject(s, "= " + shown + " must be a finite number > " + number_text(*s.lo));
    std::string rule = "must be in [" + number_text(s.lo ? *s.lo : -INFINITY) + ", " +
                       number_text(s.hi ? *s.hi : INFINITY) + "]";
    if (!s.negative_means.empty()) rule += " (or negative for " + s.negative_means + ")";
    reject(s, "= " + shown + " " + rule);
  }
}

std::string help_text(const Setting& s, bool with_default) {
  std::vector<std::string> notes;
  if (with_default) notes.push_back("default " + setting_text(s, s.get(EnvConfig{})));
  if (s.type == SettingType::integer || s.type == SettingType::real) {
    if (s.lo && s.hi) {
      notes.push_back(number_text(*s.lo) + " to " + number_text(*s.hi));
    } else if (s.lo) {
      notes.push_back(std::string(s.lo_open ? "> " : ">= ") + number_text(*s.lo));
    }
    if (s.thread_count) notes.push_back("at most " + std::to_string(kThreadsPerCore) + " x the cores");
  } else if (s.type == SettingType::choice || (s.type == SettingType::text_list && !s.choices.empty())) {
    notes.push_back(joined(s.choices, ", "));
  }
  if (!s.none_means.empty()) notes.push_back("None: " + s.none_means);
  return notes.empty() ? s.help : s.help + " (" + joined(notes, "; ") + ")";
}

std::string env_settings_doc() {
  std::string doc;
  std::string group;
  for (const Setting& s : env_settings()) {
    if (s.group != group) {
      group = s.group;
      doc += (doc.empty() ? "" : "\n") + group + ":\n";
    }
    doc += "  " + s.name;
    for (const std::string& a : s.aliases) doc += " (or " + a + ")";
    doc += ": " + help_text(s) + "\n";
  }
  return doc;
}

std::string env_config_json(const EnvConfig& c) {
  nlohmann::ordered_json j = nlohmann::ordered_json::object();
  for (const Setting& s : env_settings()) {
    const SettingValue v = s.get(c);
    struct Visit {
      nlohmann::ordered_json operator()(std::monostate) const { return nullptr; }
      nlohmann::ordered_json operator()(bool b) const { return b; }
      nlohmann::ordered_json operator()(int64_t i) const { return i; }
      nlohmann::ordered_json operator()(uint64_t u) const { return u; }
      nlohmann::ordered_json operator()(double d) const {
        if (!std::isfinite(float(d))) return float_text(d);  // JSON has no nan / inf
        return std::strtod(float_text(d).c_str(), nullptr);
      }
      nlohmann::ordered_json operator()(const std::string& t) const { return t; }
      nlohmann::ordered_json operator()(const std::vector<std::string>& l) const { return l; }
    };
    j[s.name] = std::visit(Visit{}, v);
  }
  return j.dump(2);
}

EnvConfig env_config_from_json(const std::string& text, EnvConfig c) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const std::exception& e) {
    throw Error(std::string("environment configuration: not valid JSON (") + e.what() + ")");
  }
  if (!j.is_object()) throw Error("environment configuration: expected a JSON object, got " + std::string(j.type_name()));
  for (auto it = j.begin(); it != j.end(); ++it) {
    const Setting* s = find_env_setting(it.key());
    if (!s) {
      throw Error("environment configuration: unknown setting \"" + it.key() + "\" (known: " + env_setting_names() +
                  ")");
    }
    const nlohmann::json& v = it.value();
    SettingValue value;
    if (v.is_null()) {
      value = std::monostate{};
    } else if (v.is_boolean()) {
      value = v.get<bool>();
    } else if (v.is_number_unsigned()) {
      value = v.get<uint64_t>();
    } else if (v.is_number_integer()) {
      value = v.get<int64_t>();
    } else if (v.is_number_float()) {
      value = v.get<double>();
    } else if (v.is_string()) {
      value = v.get<std::string>();
      if (s->type == SettingType::real) value = setting_value_from_text(*s, v.get<std::string>());  // "nan"
    } else if (v.is_array() && std::all_of(v.begin(), v.end(), [](const nlohmann::json& x) { return x.is_string(); })) {
      value = v.get<std::vector<std::string>>();
    } else {
      throw Error("environment configuration: \"" + it.key() + "\" = " + v.dump() + " must be " + type_word(*s));
    }
    // an integer-valued real ("alpha": 1) is a number; a number where a flag is expected is not
    if (s->type == SettingType::real) {
      if (const auto* i = std::get_if<int64_t>(&value)) value = double(*i);
      if (const auto* u = std::get_if<uint64_t>(&value)) value = double(*u);
    }
    if (s->type == SettingType::text_list && std::holds_alternative<std::string>(value)) {
      throw Error("environment configuration: \"" + it.key() + "\" = " + v.dump() + " must be a list of words");
    }
    try {
      s->set(c, value);
    } catch (const Error& e) {
      throw Error(std::string("environment configuration: ") + e.what());
    }
  }
  return c;
}

}  // namespace hexnav
