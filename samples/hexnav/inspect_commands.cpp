#include "inspect_commands.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

#include "core/error.h"
#include "core/hex.h"
#include "cpu/embree_collider.h"
#include "env/batch_env.h"
#include "env/map_view.h"
#include "env/random_policy.h"
#include "env/step_logic.h"
#include "geom/process.h"
#include "maps/generators.h"
#include "maps/map_io.h"
#include "maps/prepared.h"
#include "obs/cpu_obs.h"
#include "obs/features.h"
#include "render/map_image.h"
#include "render/raster_image.h"

namespace hexnav::cli {
namespace {

// Bounds that keep a command's output and memory sane, beyond the
// settings' own ranges (env/settings.h): triangle slots per observation,
// raster sides, the cell scale.
constexpr int64_t kMaxHexSlots = int64_t(1) << 24;   // M * K_cell
constexpr int kMaxRasterSide = 1024;                 // G, P
constexpr double kMinScale = 1e-6, kMaxScale = 1e3;  // s, rho (features divide by s^2)
constexpr std::size_t kMaxStdinBytes = std::size_t(256) << 20;  // collide's input
constexpr double kPi = 3.14159265358979323846;

std::string number_text(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return buf;
}

// A float32 setting as people write it (0.15, not 0.150000006).
std::string label_number(float v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", double(v));
  return buf;
}

std::string point_text(Vec2 p) { return "(" + number_text(p.x) + ", " + number_text(p.y) + ")"; }

// ------------------------------------------------------------ validators

bool parse_double(const std::string& text, double* v) {
  if (text.empty()) return false;
  char* end = nullptr;
  *v = std::strtod(text.c_str(), &end);
  return end == text.c_str() + text.size();
}

// A finite decimal number (CLI11 alone accepts "nan" and "inf").
CLI::Validator finite_number_validator() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        double v = 0;
        if (!parse_double(text, &v) || !std::isfinite(v)) return "\"" + text + "\" is not a finite number";
        return {};
      },
      "", "finite");
}

// A length scale (s, rho): finite, > 0, within [kMinScale, kMaxScale].
CLI::Validator scale_validator() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        double v = 0;
        if (!parse_double(text, &v) || !std::isfinite(v) || !(v > 0)) {
          return "\"" + text + "\" must be a finite number > 0";
        }
        if (v < kMinScale || v > kMaxScale) {
          return text + " is outside [" + number_text(kMinScale) + ", " + number_text(kMaxScale) + "]";
        }
        return {};
      },
      "POSITIVE", "scale");
}

// The HEX settings' options (help and ranges from env/settings.h); s also
// within the command's scale bounds.
void add_hex_options(CLI::App* cmd, HexConfig* hex) {
  add_setting_option(cmd, "s", &hex->s)->check(scale_validator());
  add_setting_option(cmd, "R", &hex->R);
  add_setting_option(cmd, "M", &hex->M);
  add_setting_option(cmd, "K_cell", &hex->K_cell, "--K");
}

void check_hex_slots(const HexConfig& hex) {
  if (int64_t(hex.M) * hex.K_cell > kMaxHexSlots) {
    throw CLI::ValidationError("--M, --K", "M * K = " + std::to_string(int64_t(hex.M) * hex.K_cell) +
                                               " triangle slots is more than " + std::to_string(kMaxHexSlots));
  }
}

// ------------------------------------------------------------ JSON output

// 9 significant digits round-trip float32 (DESIGN section 4); negative zero
// is written "-0.0" so that JSON readers keep its sign ("-0" reads as the
// integer 0).
void append_value(std::string* out, float v) {
  if (!std::isfinite(v)) {
    throw Error("the observation holds a non-finite value (" + number_text(v) + "), which JSON cannot hold");
  }
  if (v == 0.0f && std::signbit(v)) {
    *out += "-0.0";
    return;
  }
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.9g", double(v));
  *out += buf;
}
void append_value(std::string* out, uint8_t v) { *out += v ? '1' : '0'; }
void append_value(std::string* out, int32_t v) { *out += std::to_string(v); }

