#include <cub/device/device_select.cuh>
#include <thrust/iterator/counting_iterator.h>

#include "device/launch.cuh"
#include "env_step.h"
#include "env_step_kernel.cuh"

namespace hexnav {

namespace {

// The environments that finished, in ascending order (a stable selection),
// and their count.
cudaError_t select_resets(void* temp, size_t& bytes, const int32_t* done, int32_t* list, int32_t* count, int32_t B,
                          cudaStream_t stream) {
  return cub::DeviceSelect::Flagged(temp, bytes, thrust::counting_iterator<int32_t>(0), done, list, count, B,
                                    stream);
}

// Selection, curriculum, resets: shared by the step and the full reset.
void launch_resets(const EnvArrays& s, const DevicePool& pool, const StepParams& sp, const StepDeviceState& st,
                   int32_t B, int32_t first, cudaStream_t stream) {
  size_t bytes = st.select_temp_bytes;
  HEXNAV_CUDA_CHECK(select_resets(st.select_temp, bytes, st.done, st.reset_list, st.reset_count, B, stream));
  launch_kernel("finish_step_kernel", finish_step_kernel, dim3(1), dim3(1), 0, stream, st, pool, B, first);
  launch_kernel("reset_envs_kernel", reset_envs_kernel, dim3(unsigned(st.reset_blocks)), dim3(kResetThreads), 0,
                stream, s, pool, sp, st, first);
}

}  // namespace

size_t reset_select_temp_bytes(int32_t B) {
  size_t bytes = 0;
  HEXNAV_CUDA_CHECK(select_resets(nullptr, bytes, nullptr, nullptr, nullptr, B, nullptr));
  return bytes;
}

int32_t reset_blocks_for(int32_t B, int32_t sm_count) {
  int blocks_per_sm = 0;
  HEXNAV_CUDA_CHECK(cudaOccupancyMaxActiveBlocksPerMultiprocessor(&blocks_per_sm, reset_envs_kernel, kResetThreads, 0));
  const int64_t needed = (int64_t(B) + kResetWarps - 1) / kResetWarps;
  const int64_t resident = int64_t(sm_count) * (blocks_per_sm > 0 ? blocks_per_sm : 1);
  return int32_t(needed < resident ? needed : resident);
}

void launch_env_step(const EnvArrays& s, const float* d_actions, const DevicePool& pool, const StepParams& sp,
                     const StepDeviceState& st, int32_t B, cudaStream_t stream) {
  launch_kernel("check_actions_kernel", check_actions_kernel, dim3(blocks_for(int64_t(B) * 2)),
                dim3(kThreadsPerBlock), 0, stream, d_actions, int64_t(B) * 2, st.bad_action);
  launch_kernel("step_envs_kernel", step_envs_kernel, dim3(blocks_for(B)), dim3(kThreadsPerBlock), 0, stream, s,
                reinterpret_cast<const Vec2*>(d_actions), pool, sp, st, B);
  launch_resets(s, pool, sp, st, B, /*first=*/0, stream);
}

void launch_env_reset_all(const EnvArrays& s, const DevicePool& pool, const StepParams& sp,
                          const StepDeviceState& st, int32_t B, cudaStream_t stream) {
  launch_kernel("mark_all_done_kernel", mark_all_done_kernel, dim3(blocks_for(B)), dim3(kThreadsPerBlock), 0,
                stream, st.done, B);
  launch_resets(s, pool, sp, st, B, /*first=*/1, stream);
}

}  // namespace hexnav
