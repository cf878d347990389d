#pragma once
// One description of every environment setting (EnvConfig, env/config.h):
// its name, type, default, allowed values, help text and group. The front
// ends derive from this table and write no setting by hand: validate_config
// (ranges and allowed words), the `hexnav` command's flags
// (samples/hexnav/cli_common.h), the Python keyword arguments, their inverse
// and the VectorEnv docstring (bindings/), and the JSON of a saved
// configuration (env_config_json below). Adding a setting is one entry in
// env_settings() (settings.cpp).
//
// Plain C++: no CUDA, LibTorch or Python headers.
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include "env/config.h"

namespace hexnav {

// How a setting is written down (Python, JSON, the command line).
enum class SettingType {
  flag,       // true / false
  integer,    // a whole number in the storage's range (see SettingStorage)
  real,       // a finite or non-finite number, stored as float
  choice,     // one word of Setting::choices
  text,       // free text read by the setting (budget: "simple", "complex", "PxT")
  text_list,  // a list of words (Python list, JSON array, comma-separated on the command line)
};

// The C++ type of the field, so front ends read whole numbers without
// wrapping around.
enum class SettingStorage { none, int32, int64, uint64 };

// A setting's value as the front ends pass it: std::monostate is Python's
// None / JSON's null (allowed where Setting::none_means says what it means).
using SettingValue = std::variant<std::monostate, bool, int64_t, uint64_t, double, std::string, std::vector<std::string>>;

struct Setting {
  std::string name;                  // Python keyword, JSON key, config() key; the flag is --name with '_' as '-'
  SettingType type = SettingType::integer;
  SettingStorage storage = SettingStorage::none;
  std::string group;                 // batch, task, reset, observation, hex, tris, raster, maps
  std::string help;                  // meaning and units, one sentence (default and range are added by help_text)
  std::string label;                 // the name in validation messages (DESIGN's symbol: N_max), or empty: name
  std::vector<std::string> aliases;  // other accepted names (Python K for K_cell)
  // integer, real: the allowed range, checked by validate_config. lo_open:
  // the value must be > lo (reals: also finite).
  std::optional<double> lo, hi;
  bool lo_open = false;
  // real: a negative value is allowed and means this (fixed_difficulty: the
  // curriculum); None / null stand for -1.
  std::string negative_means;
  // integer: also at most kThreadsPerCore x the machine's cores (0 = all cores).
  bool thread_count = false;
  std::vector<std::string> choices;  // choice: the allowed words
  // text_list: words accepted beside the choices but not listed (the test
  // family wall-gap among the generators)
  std::vector<std::string> unlisted_choices;
  std::string choice_noun;           // choice: what a word names, for messages ("an observation kind")
  std::string none_means;            // what None / null means, or empty when they are not allowed
  bool observation = false;          // read by the observation builders (Python observe() accepts it)
  // Only where EnvConfig::maps is empty: settings of generated maps, which
  // explicit maps ignore (validate_config skips them then).
  bool generated_maps_only = false;

  // The field's value, and writing one. set() rejects (hexnav::Error naming
  // the setting and the value) a value of the wrong type, outside the
  // storage's range or not among the choices; the setting's own range is
  // validate_config's.
  std::function<SettingValue(const EnvConfig&)> get;
  std::function<void(EnvConfig&, const SettingValue&)> set;

  const std::string& message_name() const { return label.empty() ? name : label; }
  std::string flag() const;  // "--num-envs"
};

// Every setting, in the order of EnvConfig and of validation.
const std::vector<Setting>& env_settings();

// The setting called `name` (or one of its aliases); nullptr where none is.
const Setting* find_env_setting(const std::string& name);

// "num_envs, seed, ..." (aliases too), for "known:" lists.
std::string env_setting_names();

// A value as text ("0.15", "forest,ruins", "true") and back, for the
// command line. Text that does not read as the setting's type throws
// hexnav::Error: "<name> = <text> must be ...".
std::string setting_text(const Setting& s, const SettingValue& v);
SettingValue setting_value_from_text(const Setting& s, const std::string& text);

// Throws hexnav::Error where v is outside the setting's range or among the
// words it refuses (one setting alone, as validate_config checks it).
void check_setting(const Setting& s, const SettingValue& v);

// The setting's help with its default and allowed values appended, e.g.
// "HEX occupied cells kept, nearest first (default 24; 1 to 4096)"; without
// the default where a front end shows its own ("(1 to 4096)").
std::string help_text(const Setting& s, bool with_default = true);

// "name: help" lines of every setting of the table, for docstrings.
std::string env_settings_doc();

// JSON of every setting of a configuration (an object keyed by name), and
// back: each key present overrides `base`; an unknown key, a value of the
// wrong type or outside a storage's range throws hexnav::Error naming it.
// Explicit maps (EnvConfig::maps) are not settings and are not written.
std::string env_config_json(const EnvConfig& config);
EnvConfig env_config_from_json(const std::string& json, EnvConfig base = {});

}  // namespace hexnav
