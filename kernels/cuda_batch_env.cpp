// The CUDA backend of BatchEnv: state, outputs and observations in device
// buffers allocated once; a step is a fixed sequence of asynchronous kernel
// launches on the env's stream (no host synchronisation, so it can be
// captured in a CUDA graph), except in the unbounded regime's refresh, every
// refresh_steps steps, which reads back which maps were used.
#include <cuda_runtime_api.h>

#include <algorithm>
#include <climits>
#include <sstream>
#include <cstdlib>
#include <cstring>
#include <string>

#include "core/error.h"
#include "core/parallel.h"
#include "cuda_backend.h"
#include "cuda_check.h"
#include "env/map_pool.h"
#include "env/memory_budget.h"
#include "env_step.h"
#include "map_bank.h"
#include "obs/cpu_obs.h"
#include "observation_bank.h"
#include "observe.h"

namespace hexnav {

int cuda_device_count() {
  int n = 0;
  if (cudaGetDeviceCount(&n) != cudaSuccess) {
    cudaGetLastError();  // clear the sticky "no driver" error
    return 0;
  }
  return n;
}

namespace {

// HEXNAV_RESET_GROUP_WARPS = 1, 2 or 4 fixes the warps per reset (to measure
// the choice; the answers never depend on it); unset or empty, the reset
// kernel sizes its groups per step.
int32_t reset_group_warps_from_environment() {
  const char* v = std::getenv("HEXNAV_RESET_GROUP_WARPS");
  if (!v || !*v) return 0;
  if (std::strcmp(v, "1") == 0 || std::strcmp(v, "2") == 0 || std::strcmp(v, "4") == 0) return std::atoi(v);
  throw Error(std::string("HEXNAV_RESET_GROUP_WARPS = '") + v + "': expected 1, 2 or 4 (warps per reset), or unset");
}

// One device allocation, freed on destruction.
struct DeviceBuffer {
  void* ptr = nullptr;
  size_t bytes = 0;
  DeviceBuffer() = default;
  explicit DeviceBuffer(size_t n) : bytes(n) {
    HEXNAV_CUDA_CHECK(cudaMalloc(&ptr, n ? n : 1));
    HEXNAV_CUDA_CHECK(cudaMemset(ptr, 0, n ? n : 1));
  }
  ~DeviceBuffer() { HEXNAV_CUDA_CHECK_NOTHROW(cudaFree(ptr)); }
  DeviceBuffer(DeviceBuffer&& o) noexcept : ptr(o.ptr), bytes(o.bytes) { o.ptr = nullptr; }
  DeviceBuffer& operator=(DeviceBuffer&& o) noexcept {
    std::swap(ptr, o.ptr);
    std::swap(bytes, o.bytes);
    return *this;
  }
  template <class T>
  T* as() const {
    return static_cast<T*>(ptr);
  }
};

class CudaBatchEnv final : public BatchEnv {
 public:
  explicit CudaBatchEnv(const EnvConfig& config)
      : m_config(config),
        m_settings(obs_settings_of(config)),
        m_threads(resolve_threads(config.num_threads)),
        m_store(std::make_shared<MapStore>(config.map_store_bytes)),
        m_pool(config, m_store) {
    HEXNAV_CUDA_CHECK(cudaGetDevice(&m_device));
    HEXNAV_CUDA_CHECK(cudaStreamCreateWithFlags(&m_stream, cudaStreamNonBlocking));
    HEXNAV_CUDA_CHECK(cudaStreamCreateWithFlags(&m_copy_stream, cudaStreamNonBlocking));
    // mapped, so the step kernel writes it without a copy in the step's chain
    HEXNAV_CUDA_CHECK(cudaHostAlloc(reinterpret_cast<void**>(&m_h_bad_action), sizeof(int32_t), cudaHostAllocMapped));
    *m_h_bad_action = INT32_MAX;
    HEXNAV_CUDA_CHECK(cudaHostGetDevicePointer(reinterpret_cast<void**>(&m_st.host_bad_action), m_h_bad_action, 0));
    HEXNAV_CUDA_CHECK(
        cudaHostAlloc(reinterpret_cast<void**>(&m_h_state_error), sizeof(StateErrorRecord), cudaHostAllocMapped));
    *m_h_state_error = StateErrorRecord{};
    HEXNAV_CUDA_CHECK(cudaHostGetDevicePointer(reinterpret_cast<void**>(&m_d_state_error), m_h_state_error, 0));
    HEXNAV_CUDA_CHECK(cudaHostAlloc(reinterpret_cast<void**>(&m_h_env_state_error), sizeof(EnvStateErrorRecord),
                                    cudaHostAllocMapped));
    *m_h_env_state_error = EnvStateErrorRecord{};
    HEXNAV_CUDA_CHECK(
        cudaHostGetDevicePointer(reinterpret_cast<void**>(&m_st.host_state_error), m_h_env_state_error, 0));

    const int64_t B = config.num_envs;
    m_views = buffer_layout(config);
    for (BufferView& v : m_views) {
      m_storage.emplace_back(size_t(v.bytes()));
      v.data = m_storage.back().ptr;
      v.device = DeviceKind::cuda;
      v.device_index = m_device;
    }
    m_s = env_arrays_of(m_views);
    m_obs_outputs = bind_observation_outputs(m_settings, m_views);

    // per-step scratch
    const int32_t step_blocks = step_blocks_for(int32_t(B));
    m_scratch.emplace_back(size_t(step_blocks) * kStepThreads * 4);
    m_st.block_resets = m_scratch.back().as<int32_t>();
    m_scratch.emplace_back(size_t(step_blocks) * 4);
    m_st.block_reset_count = m_scratch.back().as<int32_t>();
    m_scratch.emplace_back(size_t(B) * 4);
    m_st.reset_list = m_scratch.back().as<int32_t>();
    m_scratch.emplace_back(64);
    int32_t* small = m_scratch.back().as<int32_t>();
    m_st.bad_action = small + 0;
    m_st.step_successes = small + 1;
    m_st.step_collisions = small + 2;
    m_st.step_truncations = small + 3;
    m_st.unused_head = small + 4;
    m_st.head_before = small + 5;
    m_st.reset_count = small + 6;
    m_st.blocks_finished = small + 7;
    m_scratch.emplace_back(sizeof(unsigned long long));
    m_st.bad_state = m_scratch.back().as<unsigned long long>();
    HEXNAV_CUDA_CHECK(cudaMemset(m_st.bad_state, 0xff, sizeof(unsigned long long)));
    m_scratch.emplace_back(sizeof(Curriculum));
    m_st.curriculum = m_scratch.back().as<Curriculum>();
    m_scratch.emplace_back(kStepTotals * sizeof(int64_t));
    m_st.totals = m_scratch.back().as<int64_t>();
    int sm_count = 0;
    HEXNAV_CUDA_CHECK(cudaDeviceGetAttribute(&sm_count, cudaDevAttrMultiProcessorCount, m_device));
    m_st.reset_blocks = reset_blocks_for(int32_t(B), sm_count);
    m_st.step_min_blocks = step_min_blocks_for(int32_t(B), sm_count);
    m_st.reset_group_warps = reset_group_warps_from_environment();
    m_scratch.emplace_back(size_t(m_pool.size()));
    m_st.slot_used = m_scratch.back().as<uint8_t>();
    m_scratch.emplace_back(size_t(m_pool.size()) * 4);
    m_d_unused = m_scratch.back().as<int32_t>();
    m_scratch.emplace_back(sizeof(unsigned long long));
    m_states.refused = m_scratch.back().as<unsigned long long>();
    HEXNAV_CUDA_CHECK(cudaMemset(m_states.refused, 0xff, sizeof(unsigned long long)));

    if (config.obs == ObsKind::hex) m_cell_order = std::make_unique<HexCellOrder>(config.hex.R);
    m_obs_bank = std::make_unique<DeviceObservationBank>(config.obs);
    upload_bank();
    start(config.seed);
  }

