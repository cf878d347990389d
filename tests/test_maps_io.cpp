// Map files (DESIGN section 6): round trips, GeoJSON, and every way the
// loader turns a bad file away, each naming the problem and the place.
#include <signal.h>
#include <sys/resource.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "test_files.h"
#include "core/error.h"
#include "maps/generators.h"
#include "maps/map_io.h"

namespace fs = std::filesystem;
using Catch::Matchers::Contains;
using hexnav::Map;

namespace {

using hexnav::test::read_text;
using hexnav::test::write_text;
struct TempDir : hexnav::test::TempDir {
  TempDir() : hexnav::test::TempDir("hexnav_test_maps_io") {}
};

// Files left beside a target by an interrupted write.
std::vector<std::string> temp_files_in(const fs::path& dir) {
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.path().filename().string().find(".tmp.") != std::string::npos) out.push_back(e.path().string());
  }
  return out;
}

Map parse(const std::string& text) { return hexnav::parse_map(text, "test.json"); }

// A hexnav-map/1 document around the given obstacles array text.
std::string doc(const std::string& obstacles) {
  return R"({"format": "hexnav-map/1", "obstacles": )" + obstacles + "}";
}

const char* kSquare = R"([[0.2, 0.2], [0.4, 0.2], [0.4, 0.4], [0.2, 0.4]])";

void require_same_geometry(const Map& a, const Map& b) {
  const hexnav::ProcessedGeometry& ga = a.geometry;
  const hexnav::ProcessedGeometry& gb = b.geometry;
  REQUIRE(ga.obstacles.size() == gb.obstacles.size());
  for (std::size_t i = 0; i < ga.obstacles.size(); ++i) {
    REQUIRE(ga.obstacles[i].outer == gb.obstacles[i].outer);
    REQUIRE(ga.obstacles[i].holes == gb.obstacles[i].holes);
  }
  REQUIRE(ga.obstacle_triangles.size() == gb.obstacle_triangles.size());
  for (std::size_t t = 0; t < ga.obstacle_triangles.size(); ++t) {
    const hexnav::Triangle &x = ga.obstacle_triangles[t], &y = gb.obstacle_triangles[t];
    REQUIRE((x.a == y.a && x.b == y.b && x.c == y.c));
  }
  REQUIRE(ga.obstacle_of_triangle == gb.obstacle_of_triangle);
  REQUIRE(ga.free_triangles.size() == gb.free_triangles.size());
  for (std::size_t t = 0; t < ga.free_triangles.size(); ++t) {
    const hexnav::Triangle &x = ga.free_triangles[t], &y = gb.free_triangles[t];
    REQUIRE((x.a == y.a && x.b == y.b && x.c == y.c));
  }
}

}  // namespace

// --------------------------------------------------------------- round trips

TEST_CASE("a saved map loads back to identical geometry", "[maps][io]") {
  // a holed polygon, two touching squares, one clipped by D, two overlapping
  // (united), and coordinates that are not float32 in the input
  const std::string text = doc(R"([
    {"outer": [[0.1, 0.1], [0.45, 0.1], [0.45, 0.45], [0.1, 0.45]],
     "holes": [[[0.2, 0.2], [0.2, 0.3], [0.3, 0.3], [0.3, 0.2]]]},
    {"outer": [[0.6, 0.6], [0.7, 0.6], [0.7, 0.7], [0.6, 0.7]]},
    {"outer": [[0.7, 0.6], [0.8, 0.6], [0.8, 0.7], [0.7, 0.7]]},
    {"outer": [[0.9, -0.2], [1.3, 0.3], [0.85, 0.3]]},
    {"outer": [[0.1, 0.7], [0.3, 0.7], [0.3, 0.9], [0.1, 0.9]]},
    {"outer": [[0.2, 0.8], [0.4, 0.8], [0.4, 0.95], [0.2, 0.95]]},
    {"outer": [[0.123456789012, 0.55], [0.333333333333, 0.51], [0.3, 0.6]]}
  ], "meta": {"name": "round trip", "n": [1, 2.5]})");
  const Map original = parse(text);
  REQUIRE(original.meta_json == R"({"n":[1,2.5],"name":"round trip"})");

  TempDir dir;
  const std::string path = dir.file("map.json");
  hexnav::save_map(original, path);
  const Map loaded = hexnav::load_map(path);
  require_same_geometry(original, loaded);
  REQUIRE(loaded.meta_json == original.meta_json);
  // and the saved text is a fixed point
  REQUIRE(hexnav::map_to_json(loaded) == read_text(path));
  REQUIRE(temp_files_in(dir.path).empty());
}

