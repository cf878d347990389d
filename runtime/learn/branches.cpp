#include "learn/branches.h"

#include <vector>

#include <torch/torch.h>

#if defined(HEXNAV_TORCH_CUDA)
#include <ATen/cuda/CUDAEvent.h>
#include <c10/cuda/CUDAGuard.h>
#include <c10/cuda/CUDAStream.h>
#endif

namespace hexnav::learn {

#if defined(HEXNAV_TORCH_CUDA)

struct ParallelBranches::Impl {
  c10::cuda::CUDAStream main;
  std::vector<c10::cuda::CUDAStream> sides;
  std::vector<at::cuda::CUDAEvent> pending;  // each piece's end, on its side stream
};

ParallelBranches::ParallelBranches(const torch::Device& device, bool parallel) {
  if (!device.is_cuda() || !parallel) return;
  m_impl = std::make_unique<Impl>(Impl{c10::cuda::getCurrentCUDAStream(device.index()), {}, {}});
}

std::vector<torch::Tensor> ParallelBranches::run(const std::function<std::vector<torch::Tensor>()>& piece) {
  const torch::NoGradGuard no_grad;  // no graph that a later backward pass would run on the side stream
  return run_with_grad(piece);
}

std::vector<torch::Tensor> ParallelBranches::run_with_grad(const std::function<std::vector<torch::Tensor>()>& piece) {
  if (!m_impl) return piece();
  // a stream of the pool per piece (the pool hands them out in turn)
  c10::cuda::CUDAStream side = c10::cuda::getStreamFromPool(/*isHighPriority=*/false, m_impl->main.device_index());
  at::cuda::CUDAEvent fork;
  fork.record(m_impl->main);
  fork.block(side);
  std::vector<torch::Tensor> out;
  {
    const c10::cuda::CUDAStreamGuard on_side(side);
    out = piece();
  }
  // allocated on the side stream, read on the main one: the allocator must
  // not hand their memory out again before the main stream is done with it
  for (torch::Tensor& t : out)
    if (t.defined() && t.is_cuda()) t.record_stream(m_impl->main);
  m_impl->pending.emplace_back();
  m_impl->pending.back().record(side);
  return out;
}

void ParallelBranches::join() {
  if (!m_impl) return;
  for (at::cuda::CUDAEvent& done : m_impl->pending) done.block(m_impl->main);
  m_impl->pending.clear();
}

#else

struct ParallelBranches::Impl {};

ParallelBranches::ParallelBranches(const torch::Device&, bool) {}

std::vector<torch::Tensor> ParallelBranches::run(const std::function<std::vector<torch::Tensor>()>& piece) {
  const torch::NoGradGuard no_grad;
  return piece();
}

std::vector<torch::Tensor> ParallelBranches::run_with_grad(const std::function<std::vector<torch::Tensor>()>& piece) {
  return piece();
}

void ParallelBranches::join() {}

#endif

ParallelBranches::~ParallelBranches() {
  try {
    join();
  } catch (...) {  // a destructor must not throw; the stream's own error surfaces at its next use
  }
}

}  // namespace hexnav::learn