  ~CudaBatchEnv() override {
    HEXNAV_CUDA_CHECK_NOTHROW(cudaStreamSynchronize(m_stream));
    HEXNAV_CUDA_CHECK_NOTHROW(cudaStreamSynchronize(m_copy_stream));
    HEXNAV_CUDA_CHECK_NOTHROW(cudaFreeHost(m_h_bad_action));
    HEXNAV_CUDA_CHECK_NOTHROW(cudaFreeHost(m_h_state_error));
    HEXNAV_CUDA_CHECK_NOTHROW(cudaFreeHost(m_h_env_state_error));
    m_obs_bank.reset();
    m_state_storage.clear();
    m_storage.clear();
    m_scratch.clear();
    m_banks[0].reset();
    m_banks[1].reset();
    m_cell_order.reset();
    HEXNAV_CUDA_CHECK_NOTHROW(cudaStreamDestroy(m_stream));
    HEXNAV_CUDA_CHECK_NOTHROW(cudaStreamDestroy(m_copy_stream));
  }

  const EnvConfig& config() const override { return m_config; }

  void reset(uint64_t seed) override {
    synchronize_stream();
    if (m_pool.reset(seed)) upload_bank();  // throws, changing nothing, for a bad seed
    start(seed);
  }

  void step(const float* d_actions) override {
    cudaStreamCaptureStatus capture = cudaStreamCaptureStatusNone;
    HEXNAV_CUDA_CHECK(cudaStreamIsCapturing(m_stream, &capture));
    // while a graph is captured the flag cannot be read; replays report at synchronize()
    if (capture == cudaStreamCaptureStatusNone) throw_pending_error(/*wait=*/false);
    if (!d_actions) throw Error("step: actions is a null pointer");
    cudaPointerAttributes attributes;
    HEXNAV_CUDA_CHECK(cudaPointerGetAttributes(&attributes, d_actions));
    if (attributes.type != cudaMemoryTypeDevice && attributes.type != cudaMemoryTypeManaged) {
      throw Error("step: the CUDA backend takes actions in device memory (a CUDA tensor), got a host pointer");
    }
    if (m_refresh_due) {
      // at the start of the next step, so the last step's final states keep their maps until then
      if (capture != cudaStreamCaptureStatusNone) {
        throw Error("step: the unbounded pool refreshes at this step (every refresh_steps steps), which reads "
                    "the device: it cannot be captured in a CUDA graph; capture the steps between refreshes");
      }
      refresh();
      m_refresh_due = false;
    }
    launch_env_step(m_s, d_actions, device_pool(), step_params_of(m_config, m_seed), m_st, m_config.num_envs,
                    m_stream);  // the step kernel copies bad_action to m_h_bad_action
    ++m_step_calls;
    m_refresh_due = m_pool.streaming() && m_step_calls % m_config.refresh_steps == 0;
    // the step checked the state it read; a refused step's flag keeps the observation unwritten
    if (m_config.obs != ObsKind::none && m_config.observe_on_step) observe_current_state();
  }