TEST_CASE("saved generated maps of every family load back to identical geometry", "[maps][io]") {
  TempDir dir;
  for (const std::string& name : hexnav::generator_names()) {
    for (uint64_t seed : {0u, 1u}) {
      CAPTURE(name, seed);
      const Map original = hexnav::generate_map(name, seed, hexnav::parse_budget("complex"));
      const std::string path = dir.file(name + ".json");
      hexnav::save_map(original, path);
      const Map loaded = hexnav::load_map(path);
      require_same_geometry(original, loaded);
      REQUIRE(loaded.meta_json == original.meta_json);
    }
  }
}

TEST_CASE("map_to_json prints 9 significant digits", "[maps][io]") {
  const Map m = parse(doc(R"([{"outer": [[0.1, 0.1], [0.3, 0.1], [0.3, 0.2]]}])"));
  const std::string text = hexnav::map_to_json(m);
  // 0.1 and 0.3 as float32 need 9 digits to round-trip
  REQUIRE_THAT(text, Contains("0.100000001") && Contains("0.300000012"));
  REQUIRE_THAT(text, Contains("\"format\": \"hexnav-map/1\""));
}

TEST_CASE("an empty obstacle list is a valid map of open space", "[maps][io]") {
  const Map m = parse(doc("[]"));
  REQUIRE(m.geometry.obstacles.empty());
  REQUIRE_FALSE(m.geometry.free_triangles.empty());
  const Map again = parse(hexnav::map_to_json(m));
  require_same_geometry(m, again);
}

TEST_CASE("closed rings lose their repeated closing vertex", "[maps][io]") {
  const Map open = parse(doc(R"([{"outer": [[0.2, 0.2], [0.4, 0.2], [0.4, 0.4]]}])"));
  const Map closed = parse(doc(R"([{"outer": [[0.2, 0.2], [0.4, 0.2], [0.4, 0.4], [0.2, 0.2]]}])"));
  require_same_geometry(open, closed);
}

// --------------------------------------------------------------- GeoJSON

TEST_CASE("GeoJSON FeatureCollections of Polygons load like hexnav maps", "[maps][io]") {
  const Map hexnav_map = parse(doc(R"([
    {"outer": [[0.1, 0.1], [0.45, 0.1], [0.45, 0.45], [0.1, 0.45]],
     "holes": [[[0.2, 0.2], [0.2, 0.3], [0.3, 0.3], [0.3, 0.2]]]},
    {"outer": [[0.6, 0.6], [0.8, 0.6], [0.8, 0.8]]}])"));
  const Map geo = parse(R"({"type": "FeatureCollection", "features": [
    {"type": "Feature", "properties": {"name": "a"}, "geometry": {"type": "Polygon", "coordinates": [
      [[0.1, 0.1], [0.45, 0.1], [0.45, 0.45], [0.1, 0.45], [0.1, 0.1]],
      [[0.2, 0.2], [0.2, 0.3], [0.3, 0.3], [0.3, 0.2], [0.2, 0.2]]]}},
    {"type": "Feature", "properties": null, "geometry": {"type": "Polygon", "coordinates": [
      [[0.6, 0.6, 5.0], [0.8, 0.6, 5.0], [0.8, 0.8, 5.0], [0.6, 0.6, 5.0]]]}}]})");
  require_same_geometry(hexnav_map, geo);

  SECTION("a MultiPolygon, a bare Feature and a bare Polygon too") {
    const Map multi = parse(R"({"type": "MultiPolygon", "coordinates": [
      [[[0.1, 0.1], [0.45, 0.1], [0.45, 0.45], [0.1, 0.45], [0.1, 0.1]],
       [[0.2, 0.2], [0.2, 0.3], [0.3, 0.3], [0.3, 0.2], [0.2, 0.2]]],
      [[[0.6, 0.6], [0.8, 0.6], [0.8, 0.8], [0.6, 0.6]]]]})");
    require_same_geometry(hexnav_map, multi);
    const Map feature = parse(R"({"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [
      [[0.6, 0.6], [0.8, 0.6], [0.8, 0.8], [0.6, 0.6]]]}})");
    const Map polygon = parse(R"({"type": "Polygon", "coordinates": [
      [[0.6, 0.6], [0.8, 0.6], [0.8, 0.8], [0.6, 0.6]]]})");
    require_same_geometry(feature, polygon);
    REQUIRE(polygon.geometry.obstacles.size() == 1);
  }
}

