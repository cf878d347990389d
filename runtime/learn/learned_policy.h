#pragma once
// A trained run's policy for the evaluation protocol (DESIGN section 8) and
// its saliency (the paper's appendix E). Plain C++: the command line
// includes this header without LibTorch; learned_policy.cpp holds the
// networks.
#include <cstdint>
#include <memory>
#include <string>

#include "eval/episodes.h"
#include "eval/saliency_image.h"
#include "maps/map.h"

namespace hexnav::learn {

struct LearnedPolicyOptions {
  std::string run_dir;      // the training run's folder (config.json)
  std::string checkpoint;   // a checkpoint folder (checkpoints/step-N); empty: the run's newest complete one
  std::string device = "cpu";  // "cpu" or "cuda": where the actor runs (the evaluation env's device)
  // HEX sizes to observe with, other than those the run trained with (the
  // deployment-time truncation sweep of appendix D.3); <= 0: the run's.
  // HEX encoders only: their parameters do not depend on M or K_cell.
  int32_t M = 0, K_cell = 0;
};

// The checkpoint `options` name: the given folder, or the run's newest one
// whose manifest checks. Throws hexnav::Error naming the run or folder.
std::string resolve_checkpoint(const std::string& run_dir, const std::string& checkpoint);

// The run's actor at the checkpoint, acting with its mean action
// (tanh of the Gaussian mean) on the observation kind and sizes it was
// trained with (or options.M, K_cell). Throws hexnav::Error where the run
// folder is unusable, the checkpoint is damaged or is not one of an agent of
// this run's encoder and size, or M / K_cell are given for a non-HEX encoder.
std::unique_ptr<eval::Policy> load_learned_policy(const LearnedPolicyOptions& options);

// The saliency of one observation (agent at `agent`, goal `goal` on `map`),
// on the CPU: the gradient of the actor's log-probability of its mean action
// (the squashed Gaussian's log-density at zero noise, with the tanh
// correction, as the SAC sampler computes it) with respect to every
// triangle feature, |.| summed over the 12 features per triangle and over
// the triangles per cell. HEX and TRIS encoders (the raster ones are an
// error naming the encoder).
eval::Saliency policy_saliency(const LearnedPolicyOptions& options, const Map& map, Vec2 agent, Vec2 goal);

}  // namespace hexnav::learn