  // Checks the state (a caller may have written the state buffers), then
  // observes it; a bad environment is reported at the next synchronising call.
  void observe() override {
    launch_check_env_state(m_s, bank().size(), m_st, m_config.num_envs, m_stream);
    observe_current_state();
    launch_publish_env_state_error(m_s, m_st, m_stream);
  }

  void set_state(const int32_t* env_indices, const float* positions, const float* goals, const int32_t* map_ids,
                 int64_t n) override {
    if (is_capturing()) throw Error("set_state: called during a CUDA graph capture");
    const StatePlacement p = check_set_state(m_config.num_envs, m_pool, env_indices, positions, goals, map_ids, n);
    if (p.env.empty()) return;
    // the state arrays, patched on the host and written back in stream order
    const size_t B = size_t(m_config.num_envs);
    std::vector<Vec2> position(B), goal(B);
    std::vector<int32_t> map_slot(B), map_id(B), step_count(B);
    synchronize_stream();
    HEXNAV_CUDA_CHECK(cudaMemcpy(position.data(), m_s.position, B * sizeof(Vec2), cudaMemcpyDeviceToHost));
    HEXNAV_CUDA_CHECK(cudaMemcpy(goal.data(), m_s.goal, B * sizeof(Vec2), cudaMemcpyDeviceToHost));
    HEXNAV_CUDA_CHECK(cudaMemcpy(map_slot.data(), m_s.map_slot, B * 4, cudaMemcpyDeviceToHost));
    HEXNAV_CUDA_CHECK(cudaMemcpy(map_id.data(), m_s.map_id, B * 4, cudaMemcpyDeviceToHost));
    HEXNAV_CUDA_CHECK(cudaMemcpy(step_count.data(), m_s.step_count, B * 4, cudaMemcpyDeviceToHost));
    for (size_t i = 0; i < p.env.size(); ++i) {
      const size_t e = size_t(p.env[i]);
      position[e] = p.position[i];
      goal[e] = p.goal[i];
      map_slot[e] = p.slot[i];
      map_id[e] = p.map_id[i];
      step_count[e] = 0;
    }
    HEXNAV_CUDA_CHECK(cudaMemcpyAsync(m_s.position, position.data(), B * sizeof(Vec2), cudaMemcpyHostToDevice, m_stream));
    HEXNAV_CUDA_CHECK(cudaMemcpyAsync(m_s.goal, goal.data(), B * sizeof(Vec2), cudaMemcpyHostToDevice, m_stream));
    HEXNAV_CUDA_CHECK(cudaMemcpyAsync(m_s.map_slot, map_slot.data(), B * 4, cudaMemcpyHostToDevice, m_stream));
    HEXNAV_CUDA_CHECK(cudaMemcpyAsync(m_s.map_id, map_id.data(), B * 4, cudaMemcpyHostToDevice, m_stream));
    HEXNAV_CUDA_CHECK(cudaMemcpyAsync(m_s.step_count, step_count.data(), B * 4, cudaMemcpyHostToDevice, m_stream));
    synchronize_stream();  // the host arrays go out of scope
    if (m_config.obs != ObsKind::none && m_config.observe_on_step) observe();
  }