TEST_CASE("GeoJSON errors name the feature", "[maps][io]") {
  auto fc = [](const std::string& features) {
    return R"({"type": "FeatureCollection", "features": [)" + features + "]}";
  };
  const std::string good =
      R"({"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [[[0.1, 0.1], [0.2, 0.1], [0.2, 0.2]]]}})";
  CHECK_THROWS_WITH(parse(fc(good + R"(, {"type": "Feature", "geometry": null})")),
                    Contains("test.json: feature 1") && Contains("geometry is null"));
  CHECK_THROWS_WITH(parse(fc(good + R"(, {"type": "Feature", "geometry": {"type": "LineString", "coordinates": []}})")),
                    Contains("feature 1") && Contains("\"LineString\" is not supported"));
  CHECK_THROWS_WITH(parse(fc(R"({"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [[[0.1, 0.1], [0.2, "x"], [0.2, 0.2]]]}})")),
                    Contains("feature 0, ring 0, vertex 1") && Contains("y must be a number, got string \"x\""));
  CHECK_THROWS_WITH(parse(fc(R"({"type": "Feature", "geometry": {"type": "Polygon", "coordinates": []}})")),
                    Contains("feature 0") && Contains("empty"));
  CHECK_THROWS_WITH(parse(fc(R"({"type": "Feature", "geometry": {"type": "Polygon"}})")),
                    Contains("feature 0") && Contains("missing \"coordinates\""));
  CHECK_THROWS_WITH(parse(fc(R"({"type": "Thing"})")), Contains("feature 0") && Contains("\"Feature\""));
  CHECK_THROWS_WITH(parse(R"({"type": "FeatureCollection"})"), Contains("missing \"features\""));
  CHECK_THROWS_WITH(parse(R"({"type": "FeatureCollection", "features": {}})"),
                    Contains("\"features\" must be an array"));
  CHECK_THROWS_WITH(parse(R"({"type": "GeometryCollection", "geometries": []})"),
                    Contains("\"GeometryCollection\" is not supported"));
  CHECK_THROWS_WITH(parse(R"({"type": 7})"), Contains("\"type\" must be a string"));
  // geometry errors found after parsing point back at the feature and polygon
  CHECK_THROWS_WITH(parse(fc(good + R"(, {"type": "Feature", "geometry": {"type": "MultiPolygon", "coordinates": [
      [[[0.5, 0.5], [0.6, 0.5], [0.6, 0.6]]],
      [[[0.7, 0.7], [0.9, 0.9], [0.9, 0.7], [0.7, 0.9]]]]}})")),
                    Contains("obstacle 2") && Contains("intersects itself") &&
                        Contains("GeoJSON feature 1, polygon 1"));
}

// --------------------------------------------------------------- rejections

