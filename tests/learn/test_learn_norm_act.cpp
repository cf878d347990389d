// The fused LayerNorm + activation and the fused residual layer
// (learn/norm_act.h) against their LibTorch twins: on CUDA the kernels,
// forward within 1e-5 and gradients within 1e-4 (relative to the largest
// value), repeated bit for bit; on the CPU the twins themselves, and the
// refusals of bad shapes.
#include "learn_test_util.h"

#include "learn/autocast.h"
#include "learn/mlp.h"
#include "learn/norm_act.h"

using namespace hexnav::learn;

namespace {

double relative_diff(const torch::Tensor& a, const torch::Tensor& b) {
  const double scale = std::max(1.0, b.abs().max().item<double>());
  return (a - b).abs().max().item<double>() / scale;
}

struct Params {
  torch::Tensor x, norm_weight, norm_bias, linear_weight, linear_bias;
};

// A random layer on `device`: rows x width inputs of scale 3 around an
// offset (LayerNorm's mean matters), norm parameters away from 1 and 0.
Params random_params(std::vector<int64_t> shape, torch::Device device) {
  const int64_t W = shape.back();
  Params p;
  p.x = (torch::randn(shape) * 3.0 + 0.5).to(device);
  p.norm_weight = (torch::rand({W}) + 0.5).to(device);
  p.norm_bias = (torch::randn({W}) * 0.3).to(device);
  p.linear_weight = (torch::randn({W, W}) / std::sqrt(double(W))).to(device);
  p.linear_bias = (torch::randn({W}) * 0.1).to(device);
  return p;
}

// The values and gradients of f at p (a random output gradient, drawn from `seed`).
template <class F>
std::vector<torch::Tensor> value_and_gradients(const Params& p, F&& f, uint64_t seed) {
  std::vector<torch::Tensor> in;
  for (const torch::Tensor* t : {&p.x, &p.norm_weight, &p.norm_bias, &p.linear_weight, &p.linear_bias})
    in.push_back(t->clone().requires_grad_(true));
  torch::Tensor y = f(in);
  torch::manual_seed(seed);
  const torch::Tensor dy = torch::randn(y.sizes()).to(y.device());
  (y * dy).sum().backward();
  std::vector<torch::Tensor> out{y.detach()};
  for (const torch::Tensor& t : in) out.push_back(test::grad_or_zeros(t));
  return out;
}

const char* const kNames[] = {"value", "d x", "d norm weight", "d norm bias", "d linear weight", "d linear bias"};

void check_close(const std::vector<torch::Tensor>& fused, const std::vector<torch::Tensor>& reference) {
  for (size_t i = 0; i < fused.size(); ++i) {
    INFO(kNames[i]);
    CHECK(relative_diff(fused[i].cpu(), reference[i].cpu()) < (i == 0 ? 1e-5 : 1e-4));
  }
}

}  // namespace

TEST_CASE("norm_act and residual_norm_act_linear on the CPU are LibTorch's LayerNorm, activation and Linear") {
  test::deterministic_setup(41);
  const Params p = random_params({5, 7, 24}, torch::kCPU);
  CHECK_FALSE(norm_act_fused(p.x));
  const torch::Tensor ln = torch::layer_norm(p.x, {24}, p.norm_weight, p.norm_bias, 1e-5);
  CHECK(torch::equal(norm_act(p.x, p.norm_weight, p.norm_bias, 1e-5, AfterNorm::silu), torch::silu(ln)));
  CHECK(torch::equal(norm_act(p.x, p.norm_weight, p.norm_bias, 1e-5, AfterNorm::identity), ln));
  CHECK(torch::equal(residual_norm_act_linear(p.x, p.norm_weight, p.norm_bias, 1e-5, AfterNorm::relu,
                                              p.linear_weight, p.linear_bias),
                     p.x + torch::linear(torch::relu(ln), p.linear_weight, p.linear_bias)));
}

