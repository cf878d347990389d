// The one table of environment settings (env/settings.h): every setting it
// describes round-trips through the command line's options, the text form
// and the JSON of a configuration, and validation names the setting, the
// value and the rule.
#include <catch2/catch.hpp>

#include <cmath>
#include <set>
#include <string>
#include <vector>

#include "cli_common.h"
#include "core/error.h"
#include "env/config.h"
#include "env/settings.h"

using namespace hexnav;

namespace {

// A valid value of setting `s` other than its default.
SettingValue changed_value(const Setting& s) {
  const SettingValue d = s.get(EnvConfig{});
  switch (s.type) {
    case SettingType::flag: return !std::get<bool>(d);
    case SettingType::integer: {
      if (s.storage == SettingStorage::uint64) return std::get<uint64_t>(d) + (uint64_t(1) << 63) + 5;
      const int64_t v = std::get<int64_t>(d);
      if (s.thread_count) return int64_t(v == 1 ? 2 : 1);
      if (s.storage == SettingStorage::int64) return v + (int64_t(1) << 40) + 3;
      return s.hi && double(v + 3) > *s.hi ? int64_t(*s.lo) : v + 3;
    }
    case SettingType::real: {
      if (s.lo && s.hi) return *s.lo + (*s.hi - *s.lo) / 4;  // 0.25 in [0, 1]
      return double(float(std::get<double>(d) * 1.5 + 0.125));
    }
    case SettingType::choice:
      for (const std::string& c : s.choices) {
        if (c != std::get<std::string>(d)) return c;
      }
      break;
    case SettingType::text: return std::string("12x34");  // the budget
    case SettingType::text_list: return std::vector<std::string>{"maze", "city"};
  }
  FAIL("no changed value for setting " << s.name);
  return {};
}

// Every setting of `base` changed to its changed_value.
EnvConfig changed_config() {
  EnvConfig c;
  for (const Setting& s : env_settings()) s.set(c, changed_value(s));
  return c;
}

void require_same_settings(const EnvConfig& a, const EnvConfig& b) {
  for (const Setting& s : env_settings()) {
    INFO("setting " << s.name << ": " << setting_text(s, s.get(a)) << " vs " << setting_text(s, s.get(b)));
    CHECK(s.get(a) == s.get(b));
  }
}

}  // namespace

TEST_CASE("every setting has a unique name, a help text and a group", "[env][settings]") {
  std::set<std::string> names;
  for (const Setting& s : env_settings()) {
    INFO(s.name);
    CHECK(!s.help.empty());
    CHECK(!s.group.empty());
    CHECK(names.insert(s.name).second);
    for (const std::string& a : s.aliases) CHECK(names.insert(a).second);
    CHECK(find_env_setting(s.name) == &s);
    if (s.type == SettingType::choice) CHECK(!s.choices.empty());
  }
  CHECK(find_env_setting("K") == find_env_setting("K_cell"));
  CHECK(find_env_setting("colour") == nullptr);
}

TEST_CASE("each setting writes its own field and reads back what it wrote", "[env][settings]") {
  const std::string defaults = env_config_json(EnvConfig{});
  std::set<std::string> seen = {defaults};
  for (const Setting& s : env_settings()) {
    INFO(s.name);
    EnvConfig c;
    const SettingValue v = changed_value(s);
    REQUIRE(v != s.get(EnvConfig{}));
    s.set(c, v);
    CHECK(s.get(c) == v);
    // no other setting moved, and no two settings share a field
    for (const Setting& other : env_settings()) {
      if (&other != &s) CHECK(other.get(c) == other.get(EnvConfig{}));
    }
    CHECK(seen.insert(env_config_json(c)).second);
  }
}

TEST_CASE("every setting round-trips through its text, the JSON and the command line", "[env][settings]") {
  const EnvConfig expected = changed_config();
  REQUIRE_NOTHROW(validate_config(expected));

  SECTION("text") {
    for (const Setting& s : env_settings()) {
      INFO(s.name);
      CHECK(setting_value_from_text(s, setting_text(s, s.get(expected))) == s.get(expected));
    }
  }
  SECTION("JSON") {
    require_same_settings(env_config_from_json(env_config_json(expected)), expected);
    require_same_settings(env_config_from_json(env_config_json(EnvConfig{})), EnvConfig{});
    // keys left out keep the base's values
    require_same_settings(env_config_from_json("{}", expected), expected);
  }
  SECTION("command line") {
    EnvConfig parsed;
    CLI::App app("settings");
    cli::add_env_options(&app, &parsed);
    std::vector<std::string> args;
    for (const Setting& s : env_settings()) {
      args.push_back(s.flag());
      args.push_back(setting_text(s, s.get(expected)));
    }
    std::vector<const char*> argv = {"settings"};
    for (const std::string& a : args) argv.push_back(a.c_str());
    REQUIRE_NOTHROW(app.parse(int(argv.size()), argv.data()));
    require_same_settings(parsed, expected);
  }
  SECTION("command line, typed targets and aliases") {
    int32_t k_cell = 0, t_max = 0;
    float s = 0;
    std::string generators;
    CLI::App app("settings");
    cli::add_setting_option(&app, "K_cell", &k_cell);
    cli::add_setting_option(&app, "t_max", &t_max, "--steps");
    cli::add_setting_option(&app, "s", &s);
    cli::add_setting_option(&app, "generators", &generators);
    const char* argv[] = {"settings", "--K", "7", "--steps", "9", "--s", "0.25", "--generators", "maze,city"};
    REQUIRE_NOTHROW(app.parse(9, argv));
    CHECK(k_cell == 7);
    CHECK(t_max == 9);
    CHECK(s == 0.25f);
    CHECK(generators == "maze,city");
  }
}