TEST_CASE("malformed and truncated JSON is rejected with its byte position", "[maps][io]") {
  CHECK_THROWS_WITH(parse(R"({"format": "hexnav-map/1", "obstacles": [})"),
                    Contains("test.json: malformed JSON at byte 42 (line 1, column 42)"));
  CHECK_THROWS_WITH(parse("{\"format\": \"hexnav-map/1\",\n \"obstacles\": [[0.1, x]]}"),
                    Contains("malformed JSON") && Contains("line 2"));
  const std::string full = doc(std::string("[{\"outer\": ") + kSquare + "}]");
  CHECK_THROWS_WITH(parse(full.substr(0, full.size() / 2)),
                    Contains("test.json: truncated JSON at byte " + std::to_string(full.size() / 2 + 1)));
  CHECK_THROWS_WITH(parse(""), Contains("test.json: truncated JSON at byte 1"));
  CHECK_THROWS_WITH(parse(doc("[]") + " trailing"), Contains("malformed JSON"));
  // checked before the parser, with the byte's offset (issue 14)
  CHECK_THROWS_WITH(parse("{\"format\": \"\xff\"}"), Contains("not UTF-8 text: byte 0xff at byte 13"));
}

TEST_CASE("wrong types are rejected at every level", "[maps][io]") {
  CHECK_THROWS_WITH(parse("[1, 2]"), Contains("test.json: a map file must hold a JSON object") &&
                                         Contains("got array of 2 elements"));
  CHECK_THROWS_WITH(parse(R"({"format": 1, "obstacles": []})"),
                    Contains("test.json: \"format\" must be the string \"hexnav-map/1\", got number 1"));
  CHECK_THROWS_WITH(parse(R"({"format": "hexnav-map/1", "obstacles": {}})"),
                    Contains("test.json: \"obstacles\" must be an array of polygons, got object"));
  CHECK_THROWS_WITH(parse(doc(std::string("[{\"outer\": ") + kSquare + "}, 3]")),
                    Contains("test.json: obstacle 1: must be an object") && Contains("got number 3"));
  CHECK_THROWS_WITH(
      parse(doc(std::string("[{\"outer\": ") + kSquare + "}, {\"outer\": " + kSquare + "}, {\"outer\": \"abc\"}]")),
      Contains("test.json: obstacle 2: \"outer\" must be an array of [x, y] pairs, got string \"abc\""));
  CHECK_THROWS_WITH(parse(doc(R"([{"outer": [[0.1, 0.1], 0.2, [0.3, 0.3]]}])")),
                    Contains("test.json: obstacle 0, ring 0, vertex 1: must be an array of 2 numbers [x, y], got number 0.2"));
  CHECK_THROWS_WITH(parse(doc(R"([{"outer": [[0.1, 0.1], [0.2, 0.1, 0.5], [0.3, 0.3]]}])")),
                    Contains("obstacle 0, ring 0, vertex 1: must be an array of 2 numbers") &&
                        Contains("got array of 3 elements"));
  CHECK_THROWS_WITH(parse(doc(R"([{"outer": [[0.1, 0.1], [0.2], [0.3, 0.3]]}])")),
                    Contains("obstacle 0, ring 0, vertex 1") && Contains("got array of 1 element"));
  CHECK_THROWS_WITH(parse(doc(R"([{"outer": [["nan", 0.1], [0.2, 0.1], [0.3, 0.3]]}])")),
                    Contains("obstacle 0, ring 0, vertex 0: x must be a number, got string \"nan\""));
  CHECK_THROWS_WITH(parse(doc(R"([{"outer": [[0.1, 0.1], [0.2, true], [0.3, 0.3]]}])")),
                    Contains("obstacle 0, ring 0, vertex 1: y must be a number, got boolean"));
  CHECK_THROWS_WITH(parse(doc(R"([{"outer": [[0.1, 0.1], [0.2, null], [0.3, 0.3]]}])")),
                    Contains("obstacle 0, ring 0, vertex 1: y must be a number, got null"));
  CHECK_THROWS_WITH(parse(doc(std::string("[{\"outer\": ") + kSquare + ", \"holes\": {}}]")),
                    Contains("obstacle 0: \"holes\" must be an array of rings") && Contains("got object"));
  CHECK_THROWS_WITH(parse(doc(std::string("[{\"outer\": ") + kSquare + ", \"holes\": [5]}]")),
                    Contains("obstacle 0: hole 0 must be an array of [x, y] pairs, got number 5"));
  CHECK_THROWS_WITH(
      parse(doc(std::string("[{\"outer\": ") + kSquare + ", \"holes\": [[[0.25, 0.25], [0.3, 0.25], {}]]}]")),
      Contains("obstacle 0, ring 1, vertex 2: must be an array of 2 numbers") && Contains("got object"));
  CHECK_THROWS_WITH(parse(R"({"format": "hexnav-map/1", "obstacles": [], "meta": [1]})"),
                    Contains("test.json: \"meta\" must be an object, got array of 1 element"));
  CHECK_THROWS_WITH(parse(R"({"format": "hexnav-map/1", "obstacle": []})"),
                    Contains("test.json: unknown key \"obstacle\""));
  CHECK_THROWS_WITH(parse(doc(std::string("[{\"outer\": ") + kSquare + ", \"hole\": []}]")),
                    Contains("test.json: obstacle 0: unknown key \"hole\""));
}

