#include "learn/graphed_policy.h"

#if defined(HEXNAV_TORCH_CUDA)
#include "learn/graph_capture.h"
#endif

namespace hexnav::learn {

#if defined(HEXNAV_TORCH_CUDA)

struct GraphedPolicy::Impl {
  SacAgent& agent;
  int64_t tokens_per_observation;
  GraphCapture capture;
  ObsBatch obs;          // the graph's static input
  torch::Tensor action;  // its static output

  Impl(SacAgent& a, int64_t tokens, int warmups)
      : agent(a), tokens_per_observation(tokens), capture(a.device(), warmups) {}

  // The static input: allocated by the first call, overwritten in place after.
  void take_input(const ObsBatch& from) {
    ObsBatch in = from;
    const bool first = !obs.nav.defined();
    const auto sources = in.fields(), targets = obs.fields();
    for (size_t i = 0; i < sources.size(); ++i) {
      const char* name = sources[i].first;
      const torch::Tensor& src = *sources[i].second;
      torch::Tensor& dst = *targets[i].second;
      // The first call fixes which fields exist (an encoder reads only some).
      TORCH_CHECK(first || src.defined() == dst.defined(), "GraphedPolicy: ObsBatch.", name,
                  src.defined() ? " is given now but was not at the capture" : " is missing");
      if (!src.defined()) continue;
      TORCH_CHECK(src.device() == agent.device(), "GraphedPolicy: ObsBatch.", name, " is on ", src.device(),
                  ", the agent on ", agent.device());
      if (first) {
        dst = src.clone(at::MemoryFormat::Contiguous);
      } else {
        TORCH_CHECK(src.sizes() == dst.sizes() && src.scalar_type() == dst.scalar_type(), "GraphedPolicy: ObsBatch.",
                    name, " has shape ", src.sizes(), " and type ", src.scalar_type(), "; the captured graph reads ",
                    dst.sizes(), " of ", dst.scalar_type());
        dst.copy_(src);
      }
    }
    if (first) {
      check_obs_batch(obs, agent.kind(), agent.model_config());
      obs.tokens_per_observation = tokens_per_observation;
    }
  }

  torch::Tensor run(const ObsBatch& o) {
    take_input(o);
    if (capture.captured) {
      capture.graph.replay();
      return action;
    }
    torch::Tensor out = capture.run([&] { return agent.act(obs, /*deterministic=*/true); });
    if (capture.captured) action = out;
    return out;
  }
};

GraphedPolicy::GraphedPolicy(SacAgent& agent, int64_t tokens_per_observation, int warmup_calls) {
  const ModelConfig& c = agent.model_config();
  TORCH_CHECK(agent.device().is_cuda(), "GraphedPolicy: the agent is on ", agent.device(), ", not on CUDA");
  TORCH_CHECK(captures(agent), "GraphedPolicy: the ", encoder_kind_name(agent.kind()), " encoder packs its slots ",
              "(ModelConfig::pack_slots) with counts read on the host; a captured policy needs its dense path");
  TORCH_CHECK(tokens_per_observation >= 0 && tokens_per_observation <= c.M * c.K_cell, "GraphedPolicy: ",
              "tokens_per_observation = ", tokens_per_observation, ", expected 0 (every slot) or 1 .. ",
              c.M * c.K_cell, " (M x K_cell)");
  TORCH_CHECK(warmup_calls >= 1, "GraphedPolicy: warmup_calls = ", warmup_calls, ", at least 1");
  const int64_t tokens = tokens_per_observation > 0 ? tokens_per_observation : c.M * c.K_cell;
  m_impl = std::make_unique<Impl>(agent, tokens, warmup_calls);
}

torch::Tensor GraphedPolicy::act(const ObsBatch& obs) { return m_impl->run(obs); }

bool GraphedPolicy::captured() const { return m_impl->capture.captured; }

#else

struct GraphedPolicy::Impl {};

GraphedPolicy::GraphedPolicy(SacAgent&, int64_t, int) {
  TORCH_CHECK(false, "GraphedPolicy: hexnav was built against a LibTorch without CUDA, which has no CUDA graphs");
}

torch::Tensor GraphedPolicy::act(const ObsBatch&) { return {}; }

bool GraphedPolicy::captured() const { return false; }

#endif

// The agent's act() reads nothing on the host: HEX-PMA pools its tokens (the
// static ObsBatch says how many), the CNNs have no slots, and HEX-ATTN and
// TRANSFORMER take their dense path only with pack_slots off.
bool GraphedPolicy::captures(const SacAgent& agent) {
  const EncoderKind kind = agent.kind();
  return kind == EncoderKind::hex_pma || kind == EncoderKind::impala || kind == EncoderKind::impoola ||
         !agent.model_config().pack_slots;
}

GraphedPolicy::~GraphedPolicy() = default;

}  // namespace hexnav::learn
