#include "device/launch.cuh"
#include "env_step.h"
#include "env_step_kernel.cuh"

namespace hexnav {

int32_t reset_blocks_for(int32_t B, int32_t sm_count) {
  int blocks_per_sm = 0;
  HEXNAV_CUDA_CHECK(cudaOccupancyMaxActiveBlocksPerMultiprocessor(&blocks_per_sm, reset_envs_kernel, kResetThreads, 0));
  const int64_t needed = (int64_t(B) + kResetWarps - 1) / kResetWarps;
  const int64_t resident = int64_t(sm_count) * (blocks_per_sm > 0 ? blocks_per_sm : 1);
  return int32_t(needed < resident ? needed : resident);
}

void launch_env_step(const EnvArrays& s, const float* d_actions, const DevicePool& pool, const StepParams& sp,
                     const StepDeviceState& st, int32_t B, cudaStream_t stream) {
  // overlapped launches: each kernel's blocks are scheduled while the one
  // before finishes (the step is latency-bound, so the launch gaps count)
  launch_kernel_overlapped("check_actions_kernel", check_actions_kernel, dim3(blocks_for(int64_t(B) * 2)),
                           dim3(kThreadsPerBlock), 0, stream, d_actions, int64_t(B) * 2, st.bad_action, s, B,
                           pool.size, st.bad_state);
  launch_kernel_overlapped("step_envs_kernel", st.step_min_blocks == 1 ? step_envs_kernel<1> : step_envs_kernel<3>,
                           dim3(unsigned(step_blocks_for(B))), dim3(kStepThreads), 0, stream, s,
                           reinterpret_cast<const Vec2*>(d_actions), pool, sp, st, B);
  launch_kernel_overlapped("reset_envs_kernel", reset_envs_kernel, dim3(unsigned(st.reset_blocks)),
                           dim3(kResetThreads), 0, stream, s, pool, sp, st, /*first=*/0);
}

void launch_check_env_state(const EnvArrays& s, int32_t pool_size, const StepDeviceState& st, int32_t B,
                            cudaStream_t stream) {
  launch_kernel("check_env_state_kernel", check_env_state_kernel, dim3(blocks_for(B)), dim3(kThreadsPerBlock), 0,
                stream, s, B, pool_size, st.bad_state);
}

void launch_publish_env_state_error(const EnvArrays& s, const StepDeviceState& st, cudaStream_t stream) {
  launch_kernel("publish_env_state_error_kernel", publish_env_state_error_kernel, dim3(1), dim3(1), 0, stream, s,
                st);
}

void launch_env_reset_all(const EnvArrays& s, const DevicePool& pool, const StepParams& sp,
                          const StepDeviceState& st, int32_t B, cudaStream_t stream) {
  launch_kernel("list_all_resets_kernel", list_all_resets_kernel, dim3(blocks_for(B)), dim3(kThreadsPerBlock), 0,
                stream, st, B);
  launch_kernel("finish_reset_all_kernel", finish_reset_all_kernel, dim3(1), dim3(1), 0, stream, st, pool, B);
  launch_kernel("reset_envs_kernel", reset_envs_kernel, dim3(unsigned(st.reset_blocks)), dim3(kResetThreads), 0,
                stream, s, pool, sp, st, /*first=*/1);
}

}  // namespace hexnav