TEST_CASE("missing fields and unknown formats are rejected", "[maps][io]") {
  CHECK_THROWS_WITH(parse(R"({"format": "hexnav-map/1"})"), Contains("test.json: missing \"obstacles\""));
  CHECK_THROWS_WITH(parse(doc(R"([{"holes": []}])")), Contains("test.json: obstacle 0: missing \"outer\""));
  CHECK_THROWS_WITH(parse("{}"), Contains("test.json: neither a hexnav map") && Contains("nor GeoJSON"));
  CHECK_THROWS_WITH(parse(R"({"format": "hexnav-map/2", "obstacles": []})"),
                    Contains("test.json: unknown format \"hexnav-map/2\""));
  CHECK_THROWS_WITH(parse(R"({"format": "shapefile", "obstacles": []})"), Contains("unknown format \"shapefile\""));
}

TEST_CASE("non-finite numbers and coordinates beyond the limit are rejected", "[maps][io]") {
  CHECK_THROWS_WITH(parse(doc(R"([{"outer": [[0.1, 0.1], [1e999, 0.1], [0.3, 0.3]]}])")),
                    Contains("test.json: number 1e999 at byte") && Contains("is not finite"));
  CHECK_THROWS_WITH(parse(doc(R"([{"outer": [[0.1, 0.1], [0.2, -1e999], [0.3, 0.3]]}])")),
                    Contains("number -1e999") && Contains("not finite"));
  CHECK_THROWS_WITH(parse(doc(R"([{"outer": [[0.1, 0.1], [2000, 0.1], [0.3, 0.3]]}])")),
                    Contains("test.json: obstacle 0, ring 0, vertex 1: x = 2000") &&
                        Contains("beyond the coordinate limit"));
  CHECK_THROWS_WITH(parse(doc(R"([{"outer": [[0.1, 0.1], [0.2, 0.1], [0.3, -1e300]]}])")),
                    Contains("obstacle 0, ring 0, vertex 2: y = ") && Contains("beyond the coordinate limit"));
}

