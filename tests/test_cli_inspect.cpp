// `hexnav observe`, `hexnav collide` and `hexnav rollout` (samples/hexnav/
// observe_command.cpp, collide_command.cpp, rollout_command.cpp), run as the built program on a small map written to
// a temporary directory: their output is compared with the library calls it
// stands for (build_*_observation, EmbreeCollider), and their error paths
// must exit non-zero with a message on stderr.
#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "test_files.h"
#include "cpu/embree_collider.h"
#include "maps/map_view.h"
#include "maps/map_io.h"
#include "maps/prepared.h"
#include "obs/cpu_obs.h"
#include "obs/features.h"

namespace fs = std::filesystem;
using Catch::Matchers::Contains;
using json = nlohmann::json;
using namespace hexnav;

namespace {

using hexnav::test::read_text;
using hexnav::test::write_text;
// A square, a triangle and a box; dyadic coordinates, exact in float32, so
// the touching cases below are exact.
const char* const kMapText = R"({"format": "hexnav-map/1", "obstacles": [
  {"outer": [[0.375, 0.375], [0.625, 0.375], [0.625, 0.625], [0.375, 0.625]]},
  {"outer": [[0.75, 0.125], [0.875, 0.125], [0.8125, 0.25]]},
  {"outer": [[0.0625, 0.75], [0.3125, 0.75], [0.3125, 0.875], [0.0625, 0.875]]}
], "meta": {}})";

using hexnav::test::Run;

// A temporary directory holding the test map as map.json.
struct MapDir : hexnav::test::TempDir {
  const std::string map_file;
  MapDir() : TempDir("hexnav_test_cli_inspect"), map_file(file("map.json")) { write_text(map_file, kMapText); }
};

// Runs the hexnav program with `args`, `input` on its stdin.
Run hexnav_cli(const MapDir& dir, const std::vector<std::string>& args, const std::string& input = "") {
  return hexnav::test::run_program(HEXNAV_CLI, dir, args, input);
}

// The floats of a nested JSON array, row-major, after checking its shape.
std::vector<float> floats_of(const json& j, const std::vector<std::size_t>& shape, std::size_t dim = 0) {
  std::vector<float> out;
  if (dim == shape.size()) {
    REQUIRE(j.is_number());
    out.push_back(j.get<float>());
    return out;
  }
  REQUIRE(j.is_array());
  REQUIRE(j.size() == shape[dim]);
  for (const json& e : j) {
    const std::vector<float> part = floats_of(e, shape, dim + 1);
    out.insert(out.end(), part.begin(), part.end());
  }
  return out;
}

// Masks are written as the integers 0 and 1.
std::vector<uint8_t> mask_of(const json& j, const std::vector<std::size_t>& shape) {
  std::vector<uint8_t> out;
  for (float v : floats_of(j, shape)) {
    REQUIRE((v == 0.0f || v == 1.0f));
    out.push_back(uint8_t(v));
  }
  return out;
}

template <class T>
bool same_bits(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0;
}

using hexnav::test::is_png;

// A usage error: exit code 2, a message and the usage hint on stderr, nothing on stdout.
void check_usage_error(const Run& r, const std::string& message) {
  INFO("stderr: " << r.err);
  CHECK(r.code == 2);
  CHECK_THAT(r.err, Contains(message));
  CHECK_THAT(r.err, Contains("--help"));
  CHECK(r.out.empty());
}

}  // namespace

