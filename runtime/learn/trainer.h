#pragma once
// The training loop of DESIGN section 5 (`hexnav train`): B environments
// stepped by the simulator, compact transitions in a replay on the training
// device (their maps pinned in the env's map store), sampled batches whose
// observations the env rebuilds (observe_states), SAC updates at a replay
// ratio that holds at any B, the curriculum driving the resets, metrics,
// curves and checkpoints that resume the run exactly.
#include <cstdint>
#include <string>
#include <vector>

#include "env/config.h"
#include "learn/launch.h"
#include "learn/model_config.h"
#include "learn/train_config.h"

namespace hexnav::learn {

// A data-parallel launch (DESIGN section 5, "Multi-GPU"; launch.h). Without
// a launch the run is one process with no process group. With one, every
// setting of TrainConfig stays global: each of the W ranks steps envs / W
// environments, draws batch / W transitions per update from its replay
// shard of replay / W, and makes the same number of updates, so the replay
// ratio and Table 4 hold at any W (envs and batch must be multiples of W).
struct DataParallel {
  std::optional<LaunchInfo> launch;  // torchrun's variables (launch_from_environment)
  DistributedOptions options;
};

// What a finished run reports.
struct TrainResult {
  int64_t env_steps = 0;
  int64_t updates = 0;
  double wall_seconds = 0;
  double curriculum_mean = 0;
  double success_rate = 0;   // over the episodes of the last metrics interval
  std::string last_checkpoint;
  int32_t world_size = 1;   // processes that trained together
  std::string backend;      // "nccl" or "gloo" (data-parallel runs)
  bool stopped = false;     // a SIGINT or SIGTERM ended it early, after a checkpoint at env_steps
};

// A one-process training or resume stops at the first SIGINT or SIGTERM
// once the vector step in flight is done: it writes a checkpoint there and
// returns with `stopped` set; a second signal ends the process at once.
// (Data-parallel ranks keep the signals' default action: ranks stopping at
// different steps would wait on each other's collectives.)
// Trains from scratch into config.out (which must not hold a run yet). In a
// data-parallel launch every rank calls it with the same settings (rank 0's
// are compared with each rank's: a difference is an error naming it).
TrainResult train(const TrainConfig& config, const DataParallel& parallel = {});
// Continues the run in `run_dir` from its newest complete checkpoint, to
// `steps` environment steps in all (0: the configured number). A
// data-parallel run resumes at the world size it was trained with (else an
// error naming both); rank 0 chooses the checkpoint and shares the agent.
TrainResult resume(const std::string& run_dir, int64_t steps = 0, const DataParallel& parallel = {});

}  // namespace hexnav::learn
