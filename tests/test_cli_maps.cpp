// `hexnav maps ...` (samples/hexnav/maps_command.cpp), run as the built
// program: its output agrees with the library calls it stands for, runtime
// errors exit 1 and usage errors exit 2, both with a message on stderr.
#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "test_files.h"
#include "maps/generators.h"
#include "maps/map_io.h"

namespace fs = std::filesystem;
using Catch::Matchers::Contains;
using json = nlohmann::json;

namespace {

using hexnav::test::read_text;
using hexnav::test::write_text;
struct TempDir : hexnav::test::TempDir {
  TempDir() : hexnav::test::TempDir("hexnav_test_cli_maps") {}
};

using hexnav::test::Run;

Run hexnav_maps(const TempDir& dir, const std::vector<std::string>& args) {
  return hexnav::test::run_program(HEXNAV_CLI, dir, args);
}

using hexnav::test::is_png;

void check_usage_error(const Run& r, const std::string& message) {
  INFO("stderr: " << r.err);
  CHECK(r.code == 2);
  CHECK_THAT(r.err, Contains(message) && Contains("--help"));
  CHECK(r.out.empty());
}

void check_runtime_error(const Run& r, const std::string& message) {
  INFO("stderr: " << r.err);
  CHECK(r.code == 1);
  CHECK_THAT(r.err, Contains(message));
  CHECK(r.out.empty());
}

std::vector<float> flat(const std::vector<hexnav::Triangle>& triangles) {
  std::vector<float> out;
  for (const hexnav::Triangle& t : triangles) out.insert(out.end(), {t.a.x, t.a.y, t.b.x, t.b.y, t.c.x, t.c.y});
  return out;
}

std::vector<float> flat(const json& rows) {
  std::vector<float> out;
  for (const json& row : rows) {
    REQUIRE(row.size() == 6);
    for (const json& v : row) out.push_back(v.get<float>());
  }
  return out;
}

}  // namespace

TEST_CASE("hexnav maps generate writes the map that generate_map makes, and validate accepts it", "[cli][maps]") {
  TempDir dir;
  const std::string path = dir.file("forest.json");
  const Run gen = hexnav_maps(dir, {"maps", "generate", "--generator", "forest", "--seed", "7", "-o", path});
  INFO("stderr: " << gen.err);
  REQUIRE(gen.code == 0);
  const hexnav::Map expected = hexnav::generate_map("forest", 7, hexnav::parse_budget("complex"));
  CHECK(read_text(path) == hexnav::map_to_json(expected));

  const Run val = hexnav_maps(dir, {"maps", "validate", path});
  REQUIRE(val.code == 0);
  const std::string summary = std::to_string(expected.geometry.obstacles.size()) + " polygons";
  CHECK_THAT(val.out, Contains(path + ": valid: ") && Contains(summary) &&
                          Contains(std::to_string(expected.geometry.obstacle_triangles.size()) + " obstacle triangles") &&
                          Contains(std::to_string(expected.geometry.free_triangles.size()) + " free triangles") &&
                          Contains("free-space component"));
  CHECK(std::count(val.out.begin(), val.out.end(), '\n') == 1);
  CHECK(val.err.empty());
}

TEST_CASE("hexnav maps validate explains a bad map on stderr and exits 1", "[cli][maps]") {
  TempDir dir;
  const std::string bad = dir.file("bowtie.json");
  write_text(bad, R"({"format": "hexnav-map/1", "obstacles": [{"outer": [[0.6, 0.6], [0.8, 0.8], [0.8, 0.6], [0.6, 0.8]]}]})");
  check_runtime_error(hexnav_maps(dir, {"maps", "validate", bad}), bad + ": obstacle 0");
  check_runtime_error(hexnav_maps(dir, {"maps", "validate", dir.file("missing.json")}), "No such file");
  check_runtime_error(hexnav_maps(dir, {"maps", "validate", dir.path.string()}), "is a directory");
}