TEST_CASE("hexnav observe prints the HEX observation that build_hex_observation writes", "[cli]") {
  const MapDir dir;
  const std::string& map_file = dir.map_file;
  const PreparedMap prepared = prepare_map(load_map(map_file));
  const MapView view = view_of(prepared);
  const Vec2 agent{0.125f, 0.25f}, goal{0.875f, 0.75f};

  struct Case {
    std::vector<std::string> flags;
    HexConfig config;
  };
  HexConfig small;
  small.s = 0.25f;
  small.R = 2;
  small.M = 3;
  small.K_cell = 2;  // fewer slots than the square's triangles: the kept set is cut
  const Case cases[] = {{{}, HexConfig{}}, {{"--s", "0.25", "--R", "2", "--M", "3", "--K", "2"}, small}};
  for (const Case& c : cases) {
    const HexConfig& h = c.config;
    std::vector<std::string> args = {"observe", "--map", map_file, "--agent", "0.125", "0.25", "--goal", "0.875", "0.75"};
    args.insert(args.end(), c.flags.begin(), c.flags.end());
    const Run r = hexnav_cli(dir, args);
    INFO("M = " << h.M << ", K = " << h.K_cell << "; stderr: " << r.err);
    REQUIRE(r.code == 0);
    const json j = json::parse(r.out);
    REQUIRE(j.size() == 5);
    const std::size_t M = std::size_t(h.M), K = std::size_t(h.K_cell);

    std::vector<float> E(M * K * kTriangleFeatures), centers(M * 2), nav(kNavFeatures);
    std::vector<uint8_t> tri_mask(M * K), cell_mask(M);
    HexScratch scratch;
    build_hex_observation(view, agent, goal, h, scratch, E.data(), tri_mask.data(), centers.data(), cell_mask.data(),
                          nav.data());
    CHECK(same_bits(floats_of(j.at("E"), {M, K, std::size_t(kTriangleFeatures)}), E));
    CHECK(same_bits(mask_of(j.at("tri_mask"), {M, K}), tri_mask));
    CHECK(same_bits(floats_of(j.at("centers"), {M, 2}), centers));
    CHECK(same_bits(mask_of(j.at("cell_mask"), {M}), cell_mask));
    CHECK(same_bits(floats_of(j.at("nav"), {std::size_t(kNavFeatures)}), nav));
    int kept = 0;
    for (uint8_t m : tri_mask) kept += m;
    CHECK(kept > 0);
  }
}

TEST_CASE("hexnav observe --indices names the map triangles that HEX kept", "[cli]") {
  const MapDir dir;
  const std::string& map_file = dir.map_file;
  const PreparedMap prepared = prepare_map(load_map(map_file));
  const Run r = hexnav_cli(dir, {"observe", "--map", map_file, "--agent", "0.125", "0.25", "--goal", "0.875", "0.75",
                                 "--M", "4", "--K", "8", "--indices"});
  INFO("stderr: " << r.err);
  REQUIRE(r.code == 0);
  CHECK(r.err.empty());
  const json j = json::parse(r.out);
  const std::vector<float> E = floats_of(j.at("E"), {4, 8, std::size_t(kTriangleFeatures)});
  const std::vector<uint8_t> tri_mask = mask_of(j.at("tri_mask"), {4, 8});
  const std::vector<float> index = floats_of(j.at("tri_index"), {4, 8});
  const float s = HexConfig{}.s;
  std::vector<int> seen(prepared.triangles.size(), 0);
  for (std::size_t slot = 0; slot < index.size(); ++slot) {
    if (!tri_mask[slot]) {
      CHECK(index[slot] == -1.0f);
      continue;
    }
    const int t = int(index[slot]);
    REQUIRE(t >= 0);
    REQUIRE(std::size_t(t) < prepared.triangles.size());
    CHECK(++seen[std::size_t(t)] == 1);
    CHECK(E[slot * kTriangleFeatures + 11] == prepared.area[std::size_t(t)] / (s * s));  // the signed-area feature
  }
}

