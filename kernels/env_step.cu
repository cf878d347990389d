#include <cub/device/device_scan.cuh>

#include "device/launch.cuh"
#include "env_step.h"
#include "env_step_kernel.cuh"

namespace hexnav {

size_t step_scan_temp_bytes(int32_t B) {
  size_t bytes = 0;
  HEXNAV_CUDA_CHECK(cub::DeviceScan::ExclusiveSum(nullptr, bytes, static_cast<const int32_t*>(nullptr),
                                                  static_cast<int32_t*>(nullptr), B));
  return bytes;
}

namespace {

// Scan, curriculum, resets: shared by the step and the full reset.
void launch_resets(const EnvArrays& s, const DevicePool& pool, const StepParams& sp, const StepDeviceState& st,
                   int32_t B, int32_t first, cudaStream_t stream) {
  size_t bytes = st.scan_temp_bytes;
  HEXNAV_CUDA_CHECK(cub::DeviceScan::ExclusiveSum(st.scan_temp, bytes, st.done, st.reset_rank, B, stream));
  launch_kernel("finish_step_kernel", finish_step_kernel, dim3(1), dim3(1), 0, stream, st, pool, B, first);
  launch_kernel("reset_envs_kernel", reset_envs_kernel, dim3(blocks_for(B)), dim3(kThreadsPerBlock), 0, stream, s,
                pool, sp, st, B, first);
}

}  // namespace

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
