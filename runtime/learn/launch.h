#pragma once
// How a data-parallel run is launched (DESIGN section 5, "Multi-GPU"):
// torchrun's environment variables, read and checked; `hexnav train --nproc
// N`'s own launcher on one host, which sets the same variables and serves
// the store as torchrun's agent does. Plain C++ (the store server's c10d
// code is in distributed.cpp).
#include <cstdint>
#include <cstdlib>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace hexnav::learn {

// Where this process sits in a data-parallel launch: torchrun's variables.
struct LaunchInfo {
  int32_t rank = 0;                       // RANK, in [0, world_size)
  int32_t world_size = 1;                 // WORLD_SIZE, in [1, kMaxWorldSize]
  int32_t local_rank = 0;                 // LOCAL_RANK: index on this host; on CUDA it binds device local_rank
  int32_t local_world_size = 1;           // LOCAL_WORLD_SIZE (default: world_size)
  std::string master_addr = "127.0.0.1";  // MASTER_ADDR: the host that serves the store
  int32_t master_port = 29500;            // MASTER_PORT, in [1, 65535]
  bool agent_store = false;               // TORCHELASTIC_USE_AGENT_STORE=True: the launcher serves the
                                          // store and every rank, rank 0 too, is a client
  int32_t restart_count = 0;              // TORCHELASTIC_RESTART_COUNT: the store keys are per attempt
};

// The largest world: EnvConfig::rank's range (each rank its own map stream).
constexpr int32_t kMaxWorldSize = 256;

// The launch read from the environment (`getenv` stands in for ::getenv in
// tests): nullopt where neither RANK nor WORLD_SIZE is set (one process, no
// process group). Throws hexnav::Error naming the variable, its value and
// the rule for anything malformed: RANK without WORLD_SIZE or the other way
// round, RANK outside [0, WORLD_SIZE), LOCAL_RANK outside
// [0, LOCAL_WORLD_SIZE), WORLD_SIZE outside [1, 256], no MASTER_ADDR or
// MASTER_PORT, a port outside [1, 65535], a flag that is not True/False.
std::optional<LaunchInfo> launch_from_environment(
    const std::function<const char*(const char*)>& getenv = [](const char* name) { return std::getenv(name); });

// Settings of the process group; not of the run (a resume may change them).
struct DistributedOptions {
  std::string backend = "auto";   // "auto" (NCCL on CUDA where built in, else Gloo), "nccl" or "gloo"
  double timeout_seconds = 300;   // a rank that dies or hangs stops the others within about this, seconds
  bool time_collectives = false;  // time each all-reduce (synchronises the device around it)
};

// Throws hexnav::Error for an unknown backend or a timeout that is not a
// finite number > 0.
void validate(const DistributedOptions& options);

// Whether this build has c10d with Gloo, and NCCL (CMake: HEXNAV_DISTRIBUTED).
bool distributed_available();
bool nccl_available();

// A c10d TCPStore server on this host, as torchrun's agent serves one:
// listens on `port` (0: a free port, see port()).
class StoreServer {
 public:
  StoreServer(int32_t port, int32_t world_size, double timeout_seconds);
  ~StoreServer();
  int32_t port() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> m_impl;
};

// `hexnav train --nproc N`: runs `argv` (argv[0] is replaced by this
// program's own path) as `nproc` processes on this host, with torchrun's
// variables (MASTER_ADDR 127.0.0.1, the port of a StoreServer served here,
// TORCHELASTIC_USE_AGENT_STORE=True). Children die with the launcher
// (PR_SET_PDEATHSIG); the first child that fails makes the launcher stop
// the others (SIGTERM, then SIGKILL after `grace_seconds`). SIGINT and
// SIGTERM to the launcher go to every child. Returns 0 when every rank
// exited 0; otherwise prints which ranks failed and how, and returns 1.
int launch_local_processes(int32_t nproc, const std::vector<std::string>& argv, double timeout_seconds,
                           double grace_seconds = 10.0);

}  // namespace hexnav::learn