  void synchronize() override { throw_pending_error(/*wait=*/true); }

  void observe_states(const int32_t* map_ids, const float* positions, const float* goals, int64_t n,
                      const std::vector<BufferView>& out) override {
    if (n < 0) throw Error("observe_states: n = " + std::to_string(n) + " must be >= 0");
    check_state_observation_outputs(m_config, n, out, DeviceKind::cuda);
    if (n == 0 || m_config.obs == ObsKind::none) return;
    if (n > INT32_MAX) throw Error("observe_states: n = " + std::to_string(n) + " is over 2^31 - 1 rows");
    check_device_pointer(map_ids, "map_ids");
    check_device_pointer(positions, "positions");
    check_device_pointer(goals, "goals");
    const bool capturing = is_capturing();
    if (!capturing) {
      throw_pending_error(/*wait=*/false);
      m_obs_bank->sync(*m_store, m_stream);
    }
    if (n > m_states.capacity) {
      if (capturing) {
        throw Error("observe_states: n = " + std::to_string(n) + " rows during a CUDA graph capture, but only " +
                    std::to_string(m_states.capacity) + " are reserved: call reserve_states(n) before capturing");
      }
      reserve_states(n);
    }
    const Vec2* x = reinterpret_cast<const Vec2*>(positions);
    const Vec2* g = reinterpret_cast<const Vec2*>(goals);
    const int32_t bound = state_triangle_bound();
    launch_resolve_states(m_obs_bank->d_table(), map_ids, x, g, n, bound, m_states, m_stream);
    ObserveInputs in;
    in.position = x;
    in.goal = g;
    in.map_slot = m_states.rows;
    in.maps = m_states.row_views;
    in.map_count = int32_t(n);
    in.B = int32_t(n);
    in.max_triangles = bound;
    in.refused = m_states.refused;
    launch_observation(in, m_states.row_raster, bind_observation_outputs(m_settings, out));
    launch_publish_state_error(map_ids, x, g, m_states, m_d_state_error, m_stream);
  }

  std::vector<BufferView> state_observation_buffers(int64_t n) override {
    if (n < 0) throw Error("state_observation_buffers: n = " + std::to_string(n) + " must be >= 0");
    std::vector<BufferView> out = observation_layout(m_config, n);
    if (n > m_state_outputs_rows) {
      synchronize_stream();
      m_state_storage.clear();
      for (const BufferView& v : out) m_state_storage.emplace_back(size_t(v.bytes()));
      m_state_outputs_rows = n;
    }
    for (size_t i = 0; i < out.size(); ++i) {
      out[i].data = m_state_storage[i].ptr;
      out[i].device = DeviceKind::cuda;
      out[i].device_index = m_device;
    }
    return out;
  }

  void reserve_states(int64_t n) override {
    if (n <= m_states.capacity) return;
    if (is_capturing()) throw Error("reserve_states: called during a CUDA graph capture");
    synchronize_stream();
    m_states_storage.clear();
    m_states_storage.emplace_back(size_t(n) * sizeof(MapView));
    m_states.row_views = m_states_storage.back().as<MapView>();
    m_states_storage.emplace_back(size_t(n) * sizeof(RasterStaticsView));
    m_states.row_raster = m_states_storage.back().as<RasterStaticsView>();
    std::vector<int32_t> rows(static_cast<size_t>(n));
    for (int64_t i = 0; i < n; ++i) rows[size_t(i)] = int32_t(i);
    m_states_storage.emplace_back(size_t(n) * sizeof(int32_t));
    m_states.rows = m_states_storage.back().as<int32_t>();
    HEXNAV_CUDA_CHECK(cudaMemcpy(m_states.rows, rows.data(), rows.size() * sizeof(int32_t), cudaMemcpyHostToDevice));
    m_states.capacity = n;
  }

  MapStore& map_store() override { return *m_store; }