TEST_CASE("degenerate and invalid polygons are rejected, naming obstacle and ring", "[maps][io]") {
  const std::string ok = std::string("{\"outer\": ") + kSquare + "}, ";
  CHECK_THROWS_WITH(parse(doc("[" + ok + R"({"outer": [[0.6, 0.6], [0.7, 0.7], [0.6, 0.6]]}])")),
                    Contains("test.json: obstacle 1, ring 0") && Contains("distinct vertices"));
  CHECK_THROWS_WITH(parse(doc("[" + ok + R"({"outer": [[0.6, 0.6]]}])")),
                    Contains("obstacle 1, ring 0") && Contains("distinct vertices"));
  CHECK_THROWS_WITH(parse(doc("[" + ok + R"({"outer": []}])")),
                    Contains("obstacle 1, ring 0") && Contains("distinct vertices"));
  CHECK_THROWS_WITH(parse(doc("[" + ok + R"({"outer": [[0.6, 0.6], [0.7, 0.7], [0.8, 0.8]]}])")),
                    Contains("test.json: obstacle 1, ring 0: zero area"));
  CHECK_THROWS_WITH(parse(doc("[" + ok + R"({"outer": [[0.6, 0.6], [0.8, 0.8], [0.8, 0.6], [0.6, 0.8]]}])")),
                    Contains("test.json: obstacle 1") && Contains("intersects itself"));
  CHECK_THROWS_WITH(
      parse(doc("[" + ok + R"({"outer": [[0.5, 0.5], [0.7, 0.5], [0.7, 0.7], [0.5, 0.7]],
                               "holes": [[[0.8, 0.8], [0.9, 0.8], [0.9, 0.9]]]}])")),
      Contains("test.json: obstacle 1") && Contains("hole lies outside its shell"));
  CHECK_THROWS_WITH(parse(doc("[" + ok + R"({"outer": [[2, 2], [3, 2], [3, 3]]}])")),
                    Contains("test.json: obstacle 1: nothing of it lies inside D"));
  CHECK_THROWS_WITH(parse(doc(R"([{"outer": [[-1, -1], [2, -1], [2, 2], [-1, 2]]}])")),
                    Contains("test.json") && Contains("no free space"));
  // a strip 0.01 wide is left, narrower than twice the sampler's clearance 0.0075
  CHECK_THROWS_WITH(parse(doc(R"([{"outer": [[0, 0], [1, 0], [1, 0.99], [0, 0.99]]}])")),
                    Contains("test.json") && Contains("clearance"));
}

TEST_CASE("oversized and hostile inputs are rejected before any heavy work", "[maps][io]") {
  SECTION("too many vertices") {
    std::string ring = "[";
    for (std::size_t i = 0; i <= hexnav::kMaxMapVertices; ++i) {
      ring += (i ? ",[" : "[") + std::to_string(0.5 + 0.4 * double(i % 1000) / 1000.0) + ",0.5]";
    }
    ring += "]";
    CHECK_THROWS_WITH(parse(doc("[{\"outer\": " + ring + "}]")),
                      Contains("test.json: obstacle 0, ring 0, vertex 200000: too many vertices"));
  }
  SECTION("a nesting depth bomb") {
    CHECK_THROWS_WITH(parse(std::string(100000, '[')),
                      Contains("test.json: JSON nested deeper than 64 levels at byte 65"));
    std::string objects;
    for (int i = 0; i < 100000; ++i) objects += "{\"a\":";
    CHECK_THROWS_WITH(parse(objects), Contains("nested deeper than 64 levels"));
    // brackets inside strings do not count
    const std::string in_string = R"({"format": "hexnav-map/1", "obstacles": [], "meta": {"s": ")" +
                                  std::string(1000, '[') + R"(\"["}})";
    CHECK_NOTHROW(parse(in_string));
  }
  SECTION("a document of millions of tiny values") {
    std::string many = R"({"format": "hexnav-map/1", "obstacles": [], "meta": {"a": [)";
    for (int i = 0; i < 4000000; ++i) many += "0,";
    many += "0]}}";
    CHECK_THROWS_WITH(parse(many), Contains("test.json: more than 4000000 JSON values"));
  }
  SECTION("a file larger than the limit") {
    TempDir dir;
    const std::string path = dir.file("huge.json");
    write_text(path, "");
    fs::resize_file(path, hexnav::kMaxMapFileBytes + 1);  // sparse
    CHECK_THROWS_WITH(hexnav::load_map(path), Contains(path) && Contains("larger than"));
    CHECK_THROWS_WITH(parse(std::string(hexnav::kMaxMapFileBytes + 1, ' ')), Contains("larger than"));
  }
}

