// The bfloat16 copies of a pass's parameters (learn/autocast.h): one cast
// for all of them, one backward node for all their gradients, the same
// values and gradients as one cast per tensor (what autocast does), on the
// CPU; and on CUDA the layers that read them through product_parameter.
#include "learn_test_util.h"

#include "learn/autocast.h"
#include "learn/device_adam.h"
#include "learn/norm_act.h"

using namespace hexnav::learn;

namespace {

// The gradients of a bfloat16 product of `weights` (each [4, 3]) and a fixed
// input, the weights cast by `cast` (float32 leaves, their .grad()).
template <class Cast>
std::vector<torch::Tensor> product_gradients(const std::vector<torch::Tensor>& values, Cast&& cast, bool skip_last) {
  std::vector<torch::Tensor> leaves;
  for (const torch::Tensor& v : values) leaves.push_back(v.clone().requires_grad_(true));
  const std::vector<torch::Tensor> weights = cast(leaves);
  torch::manual_seed(3);
  const torch::Tensor x = torch::randn({5, 3}).to(torch::kBFloat16);
  torch::Tensor loss = torch::zeros({}, torch::kFloat32);
  for (size_t i = 0; i + (skip_last ? 1 : 0) < weights.size(); ++i)
    loss = loss + (torch::matmul(x, weights[i].t()).to(torch::kFloat32) * float(i + 1)).pow(2).sum();
  loss.backward();
  std::vector<torch::Tensor> grads;
  for (const torch::Tensor& l : leaves) grads.push_back(l.grad());
  return grads;
}

std::vector<torch::Tensor> one_cast_each(const std::vector<torch::Tensor>& t) {
  std::vector<torch::Tensor> out;
  for (const torch::Tensor& x : t) out.push_back(x.to(torch::kBFloat16));
  return out;
}

}  // namespace

TEST_CASE("bf16_copies equals one cast per tensor, values and gradients, back to back or scattered") {
  test::deterministic_setup(51);
  std::vector<torch::Tensor> values;
  for (int i = 0; i < 4; ++i) values.push_back(torch::randn({4, 3}) * 3.0);
  for (bool flat : {true, false}) {
    INFO((flat ? "back to back in one buffer (DeviceAdam's)" : "separate tensors"));
    std::vector<torch::Tensor> in;
    for (const torch::Tensor& v : values) in.push_back(v.clone());
    torch::Tensor buffer = torch::empty({48});
    if (flat) flatten_parameters(in, buffer);
    const std::vector<torch::Tensor> copies = bf16_copies(in);
    REQUIRE(copies.size() == in.size());
    for (size_t i = 0; i < in.size(); ++i) {
      CHECK(copies[i].scalar_type() == torch::kBFloat16);
      CHECK(copies[i].sizes() == in[i].sizes());
      CHECK(torch::equal(copies[i], in[i].to(torch::kBFloat16)));
    }
    for (bool skip_last : {false, true}) {
      INFO("the last copy unused: " << skip_last);
      auto copies_of = [&](const std::vector<torch::Tensor>& leaves) {
        if (!flat) return bf16_copies(leaves);
        std::vector<torch::Tensor> l = leaves;  // the leaves re-pointed into one buffer, as DeviceAdam's
        torch::Tensor b = torch::empty({48});
        flatten_parameters(l, b);
        return bf16_copies(l);
      };
      const auto a = product_gradients(in, copies_of, skip_last);
      const auto r = product_gradients(in, one_cast_each, skip_last);
      for (size_t i = 0; i < a.size(); ++i) {
        INFO("tensor " << i);
        REQUIRE(a[i].defined() == r[i].defined());
        if (!a[i].defined()) continue;
        CHECK(a[i].scalar_type() == torch::kFloat32);
        CHECK(torch::equal(a[i], r[i]));
      }
      CHECK(a.back().defined() == !skip_last);
    }
  }
}

TEST_CASE("bf16_copies refuses tensors that are not float32 on one device, naming them") {
  const std::string message = test::torch_error_message(
      [] { bf16_copies({torch::zeros({2}), torch::zeros({2}, torch::kFloat64)}); });
  CHECK_THAT(message, Catch::Contains("float32") && Catch::Contains("Double"));
  CHECK(bf16_copies({}).empty());
}

TEST_CASE("without a Bf16Autocast that made copies, product_parameter is the parameter itself") {
  const torch::Tensor p = torch::ones({3});
  CHECK(product_parameter(p).is_same(p));
  const Bf16Autocast off(false, {p});
  CHECK(product_parameter(p).is_same(p));
}

TEST_CASE("a layer reading a Bf16Autocast's copies computes autocast's own casts", "[gpu]") {
  if (!torch::cuda::is_available() || !bf16_autocast_available()) {
    WARN("no CUDA device or LibTorch 1.x: skipped");
    return;
  }
  test::deterministic_setup(52);
  const int64_t W = 64;
  torch::nn::Linear input(12, W);
  ResidualLayer residual(W, Activation::silu);
  input->to(torch::kCUDA);
  residual->to(torch::kCUDA);
  std::vector<torch::Tensor> params = input->parameters();
  for (const torch::Tensor& p : residual->parameters()) params.push_back(p);
  int64_t count = 0;
  for (const torch::Tensor& p : params) count += p.numel();
  torch::Tensor flat = torch::empty({count}, torch::kCUDA);
  flatten_parameters(params, flat);
  const torch::Tensor x = torch::randn({3000, 12}, torch::kCUDA);
  auto run = [&](bool copies) {
    for (torch::Tensor& p : params) p.mutable_grad() = torch::Tensor();
    torch::Tensor y;
    {
      const Bf16Autocast autocast(true, copies ? params : std::vector<torch::Tensor>{});
      CHECK(product_parameter(input->weight).scalar_type() == (copies ? torch::kBFloat16 : torch::kFloat32));
      y = residual->forward(linear(input, x));
    }
    CHECK(y.scalar_type() == torch::kBFloat16);
    (y.to(torch::kFloat32).pow(2)).sum().backward();
    std::vector<torch::Tensor> out{y.to(torch::kFloat32)};
    for (const torch::Tensor& p : params) out.push_back(p.grad().clone());
    return out;
  };
  const auto a = run(true), r = run(false);
  for (size_t i = 0; i < a.size(); ++i) {
    INFO("0: the output, then the parameters' gradients in order: " << i);
    CHECK(a[i].scalar_type() == torch::kFloat32);
    const double scale = std::max(1.0, r[i].abs().max().item<double>());
    // the residual layer's bias gradient is rounded to bfloat16 with copies
    // (as autocast's own bias gradients are), kept in float32 without
    CHECK((a[i] - r[i]).abs().max().item<double>() / scale < 1e-2);
  }
  CHECK(torch::equal(a[0], r[0]));  // the forward pass: the same casts
}
