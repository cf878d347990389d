// IMPALA / IMPOOLA (DESIGN section 5): one IMPALA CNN per raster stream (not
// shared), flatten (IMPALA) or global average pooling (IMPOOLA), and the
// fusion of the paper's eq. 6:
//   h = MLP_mix2(MLP_vec(z) + MLP_mix1(Dec_loc(f_loc) + Dec_glob(f_glob))).
#include <torch/torch.h>

#include "learn/encoder.h"
#include "learn/mlp.h"

namespace hexnav::learn {

namespace {

torch::nn::Conv2d conv3x3(int64_t in, int64_t out) {
  return torch::nn::Conv2d(torch::nn::Conv2dOptions(in, out, 3).padding(1));
}

// Side of a map after one max-pool 3x3, stride 2, padding 1.
int64_t pooled_side(int64_t side) { return (side + 2 - 3) / 2 + 1; }

// act, conv, act, conv, + input.
class ResidualBlockImpl : public torch::nn::Module {
 public:
  ResidualBlockImpl(int64_t channels, Activation act) : m_act(act) {
    m_conv0 = register_module("conv0", conv3x3(channels, channels));
    m_conv1 = register_module("conv1", conv3x3(channels, channels));
  }
  torch::Tensor forward(const torch::Tensor& x) {  // [N, C, H, W] -> [N, C, H, W]
    return x + m_conv1(activate(m_conv0(activate(x, m_act)), m_act));
  }

 private:
  Activation m_act;
  torch::nn::Conv2d m_conv0{nullptr}, m_conv1{nullptr};
};
TORCH_MODULE(ResidualBlock);

// One IMPALA CNN: 3 stages of conv 3x3 -> max-pool 3x3 stride 2 (padding 1)
// -> residual blocks; then act, flatten or global average pooling,
// Linear(-> head width), act.
class ImpalaCnnImpl : public torch::nn::Module {
 public:
  ImpalaCnnImpl(const ModelConfig& c, int64_t side, Activation act, bool flatten) : m_act(act), m_flatten(flatten) {
    m_stages = register_module("stages", torch::nn::ModuleList());
    int64_t in = c.raster_channels;
    for (int64_t channels : c.cnn_channels) {
      torch::nn::Sequential stage;
      stage->push_back("conv", conv3x3(in, channels));
      stage->push_back("pool", torch::nn::MaxPool2d(torch::nn::MaxPool2dOptions(3).stride(2).padding(1)));
      for (int64_t b = 0; b < c.cnn_blocks; ++b) stage->push_back("block" + std::to_string(b), ResidualBlock(channels, act));
      m_stages->push_back(stage);
      in = channels;
      side = pooled_side(side);
    }
    const int64_t features = flatten ? in * side * side : in;
    m_head = register_module("head", torch::nn::Linear(features, c.cnn_head_width));
  }

  torch::Tensor forward(const torch::Tensor& image) {  // [N, C_in, S, S] -> [N, head width]
    torch::Tensor x = image;
    for (const auto& stage : *m_stages) x = stage->as<torch::nn::Sequential>()->forward(x);
    x = activate(x, m_act);                                    // [N, C, s, s]
    x = m_flatten ? x.flatten(1) : x.mean({2, 3});             // [N, C s s] or [N, C]
    return activate(linear(m_head, x), m_act);                        // [N, head width]
  }

 private:
  Activation m_act;
  bool m_flatten;
  torch::nn::ModuleList m_stages{nullptr};
  torch::nn::Linear m_head{nullptr};
};
TORCH_MODULE(ImpalaCnn);

class CnnEncoder : public Encoder {
 public:
  CnnEncoder(const ModelConfig& c, Activation act, bool flatten) : m_config(c) {
    const int64_t W = c.h_width;
    m_local_cnn = register_module("local_cnn", ImpalaCnn(c, c.P, act, flatten));
    m_global_cnn = register_module("global_cnn", ImpalaCnn(c, c.G, act, flatten));
    m_local_dec = register_module("local_dec", Mlp(c.cnn_head_width, W, c.cnn_dec_layers, act));
    m_global_dec = register_module("global_dec", Mlp(c.cnn_head_width, W, c.cnn_dec_layers, act));
    m_map_mixing = register_module("map_mixing", Mlp(W, W, c.cnn_mix1_layers, act));
    m_nav_encoder = register_module("nav_encoder", Mlp(c.nav_features, W, c.cnn_vec_layers, act));
    m_mixing = register_module("mixing", Mlp(W, W, c.cnn_mix2_layers, act));
  }

  torch::Tensor forward(const ObsBatch& obs) override {
    torch::Tensor maps = m_local_dec(m_local_cnn(obs.local)) + m_global_dec(m_global_cnn(obs.global));  // [N, W]
    return m_mixing(m_nav_encoder(obs.nav) + m_map_mixing(maps));                                      // [N, W]
  }

  int64_t output_width() const override { return m_config.h_width; }

 private:
  ModelConfig m_config;
  ImpalaCnn m_local_cnn{nullptr};
  ImpalaCnn m_global_cnn{nullptr};
  Mlp m_local_dec{nullptr};
  Mlp m_global_dec{nullptr};
  Mlp m_map_mixing{nullptr};   // MLP_mix1
  Mlp m_nav_encoder{nullptr};  // MLP_vec
  Mlp m_mixing{nullptr};       // MLP_mix2
};

}  // namespace

std::shared_ptr<Encoder> make_cnn_encoder(const ModelConfig& config, Activation act, bool pooling_flatten) {
  return std::make_shared<CnnEncoder>(config, act, pooling_flatten);
}

}  // namespace hexnav::learn
