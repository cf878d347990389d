#include "learn/parameter_report.h"

#include <sstream>

#include <torch/torch.h>

#include "learn/sac.h"

namespace hexnav::learn {

namespace {

int64_t count_parameters(const torch::nn::Module& m) {
  int64_t n = 0;
  for (const auto& p : m.parameters()) n += p.numel();
  return n;
}

// One row per child of `m` and one per parameter held directly by `m`.
void add_children(std::vector<ParameterCount>& rows, const std::string& prefix, const torch::nn::Module& m) {
  for (const auto& p : m.named_parameters(/*recurse=*/false)) rows.push_back({prefix + "." + p.key(), p.value().numel()});
  for (const auto& child : m.named_children()) rows.push_back({prefix + "." + child.key(), count_parameters(*child.value())});
}

}  // namespace

ParameterReport parameter_report(EncoderKind kind, const ModelConfig& config) {
  validate(config);
  Actor actor(kind, config);
  Critic critic(kind, config);
  ParameterReport r;
  r.kind = kind;
  add_children(r.modules, "actor.encoder", *actor->encoder);
  r.modules.push_back({"actor.head", count_parameters(*actor->head)});
  add_children(r.modules, "critic.encoder", *critic->encoder);
  r.modules.push_back({"critic.q1", count_parameters(*critic->q1)});
  r.modules.push_back({"critic.q2", count_parameters(*critic->q2)});
  r.actor_encoder = count_parameters(*actor->encoder);
  r.actor_total = count_parameters(*actor);
  r.critic_encoder = count_parameters(*critic->encoder);
  r.critic_total = count_parameters(*critic);
  return r;
}

std::string format_parameter_report(const ParameterReport& r) {
  std::ostringstream out;
  out << encoder_kind_name(r.kind) << "\n";
  for (const auto& row : r.modules) out << "  " << row.module << ": " << row.count << "\n";
  out << "  actor encoder: " << r.actor_encoder << "\n"
      << "  actor total: " << r.actor_total << "\n"
      << "  critic encoder: " << r.critic_encoder << "\n"
      << "  critic total: " << r.critic_total << "\n";
  return out.str();
}

}  // namespace hexnav::learn
