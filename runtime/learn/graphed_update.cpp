#include "learn/graphed_update.h"

#include <vector>

#if defined(HEXNAV_TORCH_CUDA)
#include "learn/graph_capture.h"
#endif

namespace hexnav::learn {

#if defined(HEXNAV_TORCH_CUDA)

namespace {

// Every tensor of an update's inputs, in one fixed order.
std::vector<torch::Tensor*> inputs_of(Batch& b, UpdateNoise& n) {
  std::vector<torch::Tensor*> out;
  for (ObsBatch* o : {&b.obs, &b.next_obs})
    for (torch::Tensor* t : {&o->E, &o->tri_mask, &o->centers, &o->cell_mask, &o->T, &o->mask, &o->global, &o->local,
                             &o->nav})
      out.push_back(t);
  for (torch::Tensor* t : {&b.action, &b.reward, &b.terminated, &b.discount, &n.next, &n.actor, &n.temperature})
    out.push_back(t);
  return out;
}

const char* const kInputNames[] = {
    "obs.E",      "obs.tri_mask",      "obs.centers", "obs.cell_mask", "obs.T",      "obs.mask",
    "obs.global", "obs.local",         "obs.nav",     "next_obs.E",    "next_obs.tri_mask", "next_obs.centers",
    "next_obs.cell_mask", "next_obs.T", "next_obs.mask", "next_obs.global", "next_obs.local", "next_obs.nav",
    "action",     "reward",            "terminated",  "discount",      "noise.next", "noise.actor",
    "noise.temperature"};

}  // namespace

struct GraphedUpdate::Impl {
  SacAgent& agent;
  GraphCapture capture;
  Batch batch;        // the graph's static inputs
  UpdateNoise noise;
  UpdateStats stats;  // the graph's static outputs

  Impl(SacAgent& a, int warmups) : agent(a), capture(a.device(), warmups) {}

  // The static inputs: allocated by the first call, overwritten in place after.
  void take_inputs(const Batch& b, const UpdateNoise& n) {
    Batch in_batch = b;
    UpdateNoise in_noise = n;
    const std::vector<torch::Tensor*> from = inputs_of(in_batch, in_noise), to = inputs_of(batch, noise);
    const bool first = !batch.action.defined();
    for (size_t i = 0; i < from.size(); ++i) {
      const torch::Tensor& src = *from[i];
      torch::Tensor& dst = *to[i];
      // The first call fixes which inputs exist (an encoder reads only some).
      TORCH_CHECK(first || src.defined() == dst.defined(), "GraphedUpdate: ", kInputNames[i],
                  src.defined() ? " is given now but was not at the capture" : " is missing");
      if (!src.defined()) continue;
      TORCH_CHECK(src.device() == agent.device(), "GraphedUpdate: ", kInputNames[i], " is on ", src.device(),
                  ", the agent on ", agent.device());
      if (first) {
        dst = src.clone(at::MemoryFormat::Contiguous);
      } else {
        TORCH_CHECK(src.sizes() == dst.sizes() && src.scalar_type() == dst.scalar_type(), "GraphedUpdate: ",
                    kInputNames[i], " has shape ", src.sizes(), " and type ", src.scalar_type(), "; the captured graph ",
                    "reads ", dst.sizes(), " of ", dst.scalar_type());
        dst.copy_(src);
      }
    }
  }

  UpdateStats run(const Batch& b, const UpdateNoise& n) {
    take_inputs(b, n);
    if (capture.captured) {
      capture.graph.replay();
      return stats;
    }
    UpdateStats out = capture.run([&] { return agent.update(batch, noise); });
    if (capture.captured) stats = out;
    return out;
  }
};

bool cuda_graphs_built() { return true; }

GraphedUpdate::GraphedUpdate(SacAgent& agent, int warmup_updates) {
  TORCH_CHECK(agent.device().is_cuda(), "GraphedUpdate: the agent is on ", agent.device(), ", not on CUDA");
  TORCH_CHECK(!agent.model_config().pack_slots || agent.pools_tokens(), "GraphedUpdate: the agent packs its ",
              "slots (ModelConfig::pack_slots) with counts read on the host; a captured update needs the dense ",
              "encoders, or HEX-PMA with a fixed token pool (ModelConfig::update_token_capacity > 0)");
  TORCH_CHECK(warmup_updates >= 1, "GraphedUpdate: warmup_updates = ", warmup_updates, ", at least 1");
  m_impl = std::make_unique<Impl>(agent, warmup_updates);
}

UpdateStats GraphedUpdate::update(const Batch& batch, const UpdateNoise& noise) { return m_impl->run(batch, noise); }

bool GraphedUpdate::captured() const { return m_impl->capture.captured; }

#else

struct GraphedUpdate::Impl {};

bool cuda_graphs_built() { return false; }

GraphedUpdate::GraphedUpdate(SacAgent&, int) {
  TORCH_CHECK(false, "GraphedUpdate: hexnav was built against a LibTorch without CUDA, which has no CUDA graphs");
}

UpdateStats GraphedUpdate::update(const Batch&, const UpdateNoise&) { return {}; }

bool GraphedUpdate::captured() const { return false; }

#endif

GraphedUpdate::~GraphedUpdate() = default;

}  // namespace hexnav::learn