TEST_CASE("norm_act and residual_norm_act_linear refuse bad shapes, naming them") {
  const Params p = random_params({3, 8}, torch::kCPU);
  CHECK_THAT(test::torch_error_message([&] { norm_act(p.x, torch::ones({7}), p.norm_bias, 1e-5, AfterNorm::silu); }),
             Catch::Contains("must be [8]"));
  CHECK_THAT(test::torch_error_message([&] {
               residual_norm_act_linear(p.x, p.norm_weight, p.norm_bias, 1e-5, AfterNorm::silu, torch::ones({8, 4}),
                                        p.linear_bias);
             }),
             Catch::Contains("must be [8, 8] and [8]"));
}

TEST_CASE("the fused norm + activation and residual layer on CUDA equal their twins and repeat bit for bit",
          "[gpu]") {
  if (!torch::cuda::is_available()) {
    WARN("no CUDA device: skipped");
    return;
  }
  test::deterministic_setup(42);
  // widths of every MLP and attention block (16 .. 256), one not a multiple of 32,
  // and enough rows that the backward pass sums over many blocks
  for (const std::vector<int64_t>& shape :
       std::vector<std::vector<int64_t>>{{3, 16}, {37, 64}, {9, 11, 100}, {70000, 256}, {1000, 256}}) {
    for (AfterNorm act : {AfterNorm::silu, AfterNorm::relu, AfterNorm::identity}) {
      INFO("shape " << c10::IntArrayRef(shape) << ", activation " << int(act));
      const Params p = random_params(shape, torch::kCUDA);
      REQUIRE(norm_act_fused(p.x));
      auto fused_norm = [&](const std::vector<torch::Tensor>& t) { return norm_act(t[0], t[1], t[2], 1e-5, act); };
      auto reference_norm = [&](const std::vector<torch::Tensor>& t) {
        return norm_act_reference(t[0], t[1], t[2], 1e-5, act);
      };
      check_close(value_and_gradients(p, fused_norm, 7), value_and_gradients(p, reference_norm, 7));
      auto fused_layer = [&](const std::vector<torch::Tensor>& t) {
        return residual_norm_act_linear(t[0], t[1], t[2], 1e-5, act, t[3], t[4]);
      };
      auto reference_layer = [&](const std::vector<torch::Tensor>& t) {
        return residual_norm_act_linear_reference(t[0], t[1], t[2], 1e-5, act, t[3], t[4]);
      };
      const auto a = value_and_gradients(p, fused_layer, 8);
      check_close(a, value_and_gradients(p, reference_layer, 8));
      const auto b = value_and_gradients(p, fused_layer, 8);
      for (size_t i = 0; i < a.size(); ++i) CHECK(torch::equal(a[i], b[i]));
    }
  }
  // x 4 bytes past an aligned address: the kernels' strided layout at the
  // widths whose aligned rows take the vector loads
  for (int64_t W : {64, 256}) {
    INFO("misaligned x of width " << W);
    const Params p = random_params({500, W}, torch::kCUDA);
    auto misaligned = [](const torch::Tensor& x) {
      return torch::cat({torch::zeros({1}, x.options()), x.reshape({-1})}).narrow(0, 1, x.numel()).view(x.sizes());
    };
    auto fused_layer = [&](const std::vector<torch::Tensor>& t) {
      const torch::Tensor x = misaligned(t[0]);
      REQUIRE(reinterpret_cast<uintptr_t>(x.data_ptr()) % 16 == 4);
      return residual_norm_act_linear(x, t[1], t[2], 1e-5, AfterNorm::silu, t[3], t[4]);
    };
    auto reference_layer = [&](const std::vector<torch::Tensor>& t) {
      return residual_norm_act_linear_reference(t[0], t[1], t[2], 1e-5, AfterNorm::silu, t[3], t[4]);
    };
    check_close(value_and_gradients(p, fused_layer, 12), value_and_gradients(p, reference_layer, 12));
  }
  // rows of a constant: variance 0, rstd = 1 / sqrt(eps), finite gradients
  Params constant = random_params({4, 64}, torch::kCUDA);
  constant.x = torch::full({4, 64}, 2.5, constant.x.options());
  auto fused_norm = [&](const std::vector<torch::Tensor>& t) {
    return norm_act(t[0], t[1], t[2], 1e-5, AfterNorm::silu);
  };
  auto reference_norm = [&](const std::vector<torch::Tensor>& t) {
    return norm_act_reference(t[0], t[1], t[2], 1e-5, AfterNorm::silu);
  };
  check_close(value_and_gradients(constant, fused_norm, 9), value_and_gradients(constant, reference_norm, 9));
}