TEST_CASE("hexnav maps triangulate prints the stored triangulation exactly", "[cli][maps]") {
  TempDir dir;
  const std::string path = dir.file("city.json");
  const hexnav::Map map = hexnav::generate_map("city", 2, hexnav::parse_budget("complex"));
  hexnav::save_map(map, path);
  const hexnav::Map loaded = hexnav::load_map(path);
  const Run r = hexnav_maps(dir, {"maps", "triangulate", path});
  INFO("stderr: " << r.err);
  REQUIRE(r.code == 0);
  const json j = json::parse(r.out);
  REQUIRE(j.size() == 2);
  // 9 significant digits: each float32 reads back bit for bit
  CHECK(flat(j.at("obstacle_triangles")) == flat(loaded.geometry.obstacle_triangles));
  CHECK(flat(j.at("free_triangles")) == flat(loaded.geometry.free_triangles));
}

TEST_CASE("hexnav maps render draws a file, a generated map and the contact sheet", "[cli][maps]") {
  TempDir dir;
  const std::string map = dir.file("maze.json");
  REQUIRE(hexnav_maps(dir, {"maps", "generate", "-g", "maze", "-s", "1", "-b", "simple", "-o", map}).code == 0);
  const std::string a = dir.file("a.png"), b = dir.file("b.png"), sheet = dir.file("sheet.png");
  CHECK(hexnav_maps(dir, {"maps", "render", map, "-o", a, "--size", "200"}).code == 0);
  CHECK(is_png(a));
  CHECK(hexnav_maps(dir, {"maps", "render", "--generator", "dungeon", "--seed", "3", "-o", b, "--free-edges"}).code == 0);
  CHECK(is_png(b));
  const Run r = hexnav_maps(dir, {"maps", "render", "--sheet", "--size", "120", "--budget", "simple", "-o", sheet});
  INFO("stderr: " << r.err);
  CHECK(r.code == 0);
  CHECK(is_png(sheet));
  check_usage_error(hexnav_maps(dir, {"maps", "render", "-o", a}), "give a map FILE, --generator G or --sheet");
  check_usage_error(hexnav_maps(dir, {"maps", "render", map, "--sheet", "-o", a}), "excludes");
  check_runtime_error(hexnav_maps(dir, {"maps", "render", map, "-o", dir.file("no/such/dir.png")}), "no/such/dir.png");
}

TEST_CASE("hexnav maps stats prints the table beside the paper's and JSON on request", "[cli][maps]") {
  TempDir dir;
  const Run table = hexnav_maps(dir, {"maps", "stats", "--generator", "maze", "--count", "2"});
  INFO("stderr: " << table.err);
  REQUIRE(table.code == 0);
  CHECK_THAT(table.out, Contains("maze") && Contains("hexnav") && Contains("paper") && Contains("235.3"));
  const Run js = hexnav_maps(dir, {"maps", "stats", "-g", "maze", "-n", "2", "--json", "-b", "simple"});
  REQUIRE(js.code == 0);
  const json j = json::parse(js.out);
  CHECK(j.at("generator") == "maze");
  CHECK(j.at("count") == 2);
  CHECK(j.contains("cell_density"));
}

TEST_CASE("hexnav maps turns bad command lines away with exit code 2 and a usage hint", "[cli][maps]") {
  TempDir dir;
  const std::string out = dir.file("x.json");
  check_usage_error(hexnav_maps(dir, {"maps"}), "A subcommand is required");
  check_usage_error(hexnav_maps(dir, {"maps", "generate", "-g", "forest", "-s", "1"}), "--output");
  check_usage_error(hexnav_maps(dir, {"maps", "generate", "-g", "nope", "-s", "1", "-o", out}),
                    "unknown generator \"nope\"");
  check_usage_error(hexnav_maps(dir, {"maps", "generate", "-g", "forest", "-s", "-1", "-o", out}), "seed \"-1\"");
  check_usage_error(hexnav_maps(dir, {"maps", "generate", "-g", "forest", "-s", "1", "-b", "3y", "-o", out}),
                    "budget \"3y\"");
  check_usage_error(hexnav_maps(dir, {"maps", "validate", "--frobnicate", out}), "--frobnicate");
  check_usage_error(hexnav_maps(dir, {"maps", "stats", "-g", "forest", "-n", "0"}), "--count");
  CHECK_FALSE(fs::exists(out));

  const Run help = hexnav_maps(dir, {"maps", "render", "--help"});
  CHECK(help.code == 0);
  CHECK_THAT(help.out, Contains("Usage") && Contains("--sheet"));
  check_runtime_error(hexnav_maps(dir, {"maps", "generate", "-g", "forest", "-s", "1", "-o", dir.file("no/x.json")}),
                      "no/x.json");
}
