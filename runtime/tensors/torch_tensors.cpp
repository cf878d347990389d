#include "tensors/torch_tensors.h"

#include <torch/cuda.h>

#include <torch/torch.h>

namespace hexnav {
namespace {

torch::Dtype torch_dtype(DType t) {
  switch (t) {
    case DType::float32: return torch::kFloat32;
    case DType::uint8: return torch::kUInt8;
    case DType::int32: return torch::kInt32;
    case DType::uint32: return torch::kInt32;
  }
  return torch::kFloat32;
}

}  // namespace

torch::Tensor as_tensor(const BufferView& v) {
  auto options = torch::TensorOptions().dtype(torch_dtype(v.dtype));
  options = v.device == DeviceKind::cuda ? options.device(torch::kCUDA, v.device_index) : options.device(torch::kCPU);
  return torch::from_blob(v.data, v.shape, options);
}

torch::Device concrete_device(const torch::Device& device) {
  if (device.has_index() || device.is_cpu()) return device;
  return torch::empty({0}, torch::TensorOptions().device(device)).device();
}

torch::Tensor zeros_for(const BufferView& view, const torch::Device& device) {
  return torch::zeros(view.shape, torch::TensorOptions().dtype(torch_dtype(view.dtype)).device(device));
}

std::map<std::string, torch::Tensor> new_cpu_tensors(std::vector<BufferView>& views) {
  std::map<std::string, torch::Tensor> out;
  for (BufferView& v : views) {
    const torch::Tensor t = zeros_for(v, torch::kCPU);
    v.data = t.data_ptr();
    v.device = DeviceKind::cpu;
    out.emplace(v.name, t);
  }
  return out;
}

std::map<std::string, torch::Tensor> as_tensors(BatchEnv& env) {
  std::map<std::string, torch::Tensor> out;
  for (const BufferView& v : env.buffers()) out.emplace(v.name, as_tensor(v));
  return out;
}

void step_with(BatchEnv& env, const torch::Tensor& actions) {
  const bool on_cuda = env.native_stream() != nullptr;
  TORCH_CHECK(actions.dim() == 2 && actions.size(0) == env.num_envs() && actions.size(1) == 2,
              "hexnav: actions must have shape [", env.num_envs(), ", 2], got ", actions.sizes());
  TORCH_CHECK(actions.scalar_type() == torch::kFloat32, "hexnav: actions must be float32, got ",
              actions.scalar_type());
  TORCH_CHECK(actions.is_contiguous(), "hexnav: actions must be contiguous");
  TORCH_CHECK(actions.is_cuda() == on_cuda, "hexnav: actions must be on the env's device (",
              on_cuda ? "cuda" : "cpu", "), got ", actions.device());
  // The env queues its work on its own stream, LibTorch on its current one:
  // the actions are complete before the step reads them, and the step's
  // outputs before LibTorch reads them.
  if (on_cuda) torch::cuda::synchronize();
  env.step(actions.data_ptr<float>());
  if (on_cuda) env.synchronize();
}

std::map<std::string, torch::Tensor> observe_states_with(BatchEnv& env, const torch::Tensor& map_ids,
                                                         const torch::Tensor& positions, const torch::Tensor& goals,
                                                         const std::map<std::string, torch::Tensor>* out) {
  const bool on_cuda = env.native_stream() != nullptr;
  TORCH_CHECK(map_ids.dim() == 1, "hexnav: map_ids must have shape [N], got ", map_ids.sizes());
  const int64_t n = map_ids.size(0);
  TORCH_CHECK(map_ids.scalar_type() == torch::kInt32, "hexnav: map_ids must be int32, got ", map_ids.scalar_type());
  for (const auto& [name, t] : {std::pair<const char*, const torch::Tensor&>{"positions", positions},
                                std::pair<const char*, const torch::Tensor&>{"goals", goals}}) {
    TORCH_CHECK(t.dim() == 2 && t.size(0) == n && t.size(1) == 2, "hexnav: ", name, " must have shape [", n,
                ", 2] (as map_ids), got ", t.sizes());
    TORCH_CHECK(t.scalar_type() == torch::kFloat32, "hexnav: ", name, " must be float32, got ", t.scalar_type());
    TORCH_CHECK(t.is_contiguous(), "hexnav: ", name, " must be contiguous");
    TORCH_CHECK(t.is_cuda() == on_cuda, "hexnav: ", name, " must be on the env's device (", on_cuda ? "cuda" : "cpu",
                "), got ", t.device());
  }
  TORCH_CHECK(map_ids.is_contiguous(), "hexnav: map_ids must be contiguous");
  TORCH_CHECK(map_ids.is_cuda() == on_cuda, "hexnav: map_ids must be on the env's device (",
              on_cuda ? "cuda" : "cpu", "), got ", map_ids.device());
  std::vector<BufferView> views;
  if (out) {
    views = observation_layout(env.config(), n);
    for (BufferView& v : views) {
      const std::string key = v.name.substr(4);  // without "obs/"
      auto it = out->find(key);
      TORCH_CHECK(it != out->end(), "hexnav: observe_states: no output tensor \"", key, "\"");
      const torch::Tensor& t = it->second;
      TORCH_CHECK(t.is_contiguous(), "hexnav: output ", key, " must be contiguous");
      std::vector<int64_t> shape(t.sizes().begin(), t.sizes().end());
      v.shape = shape;
      v.dtype = t.scalar_type() == torch::kFloat32 ? DType::float32
                : t.scalar_type() == torch::kUInt8 ? DType::uint8
                : t.scalar_type() == torch::kInt32 ? DType::int32
                                                   : DType::uint32;
      TORCH_CHECK(t.scalar_type() == torch::kFloat32 || t.scalar_type() == torch::kUInt8,
                  "hexnav: output ", key, " has dtype ", t.scalar_type());
      v.device = t.is_cuda() ? DeviceKind::cuda : DeviceKind::cpu;
      v.device_index = t.is_cuda() ? int32_t(t.get_device()) : 0;
      v.data = t.data_ptr();
    }
  } else {
    views = env.state_observation_buffers(n);
  }
  if (on_cuda) torch::cuda::synchronize();  // inputs complete (see step_with)
  env.observe_states(map_ids.data_ptr<int32_t>(), positions.data_ptr<float>(), goals.data_ptr<float>(), n, views);
  if (on_cuda) env.synchronize();
  std::map<std::string, torch::Tensor> result;
  for (const BufferView& v : views) result[v.name.substr(4)] = out ? out->at(v.name.substr(4)) : as_tensor(v);
  return result;
}

}  // namespace hexnav
