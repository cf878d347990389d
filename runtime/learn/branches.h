#pragma once
// Independent pieces of an SAC update on CUDA side streams (no-grad ones,
// and ones that run their own backward pass): a captured graph holds them
// as parallel branches. At small batches each
// kernel fills a few SMs and costs its launch, so an update's time is its
// critical path of kernels; two branches that overlap shorten it. On the CPU
// the pieces run in order, as written.
#include <functional>
#include <memory>
#include <vector>

#include <torch/types.h>

namespace hexnav::learn {

class ParallelBranches {
 public:
  // parallel = false: every piece on the current stream, in order (as on
  // the CPU).
  explicit ParallelBranches(const torch::Device& device, bool parallel = true);
  ~ParallelBranches();  // join()
  ParallelBranches(const ParallelBranches&) = delete;
  ParallelBranches& operator=(const ParallelBranches&) = delete;

  // Runs `piece` without gradients on a side stream of its own, after the
  // work queued so far on the current stream, and returns its tensors, which
  // the current stream may read after join(). The piece must not write what
  // the current stream reads before join().
  std::vector<torch::Tensor> run(const std::function<std::vector<torch::Tensor>()>& piece);
  // The same with gradients: a piece that runs its own backward pass (which
  // then runs on its stream too) and keeps the gradients to itself.
  std::vector<torch::Tensor> run_with_grad(const std::function<std::vector<torch::Tensor>()>& piece);

  // The current stream waits for every piece run so far.
  void join();

  // Whether pieces run on side streams (else in order on the current one).
  bool parallel() const { return m_impl != nullptr; }

 private:
  struct Impl;
  std::unique_ptr<Impl> m_impl;  // null on the CPU (or a CPU LibTorch)
};

}  // namespace hexnav::learn
