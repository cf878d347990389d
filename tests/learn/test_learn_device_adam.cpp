#include "learn_test_util.h"

#include <sstream>

#include <torch/optim/adam.h>

using namespace hexnav::learn;

namespace {

// Two MLPs with the same parameters.
std::pair<Mlp, Mlp> twin_mlps() {
  Mlp a(5, 16, 3, Activation::silu), b(5, 16, 3, Activation::silu);
  torch::NoGradGuard no_grad;
  auto pa = a->parameters(), pb = b->parameters();
  for (size_t i = 0; i < pa.size(); ++i) pb[i].copy_(pa[i]);
  return {a, b};
}

double worst_relative(const std::vector<torch::Tensor>& x, const std::vector<torch::Tensor>& y) {
  double worst = 0.0;
  for (size_t i = 0; i < x.size(); ++i)
    worst = std::max(worst, test::max_abs_diff(x[i], y[i]) / (1e-3 + y[i].abs().max().item<double>()));
  return worst;
}

}  // namespace

TEST_CASE("DeviceAdam follows torch::optim::Adam step for step") {
  test::deterministic_setup(40);
  auto [a, b] = twin_mlps();
  DeviceAdam device_adam(a->parameters(), 1e-2);
  torch::optim::Adam reference(b->parameters(), torch::optim::AdamOptions(1e-2));
  for (int step = 0; step < 20; ++step) {
    torch::Tensor x = torch::randn({8, 5});
    device_adam.zero_grad();
    a(x).pow(2).sum().backward();
    device_adam.step();
    reference.zero_grad();
    b(x).pow(2).sum().backward();
    reference.step();
  }
  CHECK(device_adam.step_count().item<double>() == 20.0);
  // The same maths in another order (a tensor bias correction, sub_ of a
  // product for addcdiv_): float32 rounding, 1e-5 relative after 20 steps.
  const double worst = worst_relative(a->parameters(), b->parameters());
  std::cout << "DeviceAdam against torch::optim::Adam after 20 steps: " << worst << " relative\n";
  CHECK(worst < 1e-5);
}

TEST_CASE("DeviceAdam's parameters are views of its flat buffer, and their gradients are gathered into another") {
  test::deterministic_setup(41);
  Mlp mlp(3, 8, 2, Activation::silu);
  std::vector<torch::Tensor> before;
  for (auto& p : mlp->parameters()) before.push_back(p.detach().clone());
  DeviceAdam adam(mlp->parameters(), 1e-3);
  auto params = mlp->parameters();
  int64_t total = 0;
  for (size_t i = 0; i < params.size(); ++i) {
    CHECK(torch::equal(params[i], before[i]));  // adopted with their values
    total += params[i].numel();
  }
  CHECK(adam.size() == total);
  mlp(torch::randn({4, 3})).sum().backward();
  mlp(torch::randn({4, 3})).sum().backward();  // autograd accumulates the two
  std::vector<torch::Tensor> flat_pieces;
  for (auto& p : params) flat_pieces.push_back(p.grad().reshape({-1}));
  CHECK(torch::equal(adam.gather_gradients(), torch::cat(flat_pieces)));
  adam.flat_parameters().add_(1.0);
  CHECK(torch::equal(params[0], before[0] + 1.0));
  adam.zero_grad();
  for (auto& p : params) CHECK_FALSE(p.grad().defined());
  // a parameter without a gradient (the last one's is dropped here) gathers zeros
  (mlp(torch::randn({4, 3})) * 0.0).sum().backward();
  params.back().mutable_grad() = torch::Tensor();
  const torch::Tensor& gathered = adam.gather_gradients();
  const int64_t last = params.back().numel();
  CHECK(gathered.narrow(0, adam.size() - last, last).abs().max().item<double>() == 0.0);
  CHECK(torch::isfinite(gathered).all().item<bool>());
  // a step consumes what it gathered: a backward after it without zero_grad
  // adds to the gradients, and the next gather takes the sum
  adam.zero_grad();
  mlp(torch::randn({4, 3})).sum().backward();
  adam.step();
  mlp(torch::randn({4, 3})).sum().backward();
  std::vector<torch::Tensor> accumulated;
  for (auto& p : params) accumulated.push_back(p.grad().reshape({-1}));
  CHECK(torch::equal(adam.gather_gradients(), torch::cat(accumulated)));
}

