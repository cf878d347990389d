// The configuration fuzz target: see env_config_target.h.
#include "env_config_target.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "core/error.h"
#include "env/batch_env.h"
#include "maps/generators.h"
#include "maps/map.h"

namespace hexnav::fuzz {
namespace {

// The input as a stream of bytes; past its end every read is 0 (defaults).
class ByteSource {
 public:
  ByteSource(const uint8_t* data, std::size_t size) : m_data(data), m_size(size) {}
  uint8_t byte() { return m_at < m_size ? m_data[m_at++] : 0; }
  uint64_t bits(int bytes) {
    uint64_t v = 0;
    for (int i = 0; i < bytes; ++i) v = (v << 8) | byte();
    return v;
  }
  bool flag() { return byte() & 1; }

  // A value for an integer setting whose cap is `cap` (0: none): mostly the
  // edges of its range and beyond.
  template <class T>
  T integer(T cap, T small_max = 64) {
    const T lo = std::numeric_limits<T>::min(), hi = std::numeric_limits<T>::max();
    switch (byte() % 12) {
      case 0: return T(0);
      case 1: return T(1);
      case 2: return T(2);
      case 3: return std::is_signed<T>::value ? T(-1) : T(3);
      case 4: return cap;
      case 5: return cap < hi ? T(cap + 1) : cap;
      case 6: return hi;
      case 7: return lo;
      case 8: return T(byte() % (uint64_t(small_max) + 1));
      case 9: return T(bits(2));
      case 10: return T(bits(4));
      default: return T(bits(8));
    }
  }
  float real() {
    switch (byte() % 14) {
      case 0: return std::numeric_limits<float>::quiet_NaN();
      case 1: return std::numeric_limits<float>::infinity();
      case 2: return -std::numeric_limits<float>::infinity();
      case 3: return 0.0f;
      case 4: return -0.0f;
      case 5: return std::numeric_limits<float>::denorm_min();
      case 6: return std::numeric_limits<float>::min();
      case 7: return std::numeric_limits<float>::max();
      case 8: return -1.0f;
      case 9: return 1.0f;
      case 10: return 1e30f;
      case 11: return float(byte()) / 255.0f;
      case 12: return float(bits(2)) / 65535.0f * 2.0f - 0.5f;
      default: {
        const uint32_t u = uint32_t(bits(4));
        float f;
        std::memcpy(&f, &u, 4);
        return f;
      }
    }
  }