TEST_CASE("files that cannot be read are rejected naming the path", "[maps][io]") {
  TempDir dir;
  const std::string missing = dir.file("no_such_map.json");
  CHECK_THROWS_WITH(hexnav::load_map(missing), Contains(missing) && Contains("No such file"));
  CHECK_THROWS_WITH(hexnav::load_map(dir.path.string()), Contains(dir.path.string()) && Contains("is a directory"));
  const std::string bad = dir.file("bad.json");
  write_text(bad, R"({"format": "hexnav-map/1", "obstacles": [{"outer": "x"}]})");
  CHECK_THROWS_WITH(hexnav::load_map(bad), Contains(bad + ": obstacle 0: \"outer\" must be"));
}

// --------------------------------------------------------------- saving

TEST_CASE("a failed save leaves no partial file and keeps the existing one", "[maps][io]") {
  const Map map = parse(doc(std::string("[{\"outer\": ") + kSquare + "}]"));
  TempDir dir;

  SECTION("into a directory that does not exist") {
    const std::string path = dir.file("missing_dir/map.json");
    CHECK_THROWS_WITH(hexnav::save_map(map, path), Contains(path) && Contains("No such file"));
    CHECK_FALSE(fs::exists(path));
    CHECK_FALSE(fs::exists(dir.path / "missing_dir"));
  }
  SECTION("onto a directory") {
    const fs::path target = dir.path / "occupied";
    fs::create_directories(target / "child");
    CHECK_THROWS_WITH(hexnav::save_map(map, target.string()),
                      Contains(target.string()) && Contains("is a directory, not a regular file"));
    CHECK(fs::is_directory(target / "child"));
    CHECK(temp_files_in(dir.path).empty());
  }
  SECTION("a write that fails half way (file size limit) keeps the old file") {
    const std::string path = dir.file("map.json");
    hexnav::write_file_atomically(path, "old contents\n");
    // the next write hits RLIMIT_FSIZE: write() fails with EFBIG (SIGXFSZ ignored)
    struct rlimit old_limit {};
    REQUIRE(::getrlimit(RLIMIT_FSIZE, &old_limit) == 0);
    struct sigaction ignore {}, old_action {};
    ignore.sa_handler = SIG_IGN;
    REQUIRE(::sigaction(SIGXFSZ, &ignore, &old_action) == 0);
    struct rlimit small = old_limit;
    small.rlim_cur = 64;
    REQUIRE(::setrlimit(RLIMIT_FSIZE, &small) == 0);
    bool threw = false;
    std::string message;
    try {
      hexnav::save_map(map, path);
    } catch (const hexnav::Error& e) {
      threw = true;
      message = e.what();
    }
    ::setrlimit(RLIMIT_FSIZE, &old_limit);
    ::sigaction(SIGXFSZ, &old_action, nullptr);
    CHECK(threw);
    CHECK_THAT(message, Contains(path) && Contains("cannot write"));
    CHECK(read_text(path) == "old contents\n");
    CHECK(temp_files_in(dir.path).empty());
  }
  SECTION("a successful save replaces the old file") {
    const std::string path = dir.file("map.json");
    hexnav::write_file_atomically(path, "old contents\n");
    hexnav::save_map(map, path);
    CHECK(read_text(path) == hexnav::map_to_json(map));
    CHECK(temp_files_in(dir.path).empty());
  }
}

// Inputs the fuzzer found (tests/fuzz/regressions/): each must load, save and
// reload to identical geometry. They once made the union emit a polygon whose
// hole touches its shell twice (GEOS: "Interior is disconnected"), which the
// loader's own validation then rejected on reload.
TEST_CASE("fuzzer regressions: accepted maps save and reload to identical geometry", "[maps][io]") {
  TempDir dir;
  for (const auto& entry : fs::directory_iterator(fs::path(HEXNAV_TEST_DATA) / "fuzz" / "regressions")) {
    CAPTURE(entry.path().string());
    Map original;
    try {
      original = hexnav::load_map(entry.path().string());
    } catch (const hexnav::Error&) {
      continue;  // rejected with a message: fine
    }
    const std::string path = dir.file("resaved.json");
    hexnav::save_map(original, path);
    const Map loaded = hexnav::load_map(path);
    require_same_geometry(original, loaded);
    REQUIRE(hexnav::map_to_json(loaded) == read_text(path));
  }
}
