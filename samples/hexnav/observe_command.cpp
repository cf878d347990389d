#include "observe_command.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <iostream>
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

#include "core/buffers.h"
#include "core/error.h"
#include "cli_common.h"
#include "inspect_common.h"
#include "maps/map_io.h"
#include "maps/prepared.h"
#include "obs/cpu_obs.h"
#include "obs/obs_layout.h"

namespace hexnav::cli {
namespace {

struct ObserveOptions {
  std::string map_file;
  std::vector<float> agent, goal;  // [2] world units
  std::string obs = "hex";
  HexConfig hex;
  TrisConfig tris;
  RasterConfig raster;
  bool indices = false;
};

// JSON with float32 numbers: a float prints with the fewest digits that read
// back to it, negative zero as -0.0 (its sign kept), in insertion order.
using FloatJson = nlohmann::basic_json<nlohmann::ordered_map, std::vector, std::string, bool, std::int64_t,
                                       std::uint64_t, float>;

template <class T>
FloatJson json_value(T v) {
  if constexpr (std::is_floating_point_v<T>) {
    if (!std::isfinite(v)) {
      throw Error("the observation holds a non-finite value (" + number_text(v) + "), which JSON cannot hold");
    }
    return FloatJson(v);
  } else {
    return FloatJson(std::int64_t(v));
  }
}

// A row-major array of shape [shape[0]][shape[1]]... as nested JSON arrays.
template <class T>
FloatJson json_array(const T* data, const int64_t* shape, std::size_t rank) {
  FloatJson out = FloatJson::array();
  int64_t stride = 1;
  for (std::size_t i = 1; i < rank; ++i) stride *= shape[i];
  for (int64_t i = 0; i < shape[0]; ++i) {
    out.push_back(rank == 1 ? json_value(data[i]) : json_array(data + i * stride, shape + 1, rank - 1));
  }
  return out;
}

// One observation row (the buffer's leading dimension, 1, dropped).
FloatJson json_of_row(const BufferView& b) {
  const int64_t* row_shape = b.shape.data() + 1;
  const std::size_t rank = b.shape.size() - 1;
  switch (b.dtype) {
    case DType::float32: return json_array(static_cast<const float*>(b.data), row_shape, rank);
    case DType::uint8: return json_array(static_cast<const uint8_t*>(b.data), row_shape, rank);
    case DType::int32: return json_array(static_cast<const int32_t*>(b.data), row_shape, rank);
    case DType::uint32: return json_array(static_cast<const uint32_t*>(b.data), row_shape, rank);
  }
  return {};
}

int run_observe(const ObserveOptions& o) {
  const Map map = load_map(o.map_file);
  const PreparedMap prepared = prepare_map(map);
  const MapView view = view_of(prepared);
  const Vec2 pos{o.agent[0], o.agent[1]}, goal{o.goal[0], o.goal[1]};
  ObsSettings settings;
  settings.kind = o.obs == "hex" ? ObsKind::hex : o.obs == "tris" ? ObsKind::tris : ObsKind::raster;
  settings.hex = o.hex;
  settings.tris = o.tris;
  settings.tris.s = o.hex.s;  // --s is HEX's cell size and TRIS's feature scale
  settings.raster = o.raster;

  // one row of every buffer of the kind's layout
  std::vector<BufferView> buffers = observation_layout(settings, 1);
  std::vector<std::vector<uint8_t>> storage(buffers.size());
  for (std::size_t i = 0; i < buffers.size(); ++i) {
    storage[i].resize(std::size_t(buffers[i].bytes()));
    buffers[i].data = storage[i].data();
  }
  std::unique_ptr<RasterStatics> statics;
  if (settings.kind == ObsKind::raster) statics = std::make_unique<RasterStatics>(compute_raster_statics(view, o.raster));
  ObsScratch scratch;
  KeptTriangles kept;
  build_observation(settings, bind_observation_outputs(settings, buffers), 0, view, statics.get(), pos, goal, scratch,
                    o.indices ? &kept : nullptr);

  FloatJson out = FloatJson::object();
  for (const BufferView& b : buffers) out[b.name.substr(b.name.find('/') + 1)] = json_of_row(b);
  if (o.indices) {
    // the kept triangles, shaped as the mask of their rows
    const std::string mask = settings.kind == ObsKind::hex ? "tri_mask" : "mask";
    const BufferView& m = *std::find_if(buffers.begin(), buffers.end(),
                                        [&](const BufferView& b) { return b.name == "obs/" + mask; });
    out[settings.kind == ObsKind::hex ? "tri_index" : "index"] =
        json_array(kept.triangle.data(), m.shape.data() + 1, m.shape.size() - 1);
  }
  std::cout << out.dump() << "\n";
  return kExitOk;
}

// Rejects what no observation can be built for before the map is read.
void check_observe_inputs(const ObserveOptions& o, const CLI::App& cmd) {
  const auto check_point = [](const std::vector<float>& v, const char* flag) {
    if (v.size() != 2) throw CLI::ValidationError(flag, "takes two numbers, X Y");
    if (!std::isfinite(v[0]) || !std::isfinite(v[1])) {
      throw CLI::ValidationError(flag, point_text({v[0], v[1]}) + " is not finite in float32");
    }
  };
  check_point(o.agent, "--agent");
  check_point(o.goal, "--goal");
  const Vec2 pos{o.agent[0], o.agent[1]}, goal{o.goal[0], o.goal[1]};
  if (!(pos.x >= 0.0f && pos.x <= 1.0f && pos.y >= 0.0f && pos.y <= 1.0f)) {
    throw CLI::ValidationError("--agent", point_text(pos) + " lies outside D = [0,1]^2");
  }
  const float limit = float(kCoordinateLimit);
  if (!(std::fabs(goal.x) <= limit && std::fabs(goal.y) <= limit)) {
    throw CLI::ValidationError("--goal", point_text(goal) + " lies beyond the coordinate limit [-" +
                                             number_text(kCoordinateLimit) + ", " + number_text(kCoordinateLimit) +
                                             "]");
  }
  float length = 0;
  ego_frame_of(pos, goal, &length);
  if (!(length > 0.0f)) {
    throw CLI::ValidationError("--agent, --goal", "the agent " + point_text(pos) + " is at its goal " +
                                                      point_text(goal) +
                                                      " (|g - x| = 0 in float32): there is no ego frame");
  }
  const bool hex = o.obs == "hex", tris = o.obs == "tris", raster = o.obs == "raster";
  // options of one observation kind are errors with another, not silently ignored
  struct Scoped {
    const char* flag;
    bool applies;
    const char* kinds;
  };
  const Scoped scoped[] = {
      {"--s", hex || tris, "hex and tris"}, {"--R", hex, "hex"},           {"--M", hex, "hex"},
      {"--K", hex, "hex"},                 {"--n-max", tris, "tris"},     {"--G", raster, "raster"},
      {"--P", raster, "raster"},           {"--rho", raster, "raster"},   {"--indices", !raster, "hex and tris"},
  };
  for (const Scoped& f : scoped) {
    if (!f.applies && cmd.count(f.flag) > 0) {
      throw CLI::ValidationError(f.flag, std::string("applies to --obs ") + f.kinds + " only, not --obs " + o.obs);
    }
  }
  if (hex) check_hex_slots(o.hex);
}

}  // namespace

void add_observe_command(CLI::App& app, Action* action) {
  auto o = std::make_shared<ObserveOptions>();
  CLI::App* cmd = app.add_subcommand(
      "observe", "Print the observation (HEX, TRIS or RASTER) of an agent on a map as JSON");
  cmd->add_option("--map", o->map_file, "Map file (hexnav-map/1 or GeoJSON)")->required();
  cmd->add_option("--agent", o->agent, "Agent position X Y, world units, inside D = [0,1]^2")
      ->required()
      ->expected(2)
      ->check(finite_number_validator());
  cmd->add_option("--goal", o->goal, "Goal position X Y, world units, not the agent's")
      ->required()
      ->expected(2)
      ->check(finite_number_validator());
  cmd->add_option("--obs", o->obs, "Observation kind")
      ->check(CLI::IsMember({"hex", "tris", "raster"}))
      ->capture_default_str();
  add_hex_options(cmd, &o->hex);
  add_setting_option(cmd, "n_max", &o->tris.n_max);
  add_setting_option(cmd, "G", &o->raster.G)->check(CLI::Range(1, kMaxRasterSide));
  add_setting_option(cmd, "P", &o->raster.P)->check(CLI::Range(1, kMaxRasterSide));
  add_setting_option(cmd, "rho", &o->raster.rho)->check(scale_validator());
  cmd->add_flag("--indices", o->indices,
                "Also print the map triangle index of every kept slot (hex: \"tri_index\" [M][K], tris: \"index\" "
                "[N]; -1 where masked), in the order of 'hexnav maps triangulate'");
  cmd->callback([o, cmd, action] {
    check_observe_inputs(*o, *cmd);
    *action = [o] { return run_observe(*o); };
  });
}

}  // namespace hexnav::cli