 private:
  const uint8_t* m_data;
  std::size_t m_size;
  std::size_t m_at = 0;
};

std::shared_ptr<const Map> square_map() {
  static const std::shared_ptr<const Map> map = [] {
    Polygon p;
    p.outer = {{0.4, 0.4}, {0.6, 0.4}, {0.6, 0.6}, {0.4, 0.6}};
    return std::make_shared<const Map>(make_map({p}, "fuzz square"));
  }();
  return map;
}

// Each setting left as it is (an even byte) or set from the source.
EnvConfig decode(ByteSource& in) {
  EnvConfig c;
  c.budget = Budget{6, 10};  // the fuzzer sets larger ones
  c.bounded_seeds = 2;
  c.pool_size = 4;
  c.regime = Regime::bounded;
  auto maybe = [&] { return in.flag(); };
  if (maybe()) c.num_envs = in.integer<int32_t>(4096, 64);
  if (maybe()) c.seed = in.integer<uint64_t>(kMaxStreamSeed);
  if (maybe()) c.backend = in.flag() ? Backend::cuda : Backend::cpu;
  if (maybe()) c.num_threads = in.integer<int32_t>(8, 16);
  if (maybe()) c.memory_limit_bytes = in.integer<int64_t>(int64_t(1) << 30);
  if (maybe()) c.task.alpha = in.real();
  if (maybe()) c.task.epsilon = in.real();
  if (maybe()) c.task.t_max = in.integer<int32_t>(1 << 20);
  if (maybe()) c.reset.tries_per_level = in.integer<int32_t>(kMaxTriesPerLevel);
  if (maybe()) c.reset.fixed_difficulty = in.real();
  if (maybe()) c.reset.no_sight_probability = in.real();
  if (maybe()) c.obs = ObsKind(in.byte() % 5);  // 4: not a kind
  if (maybe()) c.observe_on_step = in.flag();
  if (maybe()) c.hex.s = in.real();
  if (maybe()) c.hex.R = in.integer<int32_t>(64, 8);
  if (maybe()) c.hex.M = in.integer<int32_t>(kMaxCellsKept);
  if (maybe()) c.hex.K_cell = in.integer<int32_t>(kMaxTrianglesPerCell);
  if (maybe()) c.tris.n_max = in.integer<int32_t>(kMaxTrisTriangles);
  if (maybe()) c.tris.s = in.real();
  if (maybe()) c.raster.G = in.integer<int32_t>(kMaxRasterSide);
  if (maybe()) c.raster.P = in.integer<int32_t>(kMaxRasterSide);
  if (maybe()) c.raster.rho = in.real();
  if (maybe()) c.raster.static_resolution = in.integer<int32_t>(kMaxStaticResolution);
  if (maybe()) {
    const std::vector<std::string>& names = generator_names();
    c.generators.clear();
    const int n = in.byte() % 4;
    for (int i = 0; i < n; ++i) {
      const uint8_t k = in.byte();
      c.generators.push_back(k < 2 * names.size() ? names[k % names.size()] : k % 2 ? "" : "no-such-family");
    }
  }
  if (maybe()) c.budget = Budget{in.integer<int>(64, 16), in.integer<int>(256, 32)};
  if (maybe()) c.regime = in.flag() ? Regime::unbounded : Regime::bounded;
  if (maybe()) c.bounded_seeds = in.integer<int32_t>(1 << 30, 8);
  if (maybe()) c.seed_base = in.integer<uint64_t>(uint64_t(1) << 63);
  if (maybe()) c.map_stream = MapStream(in.byte() % 3);  // 2: not a stream
  if (maybe()) c.rank = in.integer<int32_t>(256);
  if (maybe()) c.pool_size = in.integer<int32_t>(4096, 8);
  if (maybe()) c.refresh_steps = in.integer<int32_t>(64, 8);
  if (maybe()) c.generator_threads = in.integer<int32_t>(8, 16);
  if (maybe()) c.map_store_bytes = in.integer<int64_t>(int64_t(1) << 20);
  if (maybe()) c.maps.assign(in.byte() % 3, square_map());
  return c;
}

// Whether a valid configuration builds in milliseconds (see the header).
bool small_enough_to_build(const EnvConfig& c) {
  const int64_t maps = !c.maps.empty() ? int64_t(c.maps.size())
                       : c.regime == Regime::bounded ? int64_t(c.bounded_seeds) * int64_t(c.generators.size())
                                                     : int64_t(c.pool_size) * 2;
  const bool small_obs = int64_t(c.hex.M) * c.hex.K_cell <= 4096 && c.hex.R <= 8 && c.tris.n_max <= 1024 &&
                         c.raster.G <= 128 && c.raster.P <= 128 && c.raster.static_resolution <= 512;
  return c.backend == Backend::cpu && c.num_envs <= 64 && maps <= 8 && c.budget.polygons <= 16 &&
         c.budget.triangles_per_polygon <= 32 && small_obs && c.reset.tries_per_level <= 1024;
}

void exercise(const EnvConfig& c, ByteSource& in) {
  auto env = make_batch_env(c);
  const int32_t B = env->num_envs();
  auto expect_error = [](const auto& f) {
    try {
      f();
    } catch (const Error&) {
    }
  };
  std::vector<float> actions(size_t(B) * 2);
  const int steps = 1 + in.byte() % 4;
  for (int t = 0; t < steps; ++t) {
    for (float& a : actions) a = in.flag() ? in.real() : float(in.byte()) / 127.5f - 1.0f;
    expect_error([&] { env->step(actions.data()); });
  }
  if (in.flag()) expect_error([&] { env->reset(in.integer<uint64_t>(kMaxStreamSeed)); });
  env->observe();

  // a few decoded rows through observe_states and set_state
  const int64_t n = in.byte() % 4;
  std::vector<int32_t> rows(static_cast<size_t>(n)), ids(static_cast<size_t>(n));
  std::vector<float> x(size_t(n) * 2), g(size_t(n) * 2);
  const auto* map_id = static_cast<const int32_t*>(env->buffer("state/map_id").data);
  for (int64_t i = 0; i < n; ++i) {
    rows[size_t(i)] = in.flag() ? int32_t(in.byte()) % (B + 1) : in.integer<int32_t>(B);
    ids[size_t(i)] = in.flag() ? map_id[in.byte() % B] : in.integer<int32_t>(8);
    for (int k = 0; k < 2; ++k) {
      x[size_t(2 * i + k)] = in.flag() ? float(in.byte()) / 255.0f : in.real();
      g[size_t(2 * i + k)] = in.flag() ? float(in.byte()) / 255.0f : in.real();
    }
  }
  const std::vector<BufferView> out = env->state_observation_buffers(n);
  expect_error([&] { env->observe_states(ids.data(), x.data(), g.data(), n, out); });
  expect_error([&] { env->set_state(rows.data(), x.data(), g.data(), ids.data(), n); });
  expect_error([&] { env->step(actions.data()); });

  // a checkpoint round trip, bytes possibly flipped
  std::vector<uint8_t> bytes = serialize_env_state(env->save_state());
  if (in.flag() && !bytes.empty()) bytes[in.bits(4) % bytes.size()] ^= uint8_t(1 + in.byte() % 255);
  expect_error([&] { env->restore_state(parse_env_state(bytes)); });
  expect_error([&] { env->step(actions.data()); });
  (void)env->stats();
}

}  // namespace

bool run_env_config(const uint8_t* data, std::size_t size) {
  ByteSource in(data, size);
  const EnvConfig c = decode(in);
  try {
    validate_config(c);
  } catch (const Error&) {
    return false;  // refused with a message: fine
  }
  if (!small_enough_to_build(c)) return false;
  try {
    exercise(c, in);
  } catch (const Error&) {
    // e.g. no free place for a reset on a map of this configuration: a message, fine
  }
  return true;
}

}  // namespace hexnav::fuzz