TEST_CASE("the command line refuses values outside a setting's type or range, naming the rule", "[env][settings]") {
  struct Case {
    std::vector<std::string> args;
    std::string message;
  };
  const Case cases[] = {
      {{"--M", "0"}, "M = 0 must be >= 1"},
      {{"--M", "5000"}, "M = 5000 must be <= 4096"},
      {{"--n-max", "0"}, "N_max = 0 must be >= 1"},
      {{"--s", "0"}, "s = 0 must be a finite number > 0"},
      {{"--alpha", "nan"}, "alpha = nan must be a finite number > 0"},
      {{"--fixed-difficulty", "1.5"}, "fixed_difficulty = 1.5 must be in [0, 1] (or negative for the curriculum)"},
      {{"--t-max", "long"}, "t_max = \"long\" must be an integer"},
      {{"--seed", "-1"}, "seed = \"-1\" must be an unsigned integer"},
      {{"--obs", "bogus"}, "obs = \"bogus\" is not an observation kind (known: hex, tris, raster, none)"},
      {{"--generators", "forest,nope"}, "unknown generator \"nope\""},
      {{"--generators", ""}, "the generator list is empty"},
      {{"--budget", "huge"}, "budget \"huge\""},
      {{"--observe-on-step", "maybe"}, "observe_on_step = \"maybe\" must be true or false"},
  };
  for (const Case& c : cases) {
    INFO(c.args[0] << " " << c.args[1]);
    EnvConfig parsed;
    CLI::App app("settings");
    cli::add_env_options(&app, &parsed);
    std::vector<const char*> argv = {"settings"};
    for (const std::string& a : c.args) argv.push_back(a.c_str());
    CHECK_THROWS_WITH(app.parse(int(argv.size()), argv.data()), Catch::Contains(c.message));
  }
}

TEST_CASE("validation checks every setting's range from the table", "[env][settings]") {
  for (const Setting& s : env_settings()) {
    if (!s.lo || s.negative_means.size()) continue;
    INFO(s.name);
    EnvConfig c;
    const double below = s.lo_open ? *s.lo : *s.lo - 1;
    if (s.type == SettingType::integer) {
      s.set(c, int64_t(below));
    } else {
      s.set(c, below);
    }
    CHECK_THROWS_WITH(validate_config(c), Catch::Contains(s.message_name() + " = ") && Catch::Contains("must be"));
  }
}

TEST_CASE("a configuration's JSON names what it refuses", "[env][settings]") {
  CHECK_THROWS_WITH(env_config_from_json("[1]"), Catch::Contains("expected a JSON object"));
  CHECK_THROWS_WITH(env_config_from_json("{"), Catch::Contains("not valid JSON"));
  CHECK_THROWS_WITH(env_config_from_json(R"({"colour": 1})"),
                    Catch::Contains("unknown setting \"colour\"") && Catch::Contains("num_envs"));
  CHECK_THROWS_WITH(env_config_from_json(R"({"num_envs": "many"})"), Catch::Contains("num_envs"));
  CHECK_THROWS_WITH(env_config_from_json(R"({"num_envs": 5000000000})"),
                    Catch::Contains("num_envs = 5000000000 is outside"));
  CHECK_THROWS_WITH(env_config_from_json(R"({"observe_on_step": 1})"), Catch::Contains("observe_on_step"));
  CHECK_THROWS_WITH(env_config_from_json(R"({"regime": "sideways"})"), Catch::Contains("regime = \"sideways\""));
  CHECK_THROWS_WITH(env_config_from_json(R"({"generators": "forest"})"), Catch::Contains("must be a list"));
  // null is the curriculum where a setting says so, and refused elsewhere
  CHECK(env_config_from_json(R"({"fixed_difficulty": null})").reset.fixed_difficulty < 0);
  CHECK_THROWS_WITH(env_config_from_json(R"({"t_max": null})"), Catch::Contains("t_max = None is not allowed"));
}

TEST_CASE("the test family wall-gap is a training generator, accepted though not listed", "[env][settings]") {
  EnvConfig c = env_config_from_json(R"({"generators": ["wall-gap", "forest"]})");
  CHECK(c.generators == std::vector<std::string>{"wall-gap", "forest"});
  CHECK_NOTHROW(validate_config(c));
  EnvConfig typo;
  typo.generators = {"wall-gaps"};
  CHECK_THROWS_WITH(validate_config(typo),
                    Catch::Contains("unknown generator \"wall-gaps\"") && !Catch::Contains("wall-gap,"));
}
