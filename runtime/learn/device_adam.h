#pragma once
// Adam whose whole state lives on the parameters' device, so that a step can
// be captured in a CUDA graph (LEARNER-NOTES: torch::optim::Adam keeps its
// step count on the host and cannot be). The parameters are re-pointed into
// one flat buffer; their gradients, which autograd creates (a parameter's
// first gradient is taken over with no kernel), are gathered into another
// by one concatenation, the buffer a multi-GPU all-reduce sums (DESIGN
// section 5, "Multi-GPU") and the step reads. Gradients that stayed views of
// that buffer would cost an add kernel per parameter and backward pass.
// The maths is torch.optim.Adam's (no weight decay, no AMSGrad):
//   m <- b1 m + (1 - b1) g,  v <- b2 v + (1 - b2) g^2,  t <- t + 1,
//   p <- p - lr / (1 - b1^t) * m / (sqrt(v) / sqrt(1 - b2^t) + eps).
#include <vector>

#include <torch/serialize/archive.h>
#include <torch/types.h>

namespace hexnav::learn {

// Copies the values of `params` (float32, one device) into `flat` [P] and
// re-points each parameter into it, in order: one buffer that one kernel
// can update.
void flatten_parameters(std::vector<torch::Tensor>& params, torch::Tensor& flat);

class DeviceAdam {
 public:
  // params: float32 leaf tensors on one device, each used once; lr, betas and
  // eps as torch.optim.Adam's (defaults: 0.9, 0.999, 1e-8).
  DeviceAdam(std::vector<torch::Tensor> params, double lr, double beta1 = 0.9, double beta2 = 0.999,
             double eps = 1e-8);

  // Drops every parameter's gradient (.grad() undefined): the next backward
  // pass's become theirs.
  void zero_grad();
  // The parameters' gradients, gathered into the flat gradient buffer [P]
  // (a parameter without one contributes zeros) and returned; once until
  // the next zero_grad or step (later calls return the buffer as it is, so
  // an all-reduce's sum in it is what the step reads).
  torch::Tensor& gather_gradients();
  // One Adam step from the gathered gradients (gather_gradients first, where
  // it has not run since zero_grad). No host reads, no allocation that
  // depends on values: capturable. On CUDA it is
  // LibTorch's fused Adam (one kernel, at::_fused_adam_) on the flat
  // buffers; on the CPU the same maths in tensor ops.
  void step();

  // After something replaced the parameters' storage (Module::load does):
  // copies their values into the flat buffer and re-points them into it.
  void adopt_parameters();

  // The state (moments, step count), not the parameters; load copies into
  // the existing buffers, so a captured graph keeps reading them. The step
  // count is float32 (what the fused kernel reads); a checkpoint's float64
  // count (hexnav before issue 31) loads, and one beyond float32's exact
  // integers (2^24) is refused with its value.
  void save(torch::serialize::OutputArchive& archive) const;
  void load(torch::serialize::InputArchive& archive);

  torch::Tensor& flat_parameters() { return m_flat_parameters; }  // [P] float32
  torch::Tensor& flat_gradients() { return m_flat_gradients; }    // [P] float32, as last gathered
  const torch::Tensor& step_count() const { return m_step; }      // 0-d float32, on the device
  int64_t size() const { return m_flat_parameters.numel(); }

 private:
  std::vector<torch::Tensor> m_params;
  double m_lr, m_beta1, m_beta2, m_eps;
  torch::Tensor m_flat_parameters;  // [P]
  torch::Tensor m_flat_gradients;   // [P]
  torch::Tensor m_exp_avg;          // [P] first moment
  torch::Tensor m_exp_avg_sq;       // [P] second moment
  torch::Tensor m_step;             // 0-d float32, steps taken
  bool m_gathered = false;          // gather_gradients has run since zero_grad or step
};

}  // namespace hexnav::learn