TEST_CASE("DeviceAdam's state saved and loaded continues bit for bit") {
  test::deterministic_setup(42);
  auto [a, b] = twin_mlps();
  DeviceAdam adam_a(a->parameters(), 1e-2), adam_b(b->parameters(), 1e-2);
  auto train = [](Mlp& m, DeviceAdam& adam, const torch::Tensor& x) {
    adam.zero_grad();
    m(x).pow(2).sum().backward();
    adam.step();
  };
  std::vector<torch::Tensor> xs;
  for (int i = 0; i < 6; ++i) xs.push_back(torch::randn({8, 5}));
  for (int i = 0; i < 3; ++i) train(a, adam_a, xs[i]);
  std::stringstream stream;
  {
    torch::serialize::OutputArchive archive;
    adam_a.save(archive);
    torch::serialize::OutputArchive module;
    a->save(module);
    archive.write("module", module);
    archive.save_to(stream);
  }
  {
    torch::serialize::InputArchive archive, module;
    archive.load_from(stream);
    archive.read("module", module);
    b->load(module);
    adam_b.adopt_parameters();
    adam_b.load(archive);
  }
  for (int i = 3; i < 6; ++i) {
    train(a, adam_a, xs[i]);
    train(b, adam_b, xs[i]);
  }
  auto pa = a->parameters(), pb = b->parameters();
  for (size_t i = 0; i < pa.size(); ++i) CHECK(torch::equal(pa[i], pb[i]));
  CHECK(torch::equal(adam_a.step_count(), adam_b.step_count()));
}

TEST_CASE("DeviceAdam loads a float64 step count (checkpoints before issue 31) and refuses one beyond 2^24") {
  test::deterministic_setup(43);
  Mlp mlp(3, 8, 2, Activation::silu);
  DeviceAdam adam(mlp->parameters(), 1e-3);
  auto archive_with_step = [&](double step) {
    torch::serialize::OutputArchive out;
    out.write("exp_avg", torch::zeros({adam.size()}));
    out.write("exp_avg_sq", torch::zeros({adam.size()}));
    out.write("step", torch::full({}, step, torch::kFloat64));
    std::stringstream bytes;
    out.save_to(bytes);
    return bytes.str();
  };
  auto load = [&](const std::string& bytes) {
    std::istringstream in(bytes);
    torch::serialize::InputArchive archive;
    archive.load_from(in);
    adam.load(archive);
  };
  load(archive_with_step(1234.0));
  CHECK(adam.step_count().scalar_type() == torch::kFloat32);
  CHECK(adam.step_count().item<double>() == 1234.0);
  try {
    load(archive_with_step(double(1 << 24) + 2.0));
    FAIL("a step count beyond 2^24 loaded");
  } catch (const c10::Error& e) {
    CHECK_THAT(std::string(e.what_without_backtrace()), Catch::Contains("2^24"));
  }
  CHECK(adam.step_count().item<double>() == 1234.0);  // the refused load changed nothing
}

TEST_CASE("DeviceAdam on CUDA (LibTorch's fused kernel) follows the CPU's maths", "[gpu]") {
  if (!torch::cuda::is_available()) {
    WARN("no CUDA device: skipped");
    return;
  }
  test::deterministic_setup(44);
  auto [a, b] = twin_mlps();
  b->to(torch::kCUDA);
  DeviceAdam cpu_adam(a->parameters(), 1e-2), cuda_adam(b->parameters(), 1e-2);
  for (int step = 0; step < 20; ++step) {
    torch::Tensor g = torch::randn({cpu_adam.size()});  // the same gradients for both
    cpu_adam.flat_gradients().copy_(g);
    cuda_adam.flat_gradients().copy_(g);
    cpu_adam.step();
    cuda_adam.step();
  }
  CHECK(cuda_adam.step_count().item<double>() == 20.0);
  std::vector<torch::Tensor> on_host;
  for (auto& p : b->parameters()) on_host.push_back(p.cpu());
  const double worst = worst_relative(on_host, a->parameters());
  std::cout << "fused CUDA Adam against the CPU's after 20 steps: " << worst << " relative\n";
  CHECK(worst < 1e-5);
}