TEST_CASE("hexnav observe prints TRIS and RASTER observations as their builders write them", "[cli]") {
  const MapDir dir;
  const std::string& map_file = dir.map_file;
  const PreparedMap prepared = prepare_map(load_map(map_file));
  const MapView view = view_of(prepared);
  const Vec2 agent{0.125f, 0.25f}, goal{0.875f, 0.75f};

  SECTION("tris") {
    const Run r = hexnav_cli(dir, {"observe", "--map", map_file, "--agent", "0.125", "0.25", "--goal", "0.875",
                                   "0.75", "--obs", "tris", "--n-max", "12", "--s", "0.125"});
    INFO("stderr: " << r.err);
    REQUIRE(r.code == 0);
    const json j = json::parse(r.out);
    REQUIRE(j.size() == 3);
    TrisConfig c;
    c.n_max = 12;  // more than the map's triangles: padding rows
    c.s = 0.125f;
    std::vector<float> T(12 * kTriangleFeatures), nav(kNavFeatures);
    std::vector<uint8_t> mask(12);
    TrisScratch scratch;
    build_tris_observation(view, agent, goal, c, scratch, T.data(), mask.data(), nav.data());
    CHECK(same_bits(floats_of(j.at("T"), {12, std::size_t(kTriangleFeatures)}), T));
    CHECK(same_bits(mask_of(j.at("mask"), {12}), mask));
    CHECK(same_bits(floats_of(j.at("nav"), {std::size_t(kNavFeatures)}), nav));
  }
  SECTION("raster") {
    const Run r = hexnav_cli(dir, {"observe", "--map", map_file, "--agent", "0.125", "0.25", "--goal", "0.875",
                                   "0.75", "--obs", "raster", "--G", "8", "--P", "6", "--rho", "0.25"});
    INFO("stderr: " << r.err);
    REQUIRE(r.code == 0);
    const json j = json::parse(r.out);
    REQUIRE(j.size() == 3);
    RasterConfig c;
    c.G = 8;
    c.P = 6;
    c.rho = 0.25f;
    const RasterStatics statics = compute_raster_statics(view, c);
    std::vector<float> global(4 * 8 * 8), local(4 * 6 * 6), nav(kNavFeatures);
    build_raster_observation(view, statics, agent, goal, c, TaskConfig{}, global.data(), local.data(), nav.data());
    CHECK(same_bits(floats_of(j.at("global"), {4, 8, 8}), global));
    CHECK(same_bits(floats_of(j.at("local"), {4, 6, 6}), local));
    CHECK(same_bits(floats_of(j.at("nav"), {std::size_t(kNavFeatures)}), nav));
  }
}

TEST_CASE("hexnav observe rejects impossible inputs with a message", "[cli]") {
  const MapDir dir;
  const std::string& map_file = dir.map_file;
  const auto observe = [&](const std::vector<std::string>& extra, const char* agent_x = "0.125") {
    std::vector<std::string> args = {"observe", "--map", map_file, "--agent", agent_x, "0.25", "--goal", "0.875", "0.75"};
    args.insert(args.end(), extra.begin(), extra.end());
    return hexnav_cli(dir, args);
  };
  check_usage_error(hexnav_cli(dir, {"observe", "--map", map_file, "--agent", "0.5", "0.5", "--goal", "0.5", "0.5"}),
                    "at its goal");
  check_usage_error(observe({}, "1.5"), "outside D");
  check_usage_error(observe({}, "-0.25"), "outside D");
  check_usage_error(observe({}, "nan"), "not a finite number");
  check_usage_error(observe({}, "inf"), "not a finite number");
  check_usage_error(observe({"--M", "0"}), "--M");
  check_usage_error(observe({"--K", "0"}), "--K");
  check_usage_error(observe({"--R", "-1"}), "--R");
  check_usage_error(observe({"--s", "0"}), "must be a finite number > 0");
  check_usage_error(observe({"--s", "-0.1"}), "must be a finite number > 0");
  check_usage_error(observe({"--obs", "voxels"}), "--obs");
  check_usage_error(observe({"--G", "16"}), "applies to --obs raster only");
  check_usage_error(observe({"--bogus"}), "bogus");
  check_usage_error(hexnav_cli(dir, {"observe", "--map", map_file, "--agent", "0.5", "--goal", "0.875", "0.75"}),
                    "--agent");
  check_usage_error(hexnav_cli(dir, {"observe", "--agent", "0.125", "0.25", "--goal", "0.875", "0.75"}), "--map");

  const Run missing = hexnav_cli(dir, {"observe", "--map", dir.file("missing.json"), "--agent", "0.125", "0.25",
                                       "--goal", "0.875", "0.75"});
  CHECK(missing.code == 1);
  CHECK_THAT(missing.err, Contains("missing.json"));
  CHECK(missing.out.empty());

  const Run help = hexnav_cli(dir, {"observe", "--help"});
  CHECK(help.code == 0);
  CHECK_THAT(help.out, Contains("--agent"));
  CHECK_THAT(help.out, Contains("--obs"));
}

