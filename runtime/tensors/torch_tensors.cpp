#include "tensors/torch_tensors.h"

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
  env.step(actions.data_ptr<float>());
}

}  // namespace hexnav