TEST_CASE("an MLP on CUDA (the fused layers) computes the CPU's MLP", "[gpu]") {
  if (!torch::cuda::is_available()) {
    WARN("no CUDA device: skipped");
    return;
  }
  test::deterministic_setup(43);
  Mlp mlp(12, 256, 4, Activation::silu);
  const torch::Tensor x = torch::randn({500, 12});
  const torch::Tensor on_cpu = mlp(x);
  mlp->to(torch::kCUDA);
  CHECK(relative_diff(mlp(x.to(torch::kCUDA)).cpu(), on_cpu) < 1e-5);
}

TEST_CASE("under bf16 autocast the fused ops write bfloat16 and follow LibTorch's autocast maths", "[gpu]") {
  if (!torch::cuda::is_available() || !bf16_autocast_available()) {
    WARN("no CUDA device or LibTorch 1.x: skipped");
    return;
  }
  test::deterministic_setup(44);
  auto relative = [](const torch::Tensor& a, const torch::Tensor& b) {
    return relative_diff(a.to(torch::kFloat32).cpu(), b.to(torch::kFloat32).cpu());
  };
  // a float32 residual stream and a bfloat16 one (a bfloat16 product's
  // output), at the attention blocks' width and the triangle MLP's
  for (torch::ScalarType x_type : {torch::kFloat32, torch::kBFloat16}) {
    for (AfterNorm act : {AfterNorm::silu, AfterNorm::identity}) {
      for (int64_t W : {64, 256}) {
        INFO("x " << x_type << ", activation " << int(act) << ", width " << W);
        Params p = random_params({W == 64 ? 3000 : 20000, W}, torch::kCUDA);
        p.x = p.x.to(x_type);
        const Bf16Autocast autocast(true);
        REQUIRE(bf16_autocast_active());
        auto fused_norm = [&](const std::vector<torch::Tensor>& t) { return norm_act(t[0], t[1], t[2], 1e-5, act); };
        auto reference_norm = [&](const std::vector<torch::Tensor>& t) {
          return norm_act_reference(t[0].to(torch::kFloat32), t[1], t[2], 1e-5, act);
        };
        const auto a = value_and_gradients(p, fused_norm, 10), r = value_and_gradients(p, reference_norm, 10);
        CHECK(a[0].scalar_type() == torch::kBFloat16);
        CHECK(a[1].scalar_type() == x_type);
        for (size_t i = 0; i < 4; ++i) {
          INFO(kNames[i]);
          CHECK(relative(a[i], r[i]) < 2e-2);  // bfloat16's 8 bits
        }
        auto fused_layer = [&](const std::vector<torch::Tensor>& t) {
          return residual_norm_act_linear(t[0], t[1], t[2], 1e-5, act, t[3], t[4]);
        };
        auto reference_layer = [&](const std::vector<torch::Tensor>& t) {  // LibTorch's own autocast maths
          return residual_norm_act_linear_reference(t[0], t[1], t[2], 1e-5, act, t[3], t[4]);
        };
        const auto b = value_and_gradients(p, fused_layer, 11), rb = value_and_gradients(p, reference_layer, 11);
        CHECK(b[0].scalar_type() == rb[0].scalar_type());
        for (size_t i = 0; i < b.size(); ++i) {
          INFO(kNames[i]);
          CHECK(b[i].scalar_type() == rb[i].scalar_type());
          CHECK(relative(b[i], rb[i]) < 3e-2);
        }
        const auto again = value_and_gradients(p, fused_layer, 11);
        for (size_t i = 0; i < b.size(); ++i) CHECK(torch::equal(b[i], again[i]));
      }
    }
  }
}