  EnvState save_state() override {
    synchronize_stream();
    EnvState st;
    st.seed = m_seed;
    st.step_calls = m_step_calls;
    st.refresh_due = m_refresh_due;
    HEXNAV_CUDA_CHECK(cudaMemcpy(&st.curriculum, m_st.curriculum, sizeof(Curriculum), cudaMemcpyDeviceToHost));
    HEXNAV_CUDA_CHECK(cudaMemcpy(st.totals, m_st.totals, sizeof(st.totals), cudaMemcpyDeviceToHost));
    const size_t n = state_layout(m_config).size();
    for (size_t i = 0; i < n; ++i) {
      std::vector<uint8_t> bytes(size_t(m_views[i].bytes()));
      HEXNAV_CUDA_CHECK(cudaMemcpy(bytes.data(), m_views[i].data, bytes.size(), cudaMemcpyDeviceToHost));
      st.buffers.push_back(std::move(bytes));
    }
    // the device's record of used slots and the unused head since the last refresh
    std::vector<uint8_t> used(size_t(m_pool.size()));
    HEXNAV_CUDA_CHECK(cudaMemcpy(used.data(), m_st.slot_used, used.size(), cudaMemcpyDeviceToHost));
    m_pool.mark_used(used);
    int32_t head = 0;
    HEXNAV_CUDA_CHECK(cudaMemcpy(&head, m_st.unused_head, sizeof(head), cudaMemcpyDeviceToHost));
    st.pool = m_pool.state(head);
    return st;
  }

  void restore_state(const EnvState& st) override {
    check_env_state_fits(m_config, st);
    synchronize_stream();
    m_pool.restore(st.pool);
    upload_bank();
    synchronize_stream();
    for (size_t i = 0; i < st.buffers.size(); ++i) {
      HEXNAV_CUDA_CHECK(cudaMemcpy(m_views[i].data, st.buffers[i].data(), st.buffers[i].size(), cudaMemcpyHostToDevice));
    }
    m_seed = st.seed;
    m_step_calls = st.step_calls;
    m_refresh_due = st.refresh_due;
    upload_unused();
    HEXNAV_CUDA_CHECK(cudaMemcpy(m_st.unused_head, &st.pool.unused_head, sizeof(int32_t), cudaMemcpyHostToDevice));
    HEXNAV_CUDA_CHECK(cudaMemcpy(m_st.curriculum, &st.curriculum, sizeof(Curriculum), cudaMemcpyHostToDevice));
    HEXNAV_CUDA_CHECK(cudaMemcpy(m_st.totals, st.totals, sizeof(st.totals), cudaMemcpyHostToDevice));
    HEXNAV_CUDA_CHECK(cudaMemset(m_st.slot_used, 0, size_t(m_pool.size())));
    if (m_config.obs != ObsKind::none && m_config.observe_on_step) observe();
    synchronize_stream();
  }

  void pin_maps_regenerating(const int32_t* ids, int64_t n) override {
    for (int64_t i = 0; i < n; ++i) m_pool.pin_regenerating(ids[i]);
    m_obs_bank->sync(*m_store, m_stream);
  }

  std::vector<BufferView> buffers() override { return m_views; }

  Curriculum curriculum() const override {
    Curriculum c;
    HEXNAV_CUDA_CHECK(cudaMemcpyAsync(&c, m_st.curriculum, sizeof(c), cudaMemcpyDeviceToHost, m_stream));
    HEXNAV_CUDA_CHECK(cudaStreamSynchronize(m_stream));
    return c;
  }

  EnvStats stats() const override {
    int64_t totals[kStepTotals];
    HEXNAV_CUDA_CHECK(cudaMemcpyAsync(totals, m_st.totals, sizeof(totals), cudaMemcpyDeviceToHost, m_stream));
    HEXNAV_CUDA_CHECK(cudaStreamSynchronize(m_stream));
    EnvStats s = stats_from_totals(totals);
    s.maps_generated = m_pool.maps_generated();
    s.generation_seconds = m_pool.generation_seconds();
    return s;
  }

  void* native_stream() const override { return m_stream; }

 private:
  const DeviceMapBank& bank() const { return *m_banks[m_front]; }

  DevicePool device_pool() const {
    DevicePool p;
    p.maps = bank().d_views();
    p.map_ids = bank().d_map_ids();
    p.size = bank().size();
    p.unused_slots = m_d_unused;
    p.unused_count = m_unused_count;
    return p;
  }

  void synchronize_stream() { HEXNAV_CUDA_CHECK(cudaStreamSynchronize(m_stream)); }

  bool is_capturing() const {
    cudaStreamCaptureStatus capture = cudaStreamCaptureStatusNone;
    HEXNAV_CUDA_CHECK(cudaStreamIsCapturing(m_stream, &capture));
    return capture != cudaStreamCaptureStatusNone;
  }

  void check_device_pointer(const void* p, const char* what) const {
    if (!p) throw Error(std::string("observe_states: ") + what + " is a null pointer");
    cudaPointerAttributes attributes;
    HEXNAV_CUDA_CHECK(cudaPointerGetAttributes(&attributes, p));
    if (attributes.type != cudaMemoryTypeDevice && attributes.type != cudaMemoryTypeManaged) {
      throw Error(std::string("observe_states: the CUDA backend takes ") + what +
                  " in device memory (a CUDA tensor), got a host pointer");
    }
  }

