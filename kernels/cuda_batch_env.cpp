// The CUDA backend of BatchEnv: state, outputs and observations in device
// buffers allocated once; a step is a fixed sequence of asynchronous kernel
// launches on the env's stream (no host synchronisation, so it can be
// captured in a CUDA graph), except in the unbounded regime's refresh, every
// refresh_steps steps, which reads back which maps were used.
#include <cuda_runtime_api.h>

#include <climits>
#include <cstdlib>
#include <cstring>
#include <string>

#include "core/error.h"
#include "core/parallel.h"
#include "cuda_backend.h"
#include "cuda_check.h"
#include "env/map_pool.h"
#include "env_step.h"
#include "map_bank.h"
#include "obs/cpu_obs.h"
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
      : m_config(config), m_threads(resolve_threads(config.num_threads)), m_pool(config) {
    HEXNAV_CUDA_CHECK(cudaGetDevice(&m_device));
    HEXNAV_CUDA_CHECK(cudaStreamCreateWithFlags(&m_stream, cudaStreamNonBlocking));
    HEXNAV_CUDA_CHECK(cudaStreamCreateWithFlags(&m_copy_stream, cudaStreamNonBlocking));
    // mapped, so the step kernel writes it without a copy in the step's chain
    HEXNAV_CUDA_CHECK(cudaHostAlloc(reinterpret_cast<void**>(&m_h_bad_action), sizeof(int32_t), cudaHostAllocMapped));
    *m_h_bad_action = INT32_MAX;
    HEXNAV_CUDA_CHECK(cudaHostGetDevicePointer(reinterpret_cast<void**>(&m_st.host_bad_action), m_h_bad_action, 0));

    const int64_t B = config.num_envs;
    auto field = [&](const char* name, DType t, std::vector<int64_t> shape) {
      BufferView v = make_buffer_view(name, t, std::move(shape), nullptr, DeviceKind::cuda, m_device);
      m_storage.emplace_back(size_t(v.bytes()));
      v.data = m_storage.back().ptr;
      m_views.push_back(v);
      return v.data;
    };
    m_s.position = static_cast<Vec2*>(field("state/position", DType::float32, {B, 2}));
    m_s.goal = static_cast<Vec2*>(field("state/goal", DType::float32, {B, 2}));
    m_s.map_slot = static_cast<int32_t*>(field("state/map_slot", DType::int32, {B}));
    m_s.map_id = static_cast<int32_t*>(field("state/map_id", DType::int32, {B}));
    m_s.step_count = static_cast<int32_t*>(field("state/step_count", DType::int32, {B}));
    m_s.episode = static_cast<uint32_t*>(field("state/episode", DType::uint32, {B}));
    m_s.difficulty = static_cast<float*>(field("state/difficulty", DType::float32, {B}));
    m_s.reward = static_cast<float*>(field("reward", DType::float32, {B}));
    m_s.terminated = static_cast<uint8_t*>(field("terminated", DType::uint8, {B}));
    m_s.truncated = static_cast<uint8_t*>(field("truncated", DType::uint8, {B}));
    m_s.final_position = static_cast<Vec2*>(field("final/position", DType::float32, {B, 2}));
    m_s.final_goal = static_cast<Vec2*>(field("final/goal", DType::float32, {B, 2}));
    m_s.final_map_id = static_cast<int32_t*>(field("final/map_id", DType::int32, {B}));
    for (BufferView v : observation_layout(config)) field(v.name.c_str(), v.dtype, v.shape);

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
    m_scratch.emplace_back(sizeof(Curriculum));
    m_st.curriculum = m_scratch.back().as<Curriculum>();
    m_scratch.emplace_back(6 * sizeof(int64_t));
    m_st.totals = m_scratch.back().as<int64_t>();
    int sm_count = 0;
    HEXNAV_CUDA_CHECK(cudaDeviceGetAttribute(&sm_count, cudaDevAttrMultiProcessorCount, m_device));
    m_st.reset_blocks = reset_blocks_for(int32_t(B), sm_count);
    m_st.reset_group_warps = reset_group_warps_from_environment();
    m_scratch.emplace_back(size_t(m_pool.size()));
    m_st.slot_used = m_scratch.back().as<uint8_t>();
    m_scratch.emplace_back(size_t(m_pool.size()) * 4);
    m_d_unused = m_scratch.back().as<int32_t>();

    if (config.obs == ObsKind::hex) m_cell_order = std::make_unique<HexCellOrder>(config.hex.R);
    if (config.obs == ObsKind::raster) m_raster.resize(size_t(m_pool.size()));
    std::vector<int32_t> all(size_t(m_pool.size()));
    for (int32_t s = 0; s < m_pool.size(); ++s) all[size_t(s)] = s;
    upload_bank(all);
    reset(config.seed);
  }

  ~CudaBatchEnv() override {
    HEXNAV_CUDA_CHECK_NOTHROW(cudaStreamSynchronize(m_stream));
    HEXNAV_CUDA_CHECK_NOTHROW(cudaStreamSynchronize(m_copy_stream));
    HEXNAV_CUDA_CHECK_NOTHROW(cudaFreeHost(m_h_bad_action));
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
    m_seed = seed;
    m_step_calls = 0;
    m_pool.mark_all_unused();
    upload_unused();
    const Curriculum fresh_curriculum;
    HEXNAV_CUDA_CHECK(cudaMemcpyAsync(m_st.curriculum, &fresh_curriculum, sizeof(Curriculum),
                                      cudaMemcpyHostToDevice, m_stream));
    const int32_t small[8] = {INT32_MAX, 0, 0, 0, 0, 0, 0, 0};
    HEXNAV_CUDA_CHECK(cudaMemcpyAsync(m_st.bad_action, small, sizeof(small), cudaMemcpyHostToDevice, m_stream));
    HEXNAV_CUDA_CHECK(cudaMemsetAsync(m_st.totals, 0, 6 * sizeof(int64_t), m_stream));
    HEXNAV_CUDA_CHECK(cudaMemsetAsync(m_st.slot_used, 0, size_t(m_pool.size()), m_stream));
    HEXNAV_CUDA_CHECK(cudaMemsetAsync(m_s.reward, 0, size_t(m_config.num_envs) * 4, m_stream));
    HEXNAV_CUDA_CHECK(cudaMemsetAsync(m_s.terminated, 0, size_t(m_config.num_envs), m_stream));
    HEXNAV_CUDA_CHECK(cudaMemsetAsync(m_s.truncated, 0, size_t(m_config.num_envs), m_stream));
    launch_env_reset_all(m_s, device_pool(), step_params_of(m_config, m_seed), m_st, m_config.num_envs, m_stream);
    if (m_config.obs != ObsKind::none && m_config.observe_on_step) observe();
    HEXNAV_CUDA_CHECK(cudaStreamSynchronize(m_stream));  // pinned sources above go out of scope
    *m_h_bad_action = INT32_MAX;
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
    launch_env_step(m_s, d_actions, device_pool(), step_params_of(m_config, m_seed), m_st, m_config.num_envs,
                    m_stream);  // the step kernel copies bad_action to m_h_bad_action
    ++m_step_calls;
    if (m_pool.streaming() && m_step_calls % m_config.refresh_steps == 0) refresh();
    if (m_config.obs != ObsKind::none && m_config.observe_on_step) observe();
  }

  void observe() override {
    ObserveInputs in;
    in.position = m_s.position;
    in.goal = m_s.goal;
    in.map_slot = m_s.map_slot;
    in.maps = bank().d_views();
    in.B = m_config.num_envs;
    in.max_triangles = bank().max_triangles();
    switch (m_config.obs) {
      case ObsKind::none:
        return;
      case ObsKind::hex:
        launch_hex_observation(in, m_config.hex, m_cell_order->d_order(),
                               HexOutputs{obs_f32("obs/E"), obs_u8("obs/tri_mask"), obs_f32("obs/centers"),
                                          obs_u8("obs/cell_mask"), obs_f32("obs/nav")},
                               m_stream);
        return;
      case ObsKind::tris:
        launch_tris_observation(in, m_config.tris, TrisOutputs{obs_f32("obs/T"), obs_u8("obs/mask"), obs_f32("obs/nav")},
                                m_stream);
        return;
      case ObsKind::raster:
        launch_raster_observation(in, bank().d_raster(), m_config.raster, m_config.task,
                                  RasterOutputs{obs_f32("obs/global"), obs_f32("obs/local"), obs_f32("obs/nav")},
                                  m_stream);
        return;
    }
  }

  void synchronize() override { throw_pending_error(/*wait=*/true); }

  std::vector<BufferView> buffers() override { return m_views; }

  Curriculum curriculum() const override {
    Curriculum c;
    HEXNAV_CUDA_CHECK(cudaMemcpyAsync(&c, m_st.curriculum, sizeof(c), cudaMemcpyDeviceToHost, m_stream));
    HEXNAV_CUDA_CHECK(cudaStreamSynchronize(m_stream));
    return c;
  }

  EnvStats stats() const override {
    int64_t totals[6];
    HEXNAV_CUDA_CHECK(cudaMemcpyAsync(totals, m_st.totals, sizeof(totals), cudaMemcpyDeviceToHost, m_stream));
    HEXNAV_CUDA_CHECK(cudaStreamSynchronize(m_stream));
    EnvStats s;
    s.steps = totals[0];
    s.resets = totals[1];
    s.collisions = totals[2];
    s.successes = totals[3];
    s.truncations = totals[4];
    s.fresh_resets = totals[5];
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

  // A refused step (non-finite action) is reported here; the device flag is
  // cleared so stepping can go on.
  // Without `wait`, the flag is read as the last finished step left it (each
  // step's kernel writes it; a refused step's flag stays set on the device,
  // so a step not yet seen is reported by a later call): no event, no query,
  // nothing between the step's kernels in the stream.
  void throw_pending_error(bool wait) {
    if (wait) HEXNAV_CUDA_CHECK(cudaStreamSynchronize(m_stream));
    const int32_t bad = *static_cast<volatile const int32_t*>(m_h_bad_action);
    if (bad == INT32_MAX) return;
    synchronize_stream();
    const int32_t clear = INT32_MAX;
    HEXNAV_CUDA_CHECK(cudaMemcpy(m_st.bad_action, &clear, sizeof(clear), cudaMemcpyHostToDevice));
    *m_h_bad_action = INT32_MAX;
    throw Error("step: actions[" + std::to_string(bad / 2) + "][" + std::to_string(bad % 2) +
                "] was not finite: that step and any queued after it were refused and changed no state");
  }

  // Packs every slot into the back bank on the copy stream, then makes it the
  // front once the stepping stream has waited for the upload.
  void upload_bank(const std::vector<int32_t>& changed_slots) {
    if (m_config.obs == ObsKind::raster) {
      parallel_for(int64_t(changed_slots.size()), m_threads, [&](int64_t i) {
        const int32_t slot = changed_slots[size_t(i)];
        m_raster[size_t(slot)] = compute_raster_statics(view_of(m_pool.map(slot)), m_config.raster);
      });
    }
    std::vector<const PreparedMap*> maps(size_t(m_pool.size()));
    std::vector<int32_t> ids(size_t(m_pool.size()));
    std::vector<const RasterStatics*> raster;
    for (int32_t s = 0; s < m_pool.size(); ++s) {
      maps[size_t(s)] = &m_pool.map(s);
      ids[size_t(s)] = m_pool.map_id(s);
      if (m_config.obs == ObsKind::raster) raster.push_back(&m_raster[size_t(s)]);
    }
    const int back = m_banks[m_front] ? 1 - m_front : m_front;
    if (!m_banks[back]) m_banks[back] = std::make_unique<DeviceMapBank>();
    m_banks[back]->upload(maps, ids, raster, m_copy_stream);
    HEXNAV_CUDA_CHECK(cudaStreamWaitEvent(m_stream, m_banks[back]->ready_event(), 0));
    m_front = back;
    check_observation_fits(m_config, m_banks[back]->max_triangles());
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

  // Unbounded regime: replace the used maps by the next stream maps.
  void refresh() {
    synchronize_stream();
    std::vector<uint8_t> used(size_t(m_pool.size()));
    HEXNAV_CUDA_CHECK(cudaMemcpy(used.data(), m_st.slot_used, used.size(), cudaMemcpyDeviceToHost));
    m_pool.mark_used(used);
    const std::vector<int32_t> replaced = m_pool.refresh();
    if (!replaced.empty()) upload_bank(replaced);
    synchronize_stream();
    upload_unused();
    HEXNAV_CUDA_CHECK(cudaMemset(m_st.slot_used, 0, size_t(m_pool.size())));
  }

  float* obs_f32(const char* name) { return static_cast<float*>(find(name)); }
  uint8_t* obs_u8(const char* name) { return static_cast<uint8_t*>(find(name)); }
  void* find(const char* name) {
    for (const BufferView& v : m_views) {
      if (v.name == name) return v.data;
    }
    throw Error(std::string("internal: no buffer ") + name);
  }

  EnvConfig m_config;
  int32_t m_threads;
  MapPool m_pool;
  int m_device = 0;
  cudaStream_t m_stream = nullptr, m_copy_stream = nullptr;
  int32_t* m_h_bad_action = nullptr;  // pinned, mapped: written by the step kernel
  uint64_t m_seed = 0;
  int64_t m_step_calls = 0;

  std::vector<DeviceBuffer> m_storage, m_scratch;
  std::vector<BufferView> m_views;
  EnvArrays m_s;
  StepDeviceState m_st;
  int32_t* m_d_unused = nullptr;
  int32_t m_unused_count = 0;

  std::unique_ptr<DeviceMapBank> m_banks[2];
  int m_front = 0;
  std::vector<RasterStatics> m_raster;
  std::unique_ptr<HexCellOrder> m_cell_order;
};

}  // namespace

std::unique_ptr<BatchEnv> make_cuda_batch_env(const EnvConfig& config) {
  validate_config(config);
  if (cuda_device_count() == 0) {
    throw Error("device cuda was asked for, but no CUDA device answers (no GPU, or no driver); use device cpu");
  }
  return std::make_unique<CudaBatchEnv>(config);
}

}  // namespace hexnav
