#pragma once
// Data-parallel training over several processes (DESIGN section 5,
// "Multi-GPU"): one process per device, launched by torchrun or by
// `hexnav train --nproc N` (which sets the same environment variables),
// joined by a c10d store; gradients summed by one all-reduce of a flat
// buffer per optimiser, over NCCL on CUDA or Gloo on the CPU. c10d's headers
// stay in distributed.cpp: this header needs only LibTorch's tensor type.
//
// Faults: every rank runs a watchdog thread that writes a heartbeat to the
// store and watches the next rank's; a rank that dies, hangs (does not reach
// a collective the others wait in) or loses the store makes every other
// rank stop within DistributedOptions::timeout_seconds, with a message that
// names the rank. A rank that fails with an error tells the others why.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <torch/types.h>

#include "learn/launch.h"

namespace hexnav::learn {

// Where the collectives' time went (DistributedOptions::time_collectives).
struct CollectiveStats {
  int64_t all_reduces = 0;        // all_reduce_sum / all_reduce_max calls
  int64_t all_reduce_bytes = 0;   // bytes of the tensors they reduced (this rank's own buffers)
  double all_reduce_seconds = 0;  // wall time inside them, device synchronised (0 unless timed)
};

class ProcessGroupImpl;

// One process's membership of the group: the store, the watchdog and the
// backend's process group. Every rank calls the collectives in the same
// order. Every error is a hexnav::Error that starts with "rank R: ".
class ProcessGroup {
 public:
  // Connects to the store (rank 0 serves it, unless launch.agent_store) and
  // starts the watchdog; no device is touched yet, so a rank can learn the
  // run's settings (shared()) before it binds its GPU. Throws: the store not
  // reachable within the timeout (naming MASTER_ADDR:MASTER_PORT), its port
  // taken, c10d not built in.
  static std::unique_ptr<ProcessGroup> join(const LaunchInfo& launch, const DistributedOptions& options);
  ~ProcessGroup();  // tells the others this rank is done, stops the watchdog

  // Builds the backend's group for tensors on `device` (CUDA: this rank's
  // device, bound already): NCCL where options.backend is "nccl", or "auto"
  // on CUDA in a build with NCCL; Gloo otherwise, which reduces on the host
  // (CUDA tensors pass through a host copy). Waits for every rank: one that
  // never joins is named.
  void start_collectives(torch::Device device);

  // A value rank `root` shares through the store (root: `value` is it;
  // others: `value` is ignored and the root's comes back, waiting for it).
  std::string shared(const std::string& key, const std::string& value, int32_t root = 0);

  int32_t rank() const;
  int32_t world_size() const;
  const LaunchInfo& launch() const;
  const std::string& backend() const;  // "nccl" or "gloo" (empty before start_collectives)

  // In place, over every rank (after start_collectives). A rank that died
  // or hangs turns into an error naming it (or the watchdog stops this
  // process first, with the same message).
  void all_reduce_sum(torch::Tensor& tensor);           // float32, float64 or int64, any device
  void all_reduce_max(torch::Tensor& tensor);           // as all_reduce_sum, the maximum
  void broadcast(torch::Tensor& tensor, int32_t root);  // root's values everywhere (same shape on every rank)
  void broadcast_bytes(std::vector<uint8_t>& bytes, int32_t root);  // any length: the root's bytes
  void barrier();

  // Called by a rank that stops on an error of its own: the other ranks
  // stop too, with "rank R failed: what".
  void report_failure(const std::string& what);

  const CollectiveStats& stats() const;

 private:
  explicit ProcessGroup(std::unique_ptr<ProcessGroupImpl> impl);
  std::unique_ptr<ProcessGroupImpl> m_impl;
};

}  // namespace hexnav::learn
