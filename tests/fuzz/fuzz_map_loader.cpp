// libFuzzer target for the map loader (tests/fuzz/run.sh builds and runs it).
// Any input may be rejected with hexnav::Error; anything else escaping, a
// sanitizer report, or a broken invariant of an accepted map is a bug:
//   - the map saves (map_to_json) and reloads to identical geometry, whose
//     saved text is the same again,
//   - prepare_map accepts it (the sampler's fallback pair exists).
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "core/error.h"
#include "maps/map_io.h"
#include "maps/prepared.h"

namespace {

bool same(const hexnav::Triangle& x, const hexnav::Triangle& y) {
  return x.a == y.a && x.b == y.b && x.c == y.c;
}

bool same_geometry(const hexnav::ProcessedGeometry& a, const hexnav::ProcessedGeometry& b) {
  if (a.obstacles.size() != b.obstacles.size()) return false;
  for (std::size_t i = 0; i < a.obstacles.size(); ++i) {
    if (a.obstacles[i].outer != b.obstacles[i].outer || a.obstacles[i].holes != b.obstacles[i].holes) {
      return false;
    }
  }
  if (a.obstacle_triangles.size() != b.obstacle_triangles.size() ||
      a.free_triangles.size() != b.free_triangles.size() || a.obstacle_of_triangle != b.obstacle_of_triangle) {
    return false;
  }
  for (std::size_t t = 0; t < a.obstacle_triangles.size(); ++t) {
    if (!same(a.obstacle_triangles[t], b.obstacle_triangles[t])) return false;
  }
  for (std::size_t t = 0; t < a.free_triangles.size(); ++t) {
    if (!same(a.free_triangles[t], b.free_triangles[t])) return false;
  }
  return true;
}

[[noreturn]] void invariant_broken(const char* what, const std::string& detail) {
  std::fprintf(stderr, "fuzz_map_loader: %s\n%s\n", what, detail.c_str());
  std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  hexnav::Map map;
  try {
    map = hexnav::parse_map(text, "fuzz.json");
  } catch (const hexnav::Error&) {
    return 0;  // rejected, with a message: fine
  }
  const std::string saved = hexnav::map_to_json(map);
  try {
    const hexnav::Map again = hexnav::parse_map(saved, "fuzz-saved.json");
    if (!same_geometry(map.geometry, again.geometry)) {
      invariant_broken("a saved map reloads to different geometry; saved text:", saved);
    }
    if (hexnav::map_to_json(again) != saved) {
      invariant_broken("a reloaded map saves to different text; first text:", saved);
    }
  } catch (const hexnav::Error& e) {
    invariant_broken("a saved map does not reload:", e.what());
  }
  try {
    (void)hexnav::prepare_map(map);
  } catch (const hexnav::Error& e) {
    invariant_broken("an accepted map fails prepare_map:", e.what());
  }
  return 0;
}