// A row-major buffer of shape [d0][d1]...: the innermost dimension on one
// line, each outer element on its own line.
template <class T>
void append_array(std::string* out, const T* data, const int64_t* shape, int rank, int level = 1) {
  int64_t stride = 1;
  for (int i = 1; i < rank; ++i) stride *= shape[i];
  *out += '[';
  for (int64_t i = 0; i < shape[0]; ++i) {
    if (i) *out += rank > 1 ? ",\n" + std::string(std::size_t(level), ' ') : ", ";
    if (rank == 1) {
      append_value(out, data[i]);
    } else {
      append_array(out, data + i * stride, shape + 1, rank - 1, level + 1);
    }
  }
  *out += ']';
}

template <class T>
void append_field(std::string* out, const char* key, const std::vector<T>& data, std::vector<int64_t> shape,
                  bool first = false) {
  *out += first ? "{\"" : ",\n \"";
  *out += key;
  *out += "\": ";
  append_array(out, data.data(), shape.data(), int(shape.size()));
}

// ------------------------------------------------------------ kept triangles

// Which map triangles a HEX observation kept, found by matching each kept
// feature row bit for bit against the features of the triangles of its cell,
// recomputed with the shared formulas (obs/features.h): what the builder
// wrote, not a second implementation of its selection. A row that matches
// nothing (a builder bug) is counted in `unmatched`.
struct HexKept {
  std::vector<int32_t> triangle;  // [M][K] triangle index, -1 where tri_mask is 0
  std::vector<Axial> cell;        // [M] cell of each occupied row (cell_mask 1)
  int64_t unmatched = 0;          // kept rows matched to no triangle (or cells to no ring cell)
};

HexKept hex_kept_triangles(const MapView& m, Vec2 pos, Vec2 goal, const HexConfig& c, const float* E,
                           const uint8_t* tri_mask, const float* centers, const uint8_t* cell_mask) {
  const int32_t R = c.R, M = c.M, K = c.K_cell, side = 2 * R + 1;
  const float s = c.s;
  const EgoFrame frame = ego_frame_of(pos, goal);
  HexKept out;
  out.triangle.assign(std::size_t(M) * K, -1);
  out.cell.assign(std::size_t(M), Axial{});

  std::vector<std::vector<int32_t>> in_box(std::size_t(side) * side);
  for (int32_t t = 0; t < m.num_triangles; ++t) {
    const Axial h = hex_cell_of(to_ego(frame, m.centroid[t]), s);
    if (hex_distance(h) <= R) in_box[std::size_t(h.r + R) * side + (h.q + R)].push_back(t);
  }
  // the ring's cells by the bits of their centre feature, as `centers` holds it
  const auto bits_of = [](float x, float y) {
    uint32_t bx = 0, by = 0;
    std::memcpy(&bx, &x, sizeof bx);
    std::memcpy(&by, &y, sizeof by);
    return uint64_t(bx) << 32 | by;
  };
  std::unordered_map<uint64_t, Axial> cell_of_center;
  for (int32_t i = 0; i < hex_cell_count(R); ++i) {
    const Axial h = hex_cell_at(i, R);
    const Vec2 cf = hex_center_feature(h, s);
    cell_of_center.emplace(bits_of(cf.x, cf.y), h);
  }
  float f[kTriangleFeatures];
  for (int32_t row = 0; row < M; ++row) {
    if (!cell_mask[row]) continue;
    const auto it = cell_of_center.find(bits_of(centers[2 * row], centers[2 * row + 1]));
    int32_t box = -1;
    if (it != cell_of_center.end()) {
      box = (it->second.r + R) * side + (it->second.q + R);
      out.cell[std::size_t(row)] = it->second;
    }
    for (int32_t j = 0; j < K; ++j) {
      if (!tri_mask[std::size_t(row) * K + j]) continue;
      const float* e = E + (std::size_t(row) * K + j) * kTriangleFeatures;
      int32_t found = -1;
      if (box >= 0) {
        const Vec2 origin = hex_center(out.cell[std::size_t(row)], s);
        for (int32_t t : in_box[std::size_t(box)]) {
          triangle_features(frame, m.triangles[t], m.area[t], to_ego(frame, m.centroid[t]), origin, s, f);
          if (std::memcmp(f, e, sizeof f) == 0) {
            found = t;
            break;
          }
        }
      }
      if (found < 0) ++out.unmatched;
      out.triangle[std::size_t(row) * K + j] = found;
    }
  }
  return out;
}