  // The triangles per map the state observations' shared memory is sized
  // for: the bank's largest, at least 2048, so a graph captured early keeps
  // working while larger maps arrive (a larger one is refused by row).
  int32_t state_triangle_bound() {
    if (m_state_triangle_bound < m_obs_bank->max_triangles()) {
      m_state_triangle_bound = std::max(m_obs_bank->max_triangles(), 2048);
      check_observation_fits(m_config, m_state_triangle_bound);
    }
    return m_state_triangle_bound;
  }

  // The environment's own observation of its current state; written nothing
  // while st.bad_state is set (a refused step or observe).
  void observe_current_state() {
    ObserveInputs in;
    in.position = m_s.position;
    in.goal = m_s.goal;
    in.map_slot = m_s.map_slot;
    in.maps = bank().d_views();
    in.map_count = bank().size();
    in.B = m_config.num_envs;
    in.max_triangles = bank().max_triangles();
    in.refused = m_st.bad_state;
    launch_observation(in, bank().d_raster(), m_obs_outputs);
  }

  // The observation kernels of the configuration's kind into `out`.
  void launch_observation(const ObserveInputs& in, const RasterStaticsView* raster, const ObservationOutputs& out) {
    visit_observation(m_settings, out,
                      Overloaded{[&](const HexOutputs& o, const HexConfig& c) {
                                   launch_hex_observation(in, c, m_cell_order->d_order(), o, m_stream);
                                 },
                                 [&](const TrisOutputs& o, const TrisConfig& c) {
                                   launch_tris_observation(in, c, o, m_stream);
                                 },
                                 [&](const RasterOutputs& o, const RasterConfig& c) {
                                   launch_raster_observation(in, raster, c, m_settings.task, o, m_stream);
                                 }});
  }

  // Every environment starts its first episode of `seed` (the pool's maps
  // are current on the device).
  void start(uint64_t seed) {
    m_seed = seed;
    m_step_calls = 0;
    m_refresh_due = false;
    upload_unused();
    const Curriculum fresh_curriculum;
    HEXNAV_CUDA_CHECK(cudaMemcpyAsync(m_st.curriculum, &fresh_curriculum, sizeof(Curriculum),
                                      cudaMemcpyHostToDevice, m_stream));
    const int32_t small[8] = {INT32_MAX, 0, 0, 0, 0, 0, 0, 0};
    HEXNAV_CUDA_CHECK(cudaMemcpyAsync(m_st.bad_action, small, sizeof(small), cudaMemcpyHostToDevice, m_stream));
    HEXNAV_CUDA_CHECK(cudaMemsetAsync(m_st.totals, 0, kStepTotals * sizeof(int64_t), m_stream));
    HEXNAV_CUDA_CHECK(cudaMemsetAsync(m_st.bad_state, 0xff, sizeof(unsigned long long), m_stream));  // all reset
    HEXNAV_CUDA_CHECK(cudaMemsetAsync(m_st.slot_used, 0, size_t(m_pool.size()), m_stream));
    HEXNAV_CUDA_CHECK(cudaMemsetAsync(m_s.outcome, 0, size_t(m_config.num_envs), m_stream));
    HEXNAV_CUDA_CHECK(cudaMemsetAsync(m_s.reward, 0, size_t(m_config.num_envs) * 4, m_stream));
    HEXNAV_CUDA_CHECK(cudaMemsetAsync(m_s.terminated, 0, size_t(m_config.num_envs), m_stream));
    HEXNAV_CUDA_CHECK(cudaMemsetAsync(m_s.truncated, 0, size_t(m_config.num_envs), m_stream));
    launch_env_reset_all(m_s, device_pool(), step_params_of(m_config, m_seed), m_st, m_config.num_envs, m_stream);
    if (m_config.obs != ObsKind::none && m_config.observe_on_step) observe();
    HEXNAV_CUDA_CHECK(cudaStreamSynchronize(m_stream));  // pinned sources above go out of scope
    *m_h_bad_action = INT32_MAX;
    *m_h_env_state_error = EnvStateErrorRecord{};
  }

