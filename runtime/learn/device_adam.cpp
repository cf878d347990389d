#include "learn/device_adam.h"

#include <cmath>

#include <torch/torch.h>

namespace hexnav::learn {

DeviceAdam::DeviceAdam(std::vector<torch::Tensor> params, double lr, double beta1, double beta2, double eps)
    : m_params(std::move(params)), m_lr(lr), m_beta1(beta1), m_beta2(beta2), m_eps(eps) {
  TORCH_CHECK(!m_params.empty(), "DeviceAdam: no parameters");
  int64_t total = 0;
  for (const auto& p : m_params) {
    TORCH_CHECK(p.scalar_type() == torch::kFloat32, "DeviceAdam: parameters must be float32, got ", p.scalar_type());
    TORCH_CHECK(p.device() == m_params[0].device(), "DeviceAdam: parameters on ", p.device(), " and ",
                m_params[0].device());
    total += p.numel();
  }
  auto options = m_params[0].options().requires_grad(false);
  m_flat_parameters = torch::zeros({total}, options);
  m_flat_gradients = torch::zeros({total}, options);
  m_exp_avg = torch::zeros({total}, options);
  m_exp_avg_sq = torch::zeros({total}, options);
  m_step = torch::zeros({}, options);
  adopt_parameters();
}

void flatten_parameters(std::vector<torch::Tensor>& params, torch::Tensor& flat) {
  torch::NoGradGuard no_grad;
  int64_t offset = 0;
  for (auto& p : params) {
    const int64_t n = p.numel();
    TORCH_CHECK(offset + n <= flat.numel(), "flatten_parameters: the parameters hold more than the buffer's ",
                flat.numel(), " values");
    torch::Tensor values = p.detach().contiguous().view({-1});
    flat.narrow(0, offset, n).copy_(values);
    std::vector<int64_t> sizes = p.sizes().vec();
    std::vector<int64_t> strides(sizes.size());
    int64_t stride = 1;
    for (size_t d = sizes.size(); d-- > 0;) {
      strides[d] = stride;
      stride *= sizes[d];
    }
    p.set_(flat.storage(), flat.storage_offset() + offset, sizes, strides);
    offset += n;
  }
  TORCH_CHECK(offset == flat.numel(), "flatten_parameters: ", offset, " parameter values for a buffer of ",
              flat.numel());
}

void DeviceAdam::adopt_parameters() {
  flatten_parameters(m_params, m_flat_parameters);
  zero_grad();
}

void DeviceAdam::zero_grad() {
  for (torch::Tensor& p : m_params) p.mutable_grad() = torch::Tensor();
  m_gathered = false;
}

torch::Tensor& DeviceAdam::gather_gradients() {
  if (m_gathered) return m_flat_gradients;
  torch::NoGradGuard no_grad;
  std::vector<torch::Tensor> pieces;
  pieces.reserve(m_params.size());
  for (const torch::Tensor& p : m_params)
    pieces.push_back(p.grad().defined() ? p.grad().reshape({-1})
                                        : torch::zeros({p.numel()}, m_flat_gradients.options()));
  torch::cat_out(m_flat_gradients, pieces, 0);
  m_gathered = true;
  return m_flat_gradients;
}

void DeviceAdam::step() {
  torch::NoGradGuard no_grad;
  gather_gradients();
  m_gathered = false;  // a later step without zero_grad gathers what the gradients hold then
  m_step.add_(1.0);
  if (m_flat_parameters.is_cuda()) {
    // one kernel for the whole buffer; it reads the step and does not advance it
    at::_fused_adam_({m_flat_parameters}, {m_flat_gradients}, {m_exp_avg}, {m_exp_avg_sq}, {}, {m_step}, m_lr,
                     m_beta1, m_beta2, /*weight_decay=*/0.0, m_eps, /*amsgrad=*/false, /*maximize=*/false, {}, {});
    return;
  }
  const torch::Tensor step = m_step.to(torch::kFloat64);
  torch::Tensor bias_correction1 = 1.0 - torch::pow(m_beta1, step);                // 0-d float64
  torch::Tensor bias_correction2_sqrt = (1.0 - torch::pow(m_beta2, step)).sqrt();  // 0-d float64
  torch::Tensor step_size = (m_lr / bias_correction1).to(torch::kFloat32);         // 0-d
  const torch::Tensor& g = m_flat_gradients;
  m_exp_avg.mul_(m_beta1).add_(g, 1.0 - m_beta1);
  m_exp_avg_sq.mul_(m_beta2).addcmul_(g, g, 1.0 - m_beta2);
  torch::Tensor denom = (m_exp_avg_sq.sqrt() / bias_correction2_sqrt.to(torch::kFloat32)).add_(m_eps);  // [P]
  m_flat_parameters.sub_(m_exp_avg / denom * step_size);
}

void DeviceAdam::save(torch::serialize::OutputArchive& archive) const {
  archive.write("exp_avg", m_exp_avg);
  archive.write("exp_avg_sq", m_exp_avg_sq);
  archive.write("step", m_step);
}

void DeviceAdam::load(torch::serialize::InputArchive& archive) {
  torch::NoGradGuard no_grad;
  // every value read and checked before any is copied: a refused load changes nothing
  const std::pair<const char*, torch::Tensor*> fields[] = {
      {"exp_avg", &m_exp_avg}, {"exp_avg_sq", &m_exp_avg_sq}, {"step", &m_step}};
  std::vector<torch::Tensor> values;
  for (auto [key, target] : fields) {
    torch::Tensor value;
    archive.read(key, value);
    TORCH_CHECK(value.sizes() == target->sizes(), "DeviceAdam::load: '", key, "' has shape ", value.sizes(),
                ", this optimiser's is ", target->sizes());
    values.push_back(value);
  }
  const double steps = values[2].to(torch::kFloat64).item<double>();
  TORCH_CHECK(steps >= 0 && steps <= double(1 << 24) && steps == std::floor(steps), "DeviceAdam::load: the step ",
              "count ", steps, " is not a whole number from 0 to 2^24 (float32's exact integers, which the fused ",
              "Adam kernel reads)");
  for (size_t i = 0; i < values.size(); ++i) fields[i].second->copy_(values[i]);
}

}  // namespace hexnav::learn