// The same for TRIS: features relative to the agent, matched over every triangle.
std::vector<int32_t> tris_kept_triangles(const MapView& m, Vec2 pos, Vec2 goal, const TrisConfig& c,
                                         const float* T, const uint8_t* mask, int64_t* unmatched) {
  const EgoFrame frame = ego_frame_of(pos, goal);
  std::unordered_map<std::string, int32_t> by_features;
  float f[kTriangleFeatures];
  for (int32_t t = m.num_triangles - 1; t >= 0; --t) {  // the lower index wins a (degenerate) tie
    triangle_features(frame, m.triangles[t], m.area[t], to_ego(frame, m.centroid[t]), Vec2{0.0f, 0.0f}, c.s, f);
    by_features[std::string(reinterpret_cast<const char*>(f), sizeof f)] = t;
  }
  std::vector<int32_t> out(std::size_t(c.n_max), -1);
  for (int32_t j = 0; j < c.n_max; ++j) {
    if (!mask[j]) continue;
    const auto it = by_features.find(
        std::string(reinterpret_cast<const char*>(T + std::size_t(j) * kTriangleFeatures), sizeof f));
    if (it == by_features.end()) {
      ++*unmatched;
    } else {
      out[std::size_t(j)] = it->second;
    }
  }
  return out;
}

void warn_unmatched(const char* command, int64_t unmatched) {
  if (unmatched > 0) {
    std::cerr << "hexnav " << command << ": warning: " << unmatched
              << " kept observation rows match no map triangle (their index is -1)\n";
  }
}

// ------------------------------------------------------------ observe

struct ObserveOptions {
  std::string map_file;
  std::vector<float> agent, goal;  // [2] world units
  std::string obs = "hex";
  HexConfig hex;
  TrisConfig tris;
  RasterConfig raster;
  bool indices = false;
};