  // A refused step (non-finite action) or observe_states (a bad row) is
  // reported here; the device flag is cleared so stepping can go on.
  // Without `wait`, the flags are read as the last finished kernels left them
  // (each step's kernel writes the action flag, each observe_states the row
  // record; a refused call's flag stays set on the device, so one not yet
  // seen is reported by a later call): no event, no query, nothing between
  // the step's kernels in the stream.
  void throw_pending_error(bool wait) {
    if (wait) HEXNAV_CUDA_CHECK(cudaStreamSynchronize(m_stream));
    const int32_t bad = *static_cast<volatile const int32_t*>(m_h_bad_action);
    const unsigned long long refused = static_cast<volatile StateErrorRecord*>(m_h_state_error)->code_row;
    const unsigned long long bad_state = static_cast<volatile EnvStateErrorRecord*>(m_h_env_state_error)->code_env;
    if (bad == INT32_MAX && refused == ~0ull && bad_state == ~0ull) return;
    synchronize_stream();
    if (bad != INT32_MAX) {
      const int32_t clear = INT32_MAX;
      HEXNAV_CUDA_CHECK(cudaMemcpy(m_st.bad_action, &clear, sizeof(clear), cudaMemcpyHostToDevice));
      *m_h_bad_action = INT32_MAX;
      throw Error("step: actions[" + std::to_string(bad / 2) + "][" + std::to_string(bad % 2) +
                  "] was not finite: that step and any queued after it were refused and changed no state");
    }
    if (m_h_env_state_error->code_env != ~0ull) {
      const EnvStateErrorRecord r = *m_h_env_state_error;
      HEXNAV_CUDA_CHECK(cudaMemset(m_st.bad_state, 0xff, sizeof(unsigned long long)));
      *m_h_env_state_error = EnvStateErrorRecord{};
      throw Error(describe_env_state_error(r, m_pool.size()));
    }
    const StateErrorRecord r = *m_h_state_error;
    HEXNAV_CUDA_CHECK(cudaMemset(m_states.refused, 0xff, sizeof(unsigned long long)));
    *m_h_state_error = StateErrorRecord{};
    throw Error(describe_state_error(r));
  }

  // The CPU backend's words (check_env_state) for a state the device refused.
  static std::string describe_env_state_error(const EnvStateErrorRecord& r, int32_t pool_size) {
    std::ostringstream msg;
    msg << (r.from_observe ? "observe" : "step") << ": environment " << (r.code_env >> 8) << ": ";
    switch (EnvStateError(r.code_env & 0xff)) {
      case EnvStateError::map_slot_out_of_range:
        msg << "state/map_slot = " << r.map_slot << " is not a pool slot (must be in [0, " << pool_size << "))";
        break;
      case EnvStateError::position_not_finite:
        msg << "state/position = (" << r.position[0] << ", " << r.position[1] << ") is not finite";
        break;
      case EnvStateError::goal_not_finite:
        msg << "state/goal = (" << r.goal[0] << ", " << r.goal[1] << ") is not finite";
        break;
    }
    msg << ": that call and any queued after it were refused and changed no state (observations unwritten); the "
           "state buffers are the environment's own: change state with set_state";
    return msg.str();
  }

  static std::string describe_state_error(const StateErrorRecord& r) {
    const std::string row = std::to_string(r.code_row >> 8);
    auto pair = [](const float* v) {
      std::ostringstream s;
      s << "(" << v[0] << ", " << v[1] << ")";
      return s.str();
    };
    std::string what;
    switch (ObserveStateError(r.code_row & 0xff)) {
      case ObserveStateError::unknown_map:
        what = "map_ids[" + row + "] = " + std::to_string(r.map_id) +
               " is not in the map store (unknown, or freed after its last pin)";
        break;
      case ObserveStateError::position_not_finite:
        what = "positions[" + row + "] = " + pair(r.position) + " is not finite";
        break;
      case ObserveStateError::goal_not_finite:
        what = "goals[" + row + "] = " + pair(r.goal) + " is not finite";
        break;
      case ObserveStateError::at_goal:
        what = "row " + row + ": the agent is at its goal " + pair(r.goal) + ", which has no ego frame";
        break;
      case ObserveStateError::too_many_triangles:
        what = "row " + row + ": map " + std::to_string(r.map_id) +
               " has more triangles than the bound the call was launched (or captured) with";
        break;
    }
    return "observe_states: " + what + ": that call and any queued after it were refused and wrote nothing";
  }

  // Packs every slot into the back bank on the copy stream, then makes it the
  // front once the stepping stream has waited for the upload; brings the
  // observation bank up to the store.
  void upload_bank() {
    std::vector<const PreparedMap*> maps(size_t(m_pool.size()));
    std::vector<int32_t> ids(size_t(m_pool.size()));
    std::vector<const RasterStatics*> raster;
    for (int32_t s = 0; s < m_pool.size(); ++s) {
      maps[size_t(s)] = &m_pool.map(s);
      ids[size_t(s)] = m_pool.map_id(s);
      if (m_config.obs == ObsKind::raster) raster.push_back(m_pool.raster(s));
    }
    const int back = m_banks[m_front] ? 1 - m_front : m_front;
    if (!m_banks[back]) m_banks[back] = std::make_unique<DeviceMapBank>();
    m_banks[back]->upload(maps, ids, raster, m_copy_stream);
    HEXNAV_CUDA_CHECK(cudaStreamWaitEvent(m_stream, m_banks[back]->ready_event(), 0));
    m_front = back;
    check_observation_fits(m_config, m_banks[back]->max_triangles());
    m_obs_bank->sync(*m_store, m_stream);
  }