TEST_CASE("hexnav collide agrees with EmbreeCollider, touching and leaving D included", "[cli]") {
  const MapDir dir;
  const std::string& map_file = dir.map_file;
  const PreparedMap prepared = prepare_map(load_map(map_file));
  const EmbreeCollider collider(prepared);

  struct Case {
    float x0, y0, x1, y1;
    bool blocked;
    const char* what;
  };
  const Case cases[] = {
      {0.125f, 0.125f, 0.25f, 0.125f, false, "free"},
      {0.25f, 0.5f, 0.75f, 0.5f, true, "through the square"},
      {0.25f, 0.5f, 0.375f, 0.5f, true, "ending on the square's edge (touching)"},
      {0.25f, 0.375f, 0.375f, 0.375f, true, "ending on the square's corner (touching)"},
      {0.5f, 0.5f, 0.5f, 0.5f, true, "a point inside the square"},
      {0.9375f, 0.5f, 1.0625f, 0.5f, true, "leaving D"},
      {0.0f, 0.125f, 0.0f, 0.25f, false, "along the border of D (touching it is allowed)"},
      {0.25f, 0.25f, 0.25f, 0.25f, false, "a free point"},
  };
  std::string input = "[";
  for (const Case& c : cases) {
    char buf[128];
    std::snprintf(buf, sizeof buf, "%s[%.9g, %.9g, %.9g, %.9g]", input.size() > 1 ? ", " : "", c.x0, c.y0, c.x1,
                  c.y1);
    input += buf;
  }
  input += "]";
  const Run r = hexnav_cli(dir, {"collide", "--map", map_file}, input);
  INFO("stderr: " << r.err);
  REQUIRE(r.code == 0);
  const json j = json::parse(r.out);
  REQUIRE(j.is_array());
  REQUIRE(j.size() == sizeof cases / sizeof cases[0]);
  for (std::size_t i = 0; i < j.size(); ++i) {
    const Case& c = cases[i];
    INFO("segment " << i << ": " << c.what);
    REQUIRE(j[i].is_boolean());
    CHECK(j[i].get<bool>() == collider.blocked({c.x0, c.y0}, {c.x1, c.y1}));
    CHECK(j[i].get<bool>() == c.blocked);
  }

  const Run empty = hexnav_cli(dir, {"collide", "--map", map_file}, " [ ] ");
  CHECK(empty.code == 0);
  CHECK(empty.out == "[]\n");
}

TEST_CASE("hexnav collide names the segment of malformed input", "[cli]") {
  const MapDir dir;
  const std::string& map_file = dir.map_file;
  struct Case {
    const char* input;
    const char* message;
  };
  const Case cases[] = {
      {"not json", "malformed JSON"},
      {"", "malformed JSON"},
      {"{\"a\": 1}", "expected a JSON array of segments"},
      {"[[0, 0, 1, 1], [0, 0, 1]]", "segment 1: has 3 values"},
      {"[[0, 0, 1, 1], [0, 0, 1, 1, 1]]", "segment 1: has 5 values"},
      {"[[0, 0, 1, 1], [0, 0, \"a\", 1]]", "segment 1: x1 is a string"},
      {"[[0, 0, 1, 1], [0, 0, 1e39, 1]]", "segment 1: x1 = 1e39 is not a finite"},
      {"[[0, 0, 1, 1], [0, 0, 1e400, 1]]", "segment 1: number 1e400 overflows"},
      {"[[0, 0, 1, 1], [0, [0], 1, 1]]", "segment 1: y0 is an array"},
      {"[[0, 0, 1, 1], 5]", "segment 1: is a number"},
      {"[[0, 0, 1, 1], [0, 0, 1, 1]", "segment 2: malformed JSON"},
      {"[[0, 0, 1, 1]] [", "malformed JSON"},
      {"[[0, 0, 1, NaN]]", "segment 0: malformed JSON"},
  };
  for (const Case& c : cases) {
    const Run r = hexnav_cli(dir, {"collide", "--map", map_file}, c.input);
    INFO("input: " << c.input << "; stderr: " << r.err);
    CHECK(r.code == 1);
    CHECK_THAT(r.err, Contains("stdin: ") && Contains(c.message));
    CHECK(r.out.empty());
  }
  check_usage_error(hexnav_cli(dir, {"collide"}), "--map");
  check_usage_error(hexnav_cli(dir, {"collide", "--map", map_file, "--extra"}), "--extra");
}