int run_observe(const ObserveOptions& o) {
  const Map map = load_map(o.map_file);
  const PreparedMap prepared = prepare_map(map);
  const MapView view = view_of(prepared);
  const Vec2 pos{o.agent[0], o.agent[1]}, goal{o.goal[0], o.goal[1]};
  std::string out;
  int64_t unmatched = 0;
  if (o.obs == "hex") {
    const HexConfig& c = o.hex;
    const int64_t M = c.M, K = c.K_cell;
    std::vector<float> E(static_cast<std::size_t>(M * K * kTriangleFeatures));
    std::vector<float> centers(static_cast<std::size_t>(M * 2)), nav(kNavFeatures);
    std::vector<uint8_t> tri_mask(static_cast<std::size_t>(M * K)), cell_mask(static_cast<std::size_t>(M));
    HexScratch scratch;
    build_hex_observation(view, pos, goal, c, scratch, E.data(), tri_mask.data(), centers.data(), cell_mask.data(),
                          nav.data());
    append_field(&out, "E", E, {M, K, kTriangleFeatures}, true);
    append_field(&out, "tri_mask", tri_mask, {M, K});
    append_field(&out, "centers", centers, {M, 2});
    append_field(&out, "cell_mask", cell_mask, {M});
    append_field(&out, "nav", nav, {kNavFeatures});
    if (o.indices) {
      const HexKept kept =
          hex_kept_triangles(view, pos, goal, c, E.data(), tri_mask.data(), centers.data(), cell_mask.data());
      unmatched = kept.unmatched;
      append_field(&out, "tri_index", kept.triangle, {M, K});
    }
  } else if (o.obs == "tris") {
    TrisConfig c = o.tris;
    c.s = o.hex.s;
    const int64_t N = c.n_max;
    std::vector<float> T(static_cast<std::size_t>(N * kTriangleFeatures)), nav(kNavFeatures);
    std::vector<uint8_t> mask(static_cast<std::size_t>(N));
    TrisScratch scratch;
    build_tris_observation(view, pos, goal, c, scratch, T.data(), mask.data(), nav.data());
    append_field(&out, "T", T, {N, kTriangleFeatures}, true);
    append_field(&out, "mask", mask, {N});
    append_field(&out, "nav", nav, {kNavFeatures});
    if (o.indices) {
      append_field(&out, "index", tris_kept_triangles(view, pos, goal, c, T.data(), mask.data(), &unmatched), {N});
    }
  } else {
    const RasterConfig& c = o.raster;
    const int64_t G = c.G, P = c.P;
    const RasterStatics statics = compute_raster_statics(view, c);
    std::vector<float> global(static_cast<std::size_t>(4 * G * G)), local(static_cast<std::size_t>(4 * P * P));
    std::vector<float> nav(kNavFeatures);
    build_raster_observation(view, statics, pos, goal, c, TaskConfig{}, global.data(), local.data(), nav.data());
    append_field(&out, "global", global, {4, G, G}, true);
    append_field(&out, "local", local, {4, P, P});
    append_field(&out, "nav", nav, {kNavFeatures});
  }
  out += "}\n";
  std::cout << out;
  warn_unmatched("observe", unmatched);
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

// ------------------------------------------------------------ collide

using json = nlohmann::json;

struct Segment {
  Vec2 p, q;
};

// Reads [[x0, y0, x1, y1], ...] as SAX events: every error names the segment
// it occurs in, no document tree is built, and nothing deeper than a segment
// is followed.
class SegmentReader final : public json::json_sax_t {
 public:
  explicit SegmentReader(std::string where) : m_where(std::move(where)) {}
  std::vector<Segment> segments;

  bool null() override { return other("null"); }
  bool boolean(bool) override { return other("a boolean"); }
  bool number_integer(number_integer_t v) override { return number(double(v), std::to_string(v)); }
  bool number_unsigned(number_unsigned_t v) override { return number(double(v), std::to_string(v)); }
  bool number_float(number_float_t v, const string_t& text) override { return number(v, text); }
  bool string(string_t&) override { return other("a string"); }
  bool binary(binary_t&) override { return other("binary data"); }
  bool start_object(std::size_t) override { return other("an object"); }
  bool key(string_t&) override { return true; }
  bool end_object() override { return true; }

  bool start_array(std::size_t) override {
    if (m_depth == 2) fail(segment_text() + ": " + value_name() + " is an array, not a number");
    if (m_depth == 1) m_values = 0;
    ++m_depth;
    return true;
  }
  bool end_array() override {
    if (m_depth == 2) {
      if (m_values != 4) {
        fail(segment_text() + ": has " + std::to_string(m_values) + (m_values == 1 ? " value" : " values") +
             ", expected 4 numbers [x0, y0, x1, y1]");
      }
      segments.push_back({{m_xy[0], m_xy[1]}, {m_xy[2], m_xy[3]}});
    }
    --m_depth;
    return true;
  }

  bool parse_error(std::size_t byte, const std::string& token, const nlohmann::detail::exception& e) override {
    // nlohmann's what() is "[json.exception.parse_error.101] parse error at line L, column C: DETAIL"
    std::string detail = e.what(), at = "byte " + std::to_string(byte);
    const std::size_t p = detail.find("] ");
    if (p != std::string::npos) detail = detail.substr(p + 2);
    const std::size_t line = detail.find("at line "), colon = detail.find(": ", line);
    if (line != std::string::npos && colon != std::string::npos) {
      at = detail.substr(line + 3, colon - line - 3);
      detail = detail.substr(colon + 2);
    }
    const std::string in = m_depth >= 1 ? segment_text() + ": " : std::string();
    if (e.id == 406) fail(in + "number " + token + " overflows: not a finite number");
    fail(in + "malformed JSON at " + at + ": " + detail);
  }

 private:
  [[noreturn]] void fail(const std::string& what) const { throw Error(m_where + ": " + what); }

  std::string segment_text() const { return "segment " + std::to_string(segments.size()); }
  std::string value_name() const {
    static const char* const names[] = {"x0", "y0", "x1", "y1"};
    return m_values < 4 ? names[m_values] : "value " + std::to_string(m_values);
  }

  bool other(const char* what) {
    if (m_depth == 0) fail(std::string("expected a JSON array of segments [[x0, y0, x1, y1], ...], got ") + what);
    if (m_depth == 1) fail(segment_text() + ": is " + what + ", expected an array [x0, y0, x1, y1]");
    fail(segment_text() + ": " + value_name() + " is " + what + ", not a number");
  }

  bool number(double v, const std::string& text) {
    if (m_depth < 2) other("a number");
    const float f = float(v);
    if (!std::isfinite(f)) fail(segment_text() + ": " + value_name() + " = " + text + " is not a finite float32 number");
    if (m_values < 4) m_xy[m_values] = f;
    ++m_values;
    return true;
  }

  std::string m_where;
  int m_depth = 0;   // 0 outside, 1 in the list, 2 in a segment
  int m_values = 0;  // values read in the current segment
  float m_xy[4] = {0, 0, 0, 0};
};

std::string read_stdin() {
  std::string text;
  char buf[1 << 16];
  while (std::cin.read(buf, sizeof buf) || std::cin.gcount() > 0) {
    text.append(buf, std::size_t(std::cin.gcount()));
    if (text.size() > kMaxStdinBytes) {
      throw Error("stdin: more than " + std::to_string(kMaxStdinBytes) + " bytes of segments");
    }
  }
  if (std::cin.bad()) throw Error("stdin: read error");
  return text;
}

int run_collide(const std::string& file) {
  const Map map = load_map(file);
  const std::string text = read_stdin();
  SegmentReader reader("stdin");
  json::sax_parse(text, &reader);
  const PreparedMap prepared = prepare_map(map);
  const EmbreeCollider collider(prepared, file);
  const std::vector<Segment>& seg = reader.segments;
  std::vector<Vec2> p(seg.size()), q(seg.size());
  for (std::size_t i = 0; i < seg.size(); ++i) {
    p[i] = seg[i].p;
    q[i] = seg[i].q;
  }
  std::vector<uint8_t> blocked(seg.size());
  collider.blocked_batch(p.data(), q.data(), blocked.data(), int64_t(seg.size()));
  std::string out = "[";
  for (std::size_t i = 0; i < blocked.size(); ++i) {
    if (i) out += ", ";
    out += blocked[i] ? "true" : "false";
  }
  out += "]\n";
  std::cout << out;
  return kExitOk;
}

// ------------------------------------------------------------ rollout

struct RolloutOptions {
  std::string map_file;
  std::string generator;
  uint64_t seed = 0;
  std::string budget = "complex";
  std::string policy;
  int steps = 256;
  uint64_t seed_env = 0;
  float difficulty = -1.0f;  // < 0: the curriculum draws it
  HexConfig hex;
  int size = 800;
  std::string output;
};

// One episode and the first HEX observation of it.
struct Episode {
  Vec2 start, goal;
  std::vector<Vec2> path;  // positions, start first, the final position last
  int steps = 0;
  std::string outcome;     // success, collision or truncation
  Vec2 rejected;           // collision: the proposal that was blocked
  std::vector<uint8_t> cell_mask;  // [M] of the first observation
  HexKept kept;                    // of the first observation
};

template <class T>
const T* buffer_data(BatchEnv& env, const std::string& name) {
  return static_cast<const T*>(env.buffer(name).data);
}

Episode run_episode(const RolloutOptions& o, const std::shared_ptr<const Map>& map) {
  EnvConfig c;
  c.num_envs = 1;
  c.num_threads = 1;
  c.backend = Backend::cpu;
  c.seed = o.seed_env;
  c.obs = ObsKind::hex;
  c.hex = o.hex;
  c.task.t_max = o.steps;
  c.reset.fixed_difficulty = o.difficulty;
  c.maps = {map};
  const std::unique_ptr<BatchEnv> env = make_batch_env(c);

  Episode ep;
  ep.start = buffer_data<Vec2>(*env, "state/position")[0];
  ep.goal = buffer_data<Vec2>(*env, "state/goal")[0];
  ep.path.push_back(ep.start);
  {
    const PreparedMap prepared = prepare_map(*map);
    const uint8_t* cell_mask = buffer_data<uint8_t>(*env, "obs/cell_mask");
    ep.cell_mask.assign(cell_mask, cell_mask + o.hex.M);
    ep.kept = hex_kept_triangles(view_of(prepared), ep.start, ep.goal, o.hex, buffer_data<float>(*env, "obs/E"),
                                 buffer_data<uint8_t>(*env, "obs/tri_mask"), buffer_data<float>(*env, "obs/centers"),
                                 cell_mask);
  }
  for (int t = 0; t < o.steps; ++t) {
    const Vec2 a = o.policy == "random" ? random_action(o.seed_env, 0, uint32_t(t)) : straight_action();
    const Vec2 x = ep.path.back();
    const float action[2] = {a.x, a.y};
    env->step(action);
    ep.steps = t + 1;
    const bool terminated = buffer_data<uint8_t>(*env, "terminated")[0] != 0;
    const bool truncated = buffer_data<uint8_t>(*env, "truncated")[0] != 0;
    if (terminated || truncated) {
      ep.path.push_back(buffer_data<Vec2>(*env, "final/position")[0]);
      if (terminated && buffer_data<float>(*env, "reward")[0] > 0.0f) {
        ep.outcome = "success";
      } else if (terminated) {
        ep.outcome = "collision";
        // the blocked proposal, as step_one forms it (for the picture only)
        const EgoFrame f = ego_frame_of(x, ep.goal);
        const Vec2 aw = rotate_from_ego(f, Vec2{clampf(a.x, -1.0f, 1.0f), clampf(a.y, -1.0f, 1.0f)});
        ep.rejected = Vec2{x.x + c.task.alpha * aw.x, x.y + c.task.alpha * aw.y};
      } else {
        ep.outcome = "truncation";
      }
      return ep;
    }
    ep.path.push_back(buffer_data<Vec2>(*env, "state/position")[0]);
  }
  ep.outcome = "truncation";  // not reached: t_max = steps truncates the last step
  return ep;
}

Image upscale(const Image& image, int factor) {
  Image out(image.width() * factor, image.height() * factor);
  for (int y = 0; y < out.height(); ++y) {
    for (int x = 0; x < out.width(); ++x) out.set(x, y, image.at(x / factor, y / factor));
  }
  return out;
}

const Rgb kInk{20, 24, 32};
const Rgb kPath{28, 98, 214};
const Rgb kStart{34, 150, 64};
const Rgb kGoal{206, 38, 38};
const Rgb kKept{242, 158, 52};
const Rgb kKeptEdge{168, 92, 18};
const Rgb kCell{150, 128, 196};
const Rgb kOccupiedCell{104, 52, 168};

// The map (render_map_image) with the episode over it: the hex cells and
// kept triangles of the first observation, the path, start, goal (with its
// epsilon circle) and, after a collision, the blocked move; a caption below.
Image rollout_image(const Map& map, const Episode& ep, const RolloutOptions& o, const std::string& title) {
  const int k = 3;  // supersampling of the overlay, as render_map_image's default
  MapImageStyle style;
  style.size_px = o.size;
  style.supersample = k;
  // The map is drawn at its final size and blown up k times, so downsampling
  // gives its own pixels back; the overlay is drawn at k times the size and
  // antialiased by that downsampling.
  Image canvas = upscale(render_map_image(map, style), k);
  // render_map_image's world-to-pixel map at k times the size
  const double margin = std::max(4.0, std::round(o.size * 0.02)) * k;
  const double scale = o.size * k - 2 * margin;
  auto px = [&](Vec2d p) { return Vec2d{margin + p.x * scale, margin + (1.0 - p.y) * scale}; };
  auto pf = [&](Vec2 p) { return px(to_double(p)); };
  const double unit = std::max(1.0, o.size / 800.0) * k;  // one final pixel at 800 px

  const EgoFrame frame = ego_frame_of(ep.start, ep.goal);
  auto world_of_ego = [&](Vec2d e) {
    return Vec2d{frame.origin.x + frame.cos_theta * e.x - frame.sin_theta * e.y,
                 frame.origin.y + frame.sin_theta * e.x + frame.cos_theta * e.y};
  };

  // kept triangles of the first observation
  for (int32_t t : ep.kept.triangle) {
    if (t < 0) continue;
    const Triangle& tri = map.geometry.obstacle_triangles[std::size_t(t)];
    fill_triangle(canvas, pf(tri.a), pf(tri.b), pf(tri.c), kKept);
  }
  for (int32_t t : ep.kept.triangle) {
    if (t < 0) continue;
    const Triangle& tri = map.geometry.obstacle_triangles[std::size_t(t)];
    draw_line(canvas, pf(tri.a), pf(tri.b), kKeptEdge, 0.8 * unit);
    draw_line(canvas, pf(tri.b), pf(tri.c), kKeptEdge, 0.8 * unit);
    draw_line(canvas, pf(tri.c), pf(tri.a), kKeptEdge, 0.8 * unit);
  }
  // hex cells of the ring (pointy-top, circumradius s), occupied kept cells stronger
  const double s = o.hex.s, half_w = 0.5 * std::sqrt(3.0) * s;
  const Vec2d corner[6] = {{0, s}, {half_w, 0.5 * s}, {half_w, -0.5 * s}, {0, -s}, {-half_w, -0.5 * s}, {-half_w, 0.5 * s}};
  auto draw_cell = [&](Axial h, Rgb color, double width) {
    const Vec2 c = hex_center(h, o.hex.s);
    for (int i = 0; i < 6; ++i) {
      const Vec2d a = world_of_ego({c.x + corner[i].x, c.y + corner[i].y});
      const Vec2d b = world_of_ego({c.x + corner[(i + 1) % 6].x, c.y + corner[(i + 1) % 6].y});
      draw_line(canvas, px(a), px(b), color, width);
    }
  };
  for (int32_t i = 0; i < hex_cell_count(o.hex.R); ++i) draw_cell(hex_cell_at(i, o.hex.R), kCell, 0.8 * unit);
  for (std::size_t row = 0; row < ep.cell_mask.size(); ++row) {
    if (ep.cell_mask[row]) draw_cell(ep.kept.cell[row], kOccupiedCell, 1.6 * unit);
  }
  // the path
  for (std::size_t i = 1; i < ep.path.size(); ++i) draw_line(canvas, pf(ep.path[i - 1]), pf(ep.path[i]), kPath, 2.0 * unit);
  auto disc = [&](Vec2d centre, double radius, Rgb color) {
    const int n = 32;
    for (int i = 0; i < n; ++i) {
      const double a0 = 2 * kPi * i / n, a1 = 2 * kPi * (i + 1) / n;
      fill_triangle(canvas, centre, {centre.x + radius * std::cos(a0), centre.y + radius * std::sin(a0)},
                    {centre.x + radius * std::cos(a1), centre.y + radius * std::sin(a1)}, color);
    }
  };
  auto circle = [&](Vec2d centre, double radius, Rgb color, double width) {
    const int n = 64;
    for (int i = 0; i < n; ++i) {
      const double a0 = 2 * kPi * i / n, a1 = 2 * kPi * (i + 1) / n;
      draw_line(canvas, {centre.x + radius * std::cos(a0), centre.y + radius * std::sin(a0)},
                {centre.x + radius * std::cos(a1), centre.y + radius * std::sin(a1)}, color, width);
    }
  };
  circle(pf(ep.goal), TaskConfig{}.epsilon * scale, kGoal, 1.2 * unit);
  disc(pf(ep.goal), 4.5 * unit, kGoal);
  disc(pf(ep.start), 4.5 * unit, kStart);
  if (ep.outcome == "collision") {
    const Vec2d at = pf(ep.path.back()), to = pf(ep.rejected);
    draw_line(canvas, at, to, kGoal, 1.5 * unit);
    const double r = 4.0 * unit;
    draw_line(canvas, {to.x - r, to.y - r}, {to.x + r, to.y + r}, kGoal, 1.5 * unit);
    draw_line(canvas, {to.x - r, to.y + r}, {to.x + r, to.y - r}, kGoal, 1.5 * unit);
  }
  const Image picture = downsample(canvas, k);

  // caption: what ran, then a legend in the colours used
  const int text_scale = o.size >= 600 ? 2 : 1;
  const int line_h = text_height("Ag", text_scale) + 6;
  Image out(picture.width(), picture.height() + 2 * line_h + 8, {255, 255, 255});
  blit(out, picture, 0, 0);
  const int x0 = std::max(4, int(std::round(o.size * 0.02)));
  draw_text(out, x0, picture.height() + 2, title, kInk, text_scale);
  int x = x0;
  const struct {
    std::string text;
    Rgb color;
  } legend[] = {{"start", kStart},
                {"goal", kGoal},
                {"path", kPath},
                {"kept HEX triangles", kKeptEdge},
                {"HEX cells (R " + std::to_string(o.hex.R) + ", s " + label_number(o.hex.s) + ")", kOccupiedCell}};
  for (const auto& item : legend) {
    draw_text(out, x, picture.height() + 2 + line_h, item.text, item.color, text_scale);
    x += text_width(item.text, text_scale) + 4 * text_scale * 3;
  }
  return out;
}

int run_rollout(const RolloutOptions& o) {
  if (!o.map_file.empty()) check_output_not_input(o.output, {o.map_file});
  std::shared_ptr<const Map> map;
  std::string what;
  if (!o.map_file.empty()) {
    map = std::make_shared<const Map>(load_map(o.map_file));
    what = o.map_file;
  } else {
    map = std::make_shared<const Map>(generate_map(o.generator, o.seed, parse_budget(o.budget)));
    what = o.generator + " seed " + std::to_string(o.seed) + " (" + o.budget + ")";
  }
  const Episode ep = run_episode(o, map);
  warn_unmatched("rollout", ep.kept.unmatched);
  const std::string result = std::to_string(ep.steps) + (ep.steps == 1 ? " step, " : " steps, ") + ep.outcome;
  const Image image = rollout_image(*map, ep, o, "policy " + o.policy + ", seed-env " + std::to_string(o.seed_env) +
                                                     ": " + result);
  write_png(image, o.output);
  std::cout << o.output << ": " << what << ", policy " << o.policy << ": steps " << ep.steps << ", outcome "
            << ep.outcome << ", final position " << point_text(ep.path.back()) << " (start " << point_text(ep.start)
            << ", goal " << point_text(ep.goal) << ")\n";
  return kExitOk;
}

}  // namespace