  void upload_unused() {
    const std::vector<int32_t>& unused = m_pool.unused_slots();
    m_unused_count = int32_t(unused.size());
    if (!unused.empty()) {
      HEXNAV_CUDA_CHECK(cudaMemcpy(m_d_unused, unused.data(), unused.size() * 4, cudaMemcpyHostToDevice));
    }
    const int32_t zero = 0;
    HEXNAV_CUDA_CHECK(cudaMemcpy(m_st.unused_head, &zero, sizeof(zero), cudaMemcpyHostToDevice));
  }

  // Unbounded regime: replace the used maps no running episode is on by the
  // next stream maps.
  void refresh() {
    synchronize_stream();
    std::vector<uint8_t> used(size_t(m_pool.size()));
    HEXNAV_CUDA_CHECK(cudaMemcpy(used.data(), m_st.slot_used, used.size(), cudaMemcpyDeviceToHost));
    m_pool.mark_used(used);
    std::vector<int32_t> map_slot(size_t(m_config.num_envs));
    HEXNAV_CUDA_CHECK(cudaMemcpy(map_slot.data(), m_s.map_slot, map_slot.size() * 4, cudaMemcpyDeviceToHost));
    const std::vector<int32_t> replaced =
        m_pool.refresh(slots_in_use(map_slot.data(), m_config.num_envs, m_pool.size()));
    if (!replaced.empty()) upload_bank();
    synchronize_stream();
    upload_unused();
    HEXNAV_CUDA_CHECK(cudaMemset(m_st.slot_used, 0, size_t(m_pool.size())));
  }

  EnvConfig m_config;
  ObsSettings m_settings;  // obs_settings_of(m_config)
  int32_t m_threads;
  std::shared_ptr<MapStore> m_store;
  MapPool m_pool;
  int m_device = 0;
  cudaStream_t m_stream = nullptr, m_copy_stream = nullptr;
  int32_t* m_h_bad_action = nullptr;  // pinned, mapped: written by the step kernel
  StateErrorRecord* m_h_state_error = nullptr;  // pinned, mapped: written after each observe_states
  StateErrorRecord* m_d_state_error = nullptr;  // its device address
  EnvStateErrorRecord* m_h_env_state_error = nullptr;  // pinned, mapped: written by each step and observe()
  uint64_t m_seed = 0;
  int64_t m_step_calls = 0;
  bool m_refresh_due = false;  // the pool refreshes at the start of the next step

  std::vector<DeviceBuffer> m_storage, m_scratch;
  std::vector<BufferView> m_views;   // buffer_layout, on the device
  ObservationOutputs m_obs_outputs;  // the observation's part of m_views
  EnvArrays m_s;
  StepDeviceState m_st;
  int32_t* m_d_unused = nullptr;
  int32_t m_unused_count = 0;

  std::unique_ptr<DeviceMapBank> m_banks[2];
  int m_front = 0;
  std::unique_ptr<HexCellOrder> m_cell_order;

  // observe_states
  std::unique_ptr<DeviceObservationBank> m_obs_bank;
  StateObservationScratch m_states;
  std::vector<DeviceBuffer> m_states_storage;
  std::vector<DeviceBuffer> m_state_storage;  // state_observation_buffers
  int64_t m_state_outputs_rows = 0;
  int32_t m_state_triangle_bound = 0;
};

}  // namespace

std::unique_ptr<BatchEnv> make_cuda_batch_env(const EnvConfig& config) {
  validate_config(config);
  if (cuda_device_count() == 0) {
    throw Error("device cuda was asked for, but no CUDA device answers (no GPU, or no driver); use device cpu");
  }
  // the device part of the memory estimate, before the backend allocates anything
  int device = 0;
  size_t free_bytes = 0, total_bytes = 0;
  HEXNAV_CUDA_CHECK(cudaGetDevice(&device));
  HEXNAV_CUDA_CHECK(cudaMemGetInfo(&free_bytes, &total_bytes));
  const bool given = config.memory_limit_bytes > 0;
  check_memory_estimate(estimate_memory(config).device_bytes,
                        given ? config.memory_limit_bytes : int64_t(total_bytes / 2), estimate_memory(config), config,
                        "device " + std::to_string(device),
                        given ? "as given" : "the default: half the device's memory");
  return std::make_unique<CudaBatchEnv>(config);
}

}  // namespace hexnav
