#include "learn/encoder.h"

#include <torch/torch.h>

namespace hexnav::learn {

namespace {

template <class Fn>
ObsBatch map_fields(const ObsBatch& obs, Fn&& fn) {
  auto f = [&](const torch::Tensor& t) { return t.defined() ? fn(t) : t; };
  ObsBatch out;
  out.E = f(obs.E);
  out.tri_mask = f(obs.tri_mask);
  out.centers = f(obs.centers);
  out.cell_mask = f(obs.cell_mask);
  out.T = f(obs.T);
  out.mask = f(obs.mask);
  out.global = f(obs.global);
  out.local = f(obs.local);
  out.nav = f(obs.nav);
  out.tokens_per_observation = obs.tokens_per_observation;
  return out;
}

void check_field(const char* name, const torch::Tensor& t, std::vector<int64_t> shape, bool is_mask) {
  TORCH_CHECK(t.defined(), "ObsBatch.", name, " is missing");
  TORCH_CHECK(t.sizes() == c10::IntArrayRef(shape), "ObsBatch.", name, " has shape ", t.sizes(), ", expected ",
              c10::IntArrayRef(shape));
  if (is_mask) {
    TORCH_CHECK(t.scalar_type() == torch::kUInt8 || t.scalar_type() == torch::kBool, "ObsBatch.", name,
                " must be uint8 or bool, got ", t.scalar_type());
  } else {
    TORCH_CHECK(t.is_floating_point(), "ObsBatch.", name, " must be floating point, got ", t.scalar_type());
  }
}

}  // namespace

std::vector<std::pair<const char*, torch::Tensor*>> ObsBatch::fields() {
  return {{"E", &E},         {"tri_mask", &tri_mask}, {"centers", &centers},
          {"cell_mask", &cell_mask}, {"T", &T},           {"mask", &mask},
          {"global", &global},       {"local", &local},   {"nav", &nav}};
}

ObsBatch ObsBatch::to(torch::Device device) const {
  return map_fields(*this, [&](const torch::Tensor& t) { return t.to(device); });
}

ObsBatch ObsBatch::index_select(const torch::Tensor& index) const {
  return map_fields(*this, [&](const torch::Tensor& t) { return t.index_select(0, index); });
}

ObsBatch zero_geometry(ObsBatch obs) {
  for (torch::Tensor* t : {&obs.E, &obs.tri_mask, &obs.centers, &obs.cell_mask, &obs.T, &obs.mask, &obs.global,
                           &obs.local})
    if (t->defined()) *t = torch::zeros_like(*t);
  return obs;
}

ObsBatch obs_batch_from(const std::map<std::string, torch::Tensor>& tensors) {
  ObsBatch obs;
  auto get = [&](const char* name) {
    auto it = tensors.find(name);
    return it == tensors.end() ? torch::Tensor() : it->second;
  };
  obs.E = get("obs/E");
  obs.tri_mask = get("obs/tri_mask");
  obs.centers = get("obs/centers");
  obs.cell_mask = get("obs/cell_mask");
  obs.T = get("obs/T");
  obs.mask = get("obs/mask");
  obs.global = get("obs/global");
  obs.local = get("obs/local");
  obs.nav = get("obs/nav");
  return obs;
}

void check_obs_batch(const ObsBatch& obs, EncoderKind kind, const ModelConfig& c) {
  TORCH_CHECK(obs.nav.defined() && obs.nav.dim() == 2, "ObsBatch.nav must be [N, ", c.nav_features, "]");
  const int64_t N = obs.nav.size(0), F = c.triangle_features;
  check_field("nav", obs.nav, {N, c.nav_features}, false);
  switch (kind) {
    case EncoderKind::hex_pma:
    case EncoderKind::hex_attn:
      check_field("E", obs.E, {N, c.M, c.K_cell, F}, false);
      check_field("tri_mask", obs.tri_mask, {N, c.M, c.K_cell}, true);
      check_field("centers", obs.centers, {N, c.M, 2}, false);
      check_field("cell_mask", obs.cell_mask, {N, c.M}, true);
      break;
    case EncoderKind::transformer:
      check_field("T", obs.T, {N, c.N_max, F}, false);
      check_field("mask", obs.mask, {N, c.N_max}, true);
      break;
    case EncoderKind::impala:
    case EncoderKind::impoola:
      check_field("global", obs.global, {N, c.raster_channels, c.G, c.G}, false);
      check_field("local", obs.local, {N, c.raster_channels, c.P, c.P}, false);
      break;
  }
}

std::shared_ptr<Encoder> make_encoder(EncoderKind kind, const ModelConfig& config, Activation act) {
  validate(config);
  switch (kind) {
    case EncoderKind::hex_pma: return make_hex_pma_encoder(config, act);
    case EncoderKind::hex_attn: return make_hex_attn_encoder(config, act);
    case EncoderKind::transformer: return make_transformer_encoder(config, act);
    case EncoderKind::impala: return make_cnn_encoder(config, act, true);
    case EncoderKind::impoola: return make_cnn_encoder(config, act, false);
  }
  TORCH_CHECK(false, "make_encoder: unknown EncoderKind ", int(kind));
}

}  // namespace hexnav::learn