void add_inspect_commands(CLI::App& app, Action* action) {
  {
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
  {
    auto file = std::make_shared<std::string>();
    CLI::App* cmd = app.add_subcommand(
        "collide",
        "Read segments [[x0,y0,x1,y1], ...] as JSON on stdin; print which are blocked (leave D or meet an obstacle)");
    cmd->add_option("--map", *file, "Map file (hexnav-map/1 or GeoJSON)")->required();
    cmd->callback([file, action] { *action = [file] { return run_collide(*file); }; });
  }
  {
    auto o = std::make_shared<RolloutOptions>();
    CLI::App* cmd = app.add_subcommand(
        "rollout",
        "Run one episode with a scripted policy (CPU, one environment) and draw it over the map as PNG");
    CLI::Option* file = cmd->add_option("--map", o->map_file, "Map file (hexnav-map/1 or GeoJSON)");
    CLI::Option* gen = cmd->add_option("--generator,-g", o->generator, "Use a generated map of this family")
                           ->check(generator_validator(false));
    // no -s here: --s is the HEX cell size
    CLI::Option* seed = cmd->add_option("--seed", o->seed, "Seed of the generated map")->check(seed_validator());
    CLI::Option* budget = cmd->add_option("--budget,-b", o->budget, "Budget of the generated map")
                              ->check(budget_validator())
                              ->capture_default_str();
    cmd->add_option("--policy", o->policy, "Scripted policy: uniform random actions, or straight toward the goal")
        ->required()
        ->check(CLI::IsMember({"random", "straight"}));
    add_setting_option(cmd, "t_max", &o->steps, "--steps")->check(CLI::Range(1, 1000000));
    add_setting_option(cmd, "seed", &o->seed_env, "--seed-env");
    add_setting_option(cmd, "fixed_difficulty", &o->difficulty, "--difficulty")
        ->check(CLI::Validator(
            [](std::string& text) -> std::string {
              double v = 0;
              if (!parse_double(text, &v) || !std::isfinite(v)) return "\"" + text + "\" is not a finite number";
              if (!(v >= 0.0 && v <= 1.0)) return "\"" + text + "\" is outside [0, 1]";
              return "";
            },
            "FLOAT in [0, 1]"));
    add_hex_options(cmd, &o->hex);
    cmd->add_option("--size", o->size, "Side of the map picture in pixels")
        ->check(CLI::Range(16, 4096))
        ->capture_default_str();
    cmd->add_option("--output,-o", o->output, "Output PNG (written atomically)")->required();
    file->excludes(gen);
    file->excludes(seed);
    file->excludes(budget);
    gen->needs(seed);
    seed->needs(gen);
    budget->needs(gen);
    cmd->callback([o, action] {
      if (o->map_file.empty() && o->generator.empty()) {
        throw CLI::ValidationError("rollout", "give --map FILE or --generator G --seed N");
      }
      check_hex_slots(o->hex);
      *action = [o] { return run_rollout(*o); };
    });
  }
}

}  // namespace hexnav::cli
