#pragma once
// Zero-copy LibTorch views of a backend's buffers (DESIGN section 4): the
// tensors alias the library's memory (torch::from_blob on the owning device)
// and stay valid while the BatchEnv lives. The only header outside the
// learner that includes LibTorch.
#include <map>
#include <string>
#include <vector>

#include <torch/types.h>

#include "env/batch_env.h"

namespace hexnav {

// A tensor aliasing `view`. uint32 buffers come out as int32 tensors of the
// same bits (LibTorch 1.13 has no uint32).
torch::Tensor as_tensor(const BufferView& view);

// Every buffer of `env` by name ("obs/E", "reward", "state/position", ...).
std::map<std::string, torch::Tensor> as_tensors(BatchEnv& env);

// `device` with its index filled in ("cuda" becomes "cuda:N", N the current
// device), as a tensor's device() reports it, so that the two compare equal.
torch::Device concrete_device(const torch::Device& device);

// A new zeroed tensor of `view`'s shape and dtype on `device` (the view's
// data and device are not read).
torch::Tensor zeros_for(const BufferView& view, const torch::Device& device);

// New zeroed CPU tensors for `views` (a layout without data, e.g.
// observation_layout), by the views' names; each view's data is pointed at
// its tensor, so builders can write through the views.
std::map<std::string, torch::Tensor> new_cpu_tensors(std::vector<BufferView>& views);

// Steps `env` with actions from a float32 [B, 2] tensor on the env's device;
// TORCH_CHECK-style errors print the actual shape, dtype and device. On
// CUDA it waits for the device before and after (LibTorch's stream and the
// env's are ordered; an error the device found is raised here): eager
// training code needs no stream handling of its own.
void step_with(BatchEnv& env, const torch::Tensor& actions);

// Observations of N stored states (BatchEnv::observe_states): map_ids int32
// [N], positions and goals float32 [N, 2], on the env's device. Written into
// `out` when given (tensors laid out as observation_layout(config, N), by
// name without the "obs/" prefix: "E", "tri_mask", ...), else into
// library-owned buffers (overwritten by the next call), returned by name.
std::map<std::string, torch::Tensor> observe_states_with(BatchEnv& env, const torch::Tensor& map_ids,
                                                         const torch::Tensor& positions, const torch::Tensor& goals,
                                                         const std::map<std::string, torch::Tensor>* out = nullptr);

}  // namespace hexnav