TEST_CASE("hexnav rollout draws one episode as PNG and prints its outcome", "[cli]") {
  const MapDir dir;
  const std::string& map_file = dir.map_file;

  const std::string straight = dir.file("straight.png");
  const Run a = hexnav_cli(dir, {"rollout", "--map", map_file, "--policy", "straight", "--size", "200", "-o", straight});
  INFO("stderr: " << a.err);
  REQUIRE(a.code == 0);
  CHECK(is_png(straight));
  CHECK_THAT(a.out, Contains("steps ") && Contains("final position ("));
  CHECK((a.out.find("outcome success") != std::string::npos || a.out.find("outcome collision") != std::string::npos ||
         a.out.find("outcome truncation") != std::string::npos));
  CHECK(a.out.find('\n') == a.out.size() - 1);  // one line

  const std::string random = dir.file("random.png");
  const Run b = hexnav_cli(dir, {"rollout", "--generator", "forest", "--seed", "3", "--budget", "simple", "--policy",
                                 "random", "--steps", "5", "--seed-env", "7", "--size", "120", "-o", random});
  INFO("stderr: " << b.err);
  REQUIRE(b.code == 0);
  CHECK(is_png(random));
  // 5 steps of a random policy end in at most 5 steps; truncation when nothing else ended them
  CHECK_THAT(b.out, Contains("forest seed 3"));

  const Run c = hexnav_cli(dir, {"rollout", "--map", map_file, "--policy", "straight", "--steps", "1", "--difficulty",
                                 "1", "-o", dir.file("one.png")});
  INFO("stderr: " << c.err);
  REQUIRE(c.code == 0);
  CHECK_THAT(c.out, Contains("steps 1,"));
}

TEST_CASE("hexnav rollout rejects bad flags without writing a picture", "[cli]") {
  const MapDir dir;
  const std::string& map_file = dir.map_file;
  const std::string out = dir.file("out.png");
  check_usage_error(hexnav_cli(dir, {"rollout", "--map", map_file, "--policy", "greedy", "-o", out}), "--policy");
  check_usage_error(hexnav_cli(dir, {"rollout", "--map", map_file, "--policy", "random", "--steps", "0", "-o", out}),
                    "--steps");
  check_usage_error(hexnav_cli(dir, {"rollout", "--map", map_file, "--generator", "forest", "--seed", "1", "--policy",
                                     "random", "-o", out}),
                    "excludes");
  check_usage_error(hexnav_cli(dir, {"rollout", "--policy", "random", "-o", out}), "give --map FILE or --generator");
  check_usage_error(hexnav_cli(dir, {"rollout", "--generator", "forest", "--policy", "random", "-o", out}), "--seed");
  check_usage_error(hexnav_cli(dir, {"rollout", "--generator", "nowhere", "--seed", "1", "--policy", "random", "-o",
                                     out}),
                    "unknown generator");
  check_usage_error(hexnav_cli(dir, {"rollout", "--map", map_file, "--policy", "random"}), "--output");
  check_usage_error(hexnav_cli(dir, {"rollout", "--map", map_file, "--policy", "random", "--frobnicate", "-o", out}),
                    "--frobnicate");
  check_usage_error(hexnav_cli(dir, {"rollout", "--map", map_file, "--policy", "random", "--seed-env", "-1", "-o", out}),
                    "--seed-env");
  const Run missing = hexnav_cli(dir, {"rollout", "--map", dir.file("missing.json"), "--policy", "random", "-o", out});
  CHECK(missing.code == 1);
  CHECK_THAT(missing.err, Contains("missing.json"));
  CHECK_FALSE(fs::exists(out));
}
