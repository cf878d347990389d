#include "learn/distributed.h"

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <mutex>
#include <sstream>
#include <thread>

#include <torch/cuda.h>
#include <torch/torch.h>
#include <torch/version.h>

#include "core/error.h"

#if defined(HEXNAV_WITH_C10D)
#include <torch/csrc/distributed/c10d/PrefixStore.hpp>
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>
#if defined(HEXNAV_WITH_NCCL)
#include <torch/csrc/distributed/c10d/ProcessGroupNCCL.hpp>
#endif
#endif

namespace hexnav::learn {

bool distributed_available() {
#if defined(HEXNAV_WITH_C10D)
  return true;
#else
  return false;
#endif
}

bool nccl_available() {
#if defined(HEXNAV_WITH_NCCL)
  return true;
#else
  return false;
#endif
}

#if !defined(HEXNAV_WITH_C10D)

// A build without c10d: every data-parallel entry point explains itself.
namespace {
[[noreturn]] void no_c10d() {
  throw Error(
      "data-parallel training needs c10d, which this build lacks: LibTorch without USE_DISTRIBUTED / "
      "USE_C10D_GLOO, or no Gloo headers (Debian: apt-get install libgloo-dev), or -DHEXNAV_DISTRIBUTED=OFF");
}
}  // namespace
class ProcessGroupImpl {};
struct StoreServer::Impl {};
StoreServer::StoreServer(int32_t, int32_t, double) { no_c10d(); }
StoreServer::~StoreServer() = default;
int32_t StoreServer::port() const { return 0; }
ProcessGroup::ProcessGroup(std::unique_ptr<ProcessGroupImpl> impl) : m_impl(std::move(impl)) {}
ProcessGroup::~ProcessGroup() = default;
std::unique_ptr<ProcessGroup> ProcessGroup::join(const LaunchInfo&, const DistributedOptions&) { no_c10d(); }
void ProcessGroup::start_collectives(torch::Device) { no_c10d(); }
std::string ProcessGroup::shared(const std::string&, const std::string&, int32_t) { no_c10d(); }
int32_t ProcessGroup::rank() const { return 0; }
int32_t ProcessGroup::world_size() const { return 1; }
const LaunchInfo& ProcessGroup::launch() const { no_c10d(); }
const std::string& ProcessGroup::backend() const { no_c10d(); }
void ProcessGroup::all_reduce_sum(torch::Tensor&) { no_c10d(); }
void ProcessGroup::all_reduce_max(torch::Tensor&) { no_c10d(); }
void ProcessGroup::broadcast(torch::Tensor&, int32_t) { no_c10d(); }
void ProcessGroup::broadcast_bytes(std::vector<uint8_t>&, int32_t) { no_c10d(); }
void ProcessGroup::barrier() { no_c10d(); }
void ProcessGroup::report_failure(const std::string&) {}
const CollectiveStats& ProcessGroup::stats() const { no_c10d(); }

#else  // HEXNAV_WITH_C10D

namespace {

// 1.13's process groups derive from c10d::ProcessGroup, 2.x's from
// c10d::Backend (LEARNER-NOTES); the collectives have the same signatures.
#if TORCH_VERSION_MAJOR >= 2
using BackendGroup = c10d::Backend;
#else
using BackendGroup = c10d::ProcessGroup;
#endif

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

std::chrono::milliseconds milliseconds_of(double seconds) {
  return std::chrono::milliseconds(int64_t(seconds * 1000.0 + 0.5));
}

std::vector<uint8_t> bytes_of(const std::string& s) { return std::vector<uint8_t>(s.begin(), s.end()); }
std::string text_of(const std::vector<uint8_t>& b) { return std::string(b.begin(), b.end()); }

std::string fmt_seconds(double s) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f s", s);
  return buf;
}

bool is_loopback(const std::string& addr) {
  return addr == "localhost" || addr.rfind("127.", 0) == 0 || addr == "::1";
}

// The store every rank of this attempt shares; keys under "hexnav/<restart>/".
c10::intrusive_ptr<c10d::Store> connect_store(const LaunchInfo& l, bool serve, double timeout_seconds,
                                              const char* purpose) {
  c10d::TCPStoreOptions o;
  o.port = uint16_t(l.master_port);
  o.isServer = serve;
  if (serve) o.numWorkers = size_t(l.world_size);
  o.waitWorkers = false;
  o.timeout = milliseconds_of(timeout_seconds);
  c10::intrusive_ptr<c10d::Store> tcp;
  const std::string where = l.master_addr + ":" + std::to_string(l.master_port);
  try {
    tcp = c10::make_intrusive<c10d::TCPStore>(l.master_addr, o);
  } catch (const std::exception& e) {
    if (serve) {
      throw Error("rank 0: cannot serve the store on port " + std::to_string(l.master_port) +
                  " (MASTER_PORT): " + e.what() +
                  " (is the port taken? under torchrun its agent serves the store: TORCHELASTIC_USE_AGENT_STORE=True)");
    }
    throw Error("rank " + std::to_string(l.rank) + ": cannot reach the store at " + where +
                " (MASTER_ADDR:MASTER_PORT) within " + fmt_seconds(timeout_seconds) + " for its " + purpose + ": " +
                (l.agent_store ? "the launcher that serves it" : "rank 0, which serves it,") +
                " is not running there, or the address is wrong (" + e.what() + ")");
  }
  return c10::make_intrusive<c10d::PrefixStore>("hexnav/" + std::to_string(l.restart_count), tcp);
}

}  // namespace

// ------------------------------------------------------------- store server

struct StoreServer::Impl {
  c10::intrusive_ptr<c10d::TCPStore> store;
};

StoreServer::StoreServer(int32_t port, int32_t world_size, double timeout_seconds) : m_impl(new Impl) {
  c10d::TCPStoreOptions o;
  o.port = uint16_t(port);
  o.isServer = true;
  o.numWorkers = size_t(world_size);
  o.waitWorkers = false;
  o.timeout = milliseconds_of(timeout_seconds);
  try {
    m_impl->store = c10::make_intrusive<c10d::TCPStore>("127.0.0.1", o);
  } catch (const std::exception& e) {
    throw Error("--nproc: cannot serve the store on 127.0.0.1:" + std::to_string(port) + ": " + e.what());
  }
}

StoreServer::~StoreServer() = default;

int32_t StoreServer::port() const { return int32_t(m_impl->store->getPort()); }

// ------------------------------------------------------------- watchdog

// Heartbeats and the failure report, through a store connection of its own
// (the main thread's store is the process group's).
//   hb/<r>   "<beat> <collectives entered>", rewritten every tick by rank r
//   done/<r> rank r left cleanly
//   failed   why the run stops (the first report names the rank at fault)
class Watchdog {
 public:
  Watchdog(const LaunchInfo& l, double timeout_seconds, c10::intrusive_ptr<c10d::Store> store)
      : m_launch(l), m_timeout(timeout_seconds), m_store(std::move(store)),
        m_tick(std::min(1.0, std::max(0.05, timeout_seconds / 10.0))) {
    m_store->set(heartbeat_key(l.rank), bytes_of("0 0"));
    m_thread = std::thread([this] { loop(); });
  }

  ~Watchdog() { stop(); }

  void stop() {
    {
      std::lock_guard<std::mutex> lock(m_mutex);
      m_quit = true;
    }
    m_wake.notify_all();
    if (m_thread.joinable()) m_thread.join();
  }

  double tick() const { return m_tick; }

  // The main thread enters / leaves collective number `seq`.
  void enter(int64_t seq, const char* what) {
    std::lock_guard<std::mutex> lock(m_mutex);
    m_seq = seq;
    m_what = what;
    m_entered = Clock::now();
    m_inside = true;
  }
  void leave() {
    std::lock_guard<std::mutex> lock(m_mutex);
    m_inside = false;
  }

  // Claims the right to stop the process; false if another path has it.
  bool claim_stop() { return !m_stopping.exchange(true); }
  bool stopping() const { return m_stopping.load(); }

  // Stops this process from the watchdog thread.
  [[noreturn]] void stop_process(const std::string& why) {
    std::fprintf(stderr, "\nhexnav: error: rank %d: stopping: %s\n", m_launch.rank, why.c_str());
    std::fflush(stderr);
    std::fflush(stdout);
    std::_Exit(1);
  }

  static std::string heartbeat_key(int32_t r) { return "hb/" + std::to_string(r); }
  static std::string done_key(int32_t r) { return "done/" + std::to_string(r); }
  static std::string ack_key(int32_t r) { return "ack/" + std::to_string(r); }

 private:
  void loop() {
    const int32_t W = m_launch.world_size, r = m_launch.rank;
    const int32_t peer = (r + 1) % W;
    std::string peer_value;
    Clock::time_point peer_changed = Clock::now();
    bool peer_done = false;
    int64_t beat = 0;
    double store_down_since = -1;
    const Clock::time_point started = Clock::now();
    for (;;) {
      {
        std::unique_lock<std::mutex> lock(m_mutex);
        m_wake.wait_for(lock, std::chrono::duration<double>(m_tick), [this] { return m_quit; });
        if (m_quit) return;
      }
      int64_t seq;
      bool inside;
      std::string what;
      Clock::time_point entered;
      {
        std::lock_guard<std::mutex> lock(m_mutex);
        if (m_quit) return;
        seq = m_seq;
        inside = m_inside;
        what = m_what;
        entered = m_entered;
      }
      if (m_stopping.load()) continue;  // the main thread is on its way out
      try {
        m_store->set(heartbeat_key(r), bytes_of(std::to_string(++beat) + " " + std::to_string(seq)));
        store_down_since = -1;
        if (m_store->check({"failed"})) {
          const std::string why = text_of(m_store->get("failed"));
          if (claim_stop()) {
            m_store->set(ack_key(r), bytes_of("1"));  // the store's server may wait for it
            stop_process(why);
          }
          continue;
        }
        if (W > 1 && !peer_done) {
          if (m_store->check({done_key(peer)})) {
            peer_done = true;
          } else {
            const std::string v = m_store->check({heartbeat_key(peer)}) ? text_of(m_store->get(heartbeat_key(peer))) : "";
            if (v != peer_value) {
              peer_value = v;
              peer_changed = Clock::now();
            } else if (seconds_since(peer_changed) > m_timeout) {
              const std::string why =
                  peer_value.empty()
                      ? "rank " + std::to_string(peer) + " never joined: no heartbeat within " +
                            fmt_seconds(seconds_since(started)) + " (is it started, with the same MASTER_ADDR:MASTER_PORT " +
                            m_launch.master_addr + ":" + std::to_string(m_launch.master_port) + " and WORLD_SIZE " +
                            std::to_string(W) + "?)"
                      : "rank " + std::to_string(peer) + " stopped answering: no heartbeat for " +
                            fmt_seconds(seconds_since(peer_changed)) + " (it died, is stopped, or its host is unreachable)";
              report_and_stop(why);
            }
          }
        }
        if (inside && seconds_since(entered) > m_timeout) {
          // Who has not reached the collective this rank waits in?
          std::string laggards;
          for (int32_t q = 0; q < W; ++q) {
            if (q == r || m_store->check({done_key(q)})) continue;
            int64_t their_seq = -1;
            if (m_store->check({heartbeat_key(q)})) {
              std::istringstream in(text_of(m_store->get(heartbeat_key(q))));
              int64_t b = 0;
              in >> b >> their_seq;
            }
            if (their_seq < seq) {
              laggards += (laggards.empty() ? "rank " : ", rank ") + std::to_string(q) + " (at collective #" +
                          std::to_string(their_seq) + ")";
            }
          }
          const std::string why =
              laggards.empty()
                  ? "collective #" + std::to_string(seq) + " (" + what + ") has not finished within " +
                        fmt_seconds(m_timeout) + " though every rank reached it (the backend hangs)"
                  : laggards + " hangs: it has not reached collective #" + std::to_string(seq) + " (" + what +
                        ") that rank " + std::to_string(r) + " has waited in for " +
                        fmt_seconds(seconds_since(entered));
          report_and_stop(why);
        }
      } catch (const std::exception& e) {
        // The store is gone: its server (rank 0 or the launcher) died.
        const double now = seconds_since(started);
        if (store_down_since < 0) store_down_since = now;
        if (now - store_down_since > std::min(m_timeout, 3.0 * m_tick + 1.0) && claim_stop()) {
          stop_process(store_gone_message(m_launch) + " (" + e.what() + ")");
        }
      }
    }
  }

  void report_and_stop(const std::string& why) {
    if (!claim_stop()) return;
    try {
      m_store->set("failed", bytes_of(why + " [seen by rank " + std::to_string(m_launch.rank) + "]"));
    } catch (const std::exception&) {
    }
    stop_process(why);
  }

 public:
  static std::string store_gone_message(const LaunchInfo& l) {
    return "the store at " + l.master_addr + ":" + std::to_string(l.master_port) + " stopped answering: " +
           (l.agent_store ? "the launcher that serves it died" : "rank 0, which serves it, died") +
           ", or its host is unreachable";
  }

 private:
  LaunchInfo m_launch;
  double m_timeout;
  c10::intrusive_ptr<c10d::Store> m_store;
  double m_tick;
  std::thread m_thread;
  std::mutex m_mutex;
  std::condition_variable m_wake;
  bool m_quit = false;
  int64_t m_seq = 0;
  std::string m_what;
  Clock::time_point m_entered;
  bool m_inside = false;
  std::atomic<bool> m_stopping{false};
};

// ------------------------------------------------------------- the group

class ProcessGroupImpl {
 public:
  LaunchInfo launch;
  DistributedOptions options;
  std::string backend_name;
  torch::Device comm_device{torch::kCPU};  // where the backend reduces
  torch::Device data_device{torch::kCPU};  // the trainer's device (timing synchronises it)
  c10::intrusive_ptr<c10d::Store> store;   // prefixed; the process group's and the main thread's
  c10::intrusive_ptr<BackendGroup> group;
  std::unique_ptr<Watchdog> watchdog;
  int64_t seq = 0;
  CollectiveStats stats;

  std::string prefix() const { return "rank " + std::to_string(launch.rank) + ": "; }

  // A rank that serves the store and stops after writing `failed` stays a
  // little, until the others have read it (their watchdogs acknowledge), so
  // that they report the cause rather than a store that went away.
  void linger_for_acknowledgements() {
    if (launch.rank != 0 || launch.agent_store || launch.world_size < 2) return;
    std::vector<std::string> keys;
    for (int32_t q = 1; q < launch.world_size; ++q) keys.push_back(Watchdog::ack_key(q));
    const double limit = std::min(options.timeout_seconds, 3.0 * watchdog->tick() + 2.0);
    const Clock::time_point start = Clock::now();
    try {
      while (seconds_since(start) < limit) {
        bool all = true;
        for (const std::string& k : keys) all = all && store->check({k});
        if (all) return;
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
    } catch (const std::exception&) {
    }
  }

  // After a collective failed: who is at fault? Waits for a report or a
  // silent heartbeat for a short while (a killed rank's heartbeat stops at
  // once; Gloo's error comes as its sockets close).
  std::string diagnose() {
    const Clock::time_point start = Clock::now();
    std::map<int32_t, std::pair<std::string, Clock::time_point>> seen;
    const double stale = std::max(2.0, 3.0 * watchdog->tick());
    const double limit = std::min(options.timeout_seconds, stale + 10.0);
    int store_failures = 0;
    while (seconds_since(start) < limit) {
      try {
        if (store->check({"failed"})) {
          store->set(Watchdog::ack_key(launch.rank), bytes_of("1"));
          return text_of(store->get("failed"));
        }
        for (int32_t q = 0; q < launch.world_size; ++q) {
          if (q == launch.rank || store->check({Watchdog::done_key(q)})) continue;
          const std::string v =
              store->check({Watchdog::heartbeat_key(q)}) ? text_of(store->get(Watchdog::heartbeat_key(q))) : "";
          auto it = seen.find(q);
          if (it == seen.end() || it->second.first != v) {
            seen[q] = {v, Clock::now()};
          } else if (seconds_since(it->second.second) > stale) {
            return "rank " + std::to_string(q) + " stopped answering: no heartbeat for " +
                   fmt_seconds(seconds_since(it->second.second)) + " (it died, is stopped, or its host is unreachable)";
          }
        }
      } catch (const std::exception&) {
        if (++store_failures >= 2) return Watchdog::store_gone_message(launch);
      }
      std::this_thread::sleep_for(std::chrono::duration<double>(watchdog->tick()));
    }
    return "no rank could be blamed: every heartbeat still runs";
  }

  [[noreturn]] void fail_collective(const std::string& what, int64_t n, const std::string& error) {
    const bool mine = watchdog->claim_stop();
    std::string why = diagnose();
    if (mine && why.find("[seen by rank") == std::string::npos) {
      try {
        store->set("failed", bytes_of(why + " [seen by rank " + std::to_string(launch.rank) + "]"));
      } catch (const std::exception&) {
      }
      linger_for_acknowledgements();
    }
    throw Error(prefix() + what + " #" + std::to_string(n) + " failed: " + why + " (" + backend_name + ": " + error +
                ")");
  }

  template <class Start>
  void run(const char* what, Start start) {
    if (!group) throw Error(prefix() + what + " before the process group's collectives were started");
    const int64_t n = ++seq;
    watchdog->enter(n, what);
    try {
      auto work = start();
      work->wait();
    } catch (const std::exception& e) {
      watchdog->leave();
      fail_collective(what, n, e.what());
    }
    watchdog->leave();
  }

  void synchronize_for_timing() {
    if (data_device.is_cuda()) torch::cuda::synchronize();
  }

  // counted: into stats (a barrier is not)
  void all_reduce(torch::Tensor& t, c10d::ReduceOp op, const char* what, bool counted = true) {
    const bool timed = counted && options.time_collectives;
    Clock::time_point t0;
    if (timed) {
      synchronize_for_timing();
      t0 = Clock::now();
    }
    const bool in_place = t.device() == comm_device && t.is_contiguous();
    torch::Tensor buffer = in_place ? t : t.contiguous().to(comm_device);
    std::vector<at::Tensor> tensors{buffer};
    c10d::AllreduceOptions o;
    o.reduceOp = op;
    run(what, [&] { return group->allreduce(tensors, o); });
    if (!in_place) t.copy_(buffer);
    if (!counted) return;
    ++stats.all_reduces;
    stats.all_reduce_bytes += t.numel() * int64_t(t.element_size());
    if (timed) {
      synchronize_for_timing();
      stats.all_reduce_seconds += seconds_since(t0);
    }
  }
};

ProcessGroup::ProcessGroup(std::unique_ptr<ProcessGroupImpl> impl) : m_impl(std::move(impl)) {}

std::unique_ptr<ProcessGroup> ProcessGroup::join(const LaunchInfo& launch, const DistributedOptions& options) {
  validate(options);
  // A write to the socket of a rank that just died raises SIGPIPE, which
  // ends this process without a word; ignored, the write fails with EPIPE
  // and the failure names the rank (as Python, which ignores it, does).
  std::signal(SIGPIPE, SIG_IGN);
  auto impl = std::make_unique<ProcessGroupImpl>();
  impl->launch = launch;
  impl->options = options;
  const bool serve = launch.rank == 0 && !launch.agent_store;
  impl->store = connect_store(launch, serve, options.timeout_seconds, "process group");
  impl->watchdog = std::make_unique<Watchdog>(launch, options.timeout_seconds,
                                              connect_store(launch, false, options.timeout_seconds, "heartbeat"));
  return std::unique_ptr<ProcessGroup>(new ProcessGroup(std::move(impl)));
}

ProcessGroup::~ProcessGroup() {
  ProcessGroupImpl& g = *m_impl;
  const bool clean = !g.watchdog->stopping();
  try {
    if (clean) g.store->set(Watchdog::done_key(g.launch.rank), bytes_of("1"));
    // Rank 0 serves the store: it stays until every rank has left.
    if (clean && g.launch.rank == 0 && !g.launch.agent_store) {
      std::vector<std::string> keys;
      for (int32_t q = 0; q < g.launch.world_size; ++q) keys.push_back(Watchdog::done_key(q));
      g.store->wait(keys, milliseconds_of(g.options.timeout_seconds));
    }
  } catch (const std::exception&) {
  }
  g.watchdog->stop();
#if TORCH_VERSION_MAJOR >= 2 && defined(HEXNAV_WITH_NCCL)
  if (g.group && g.backend_name == "nccl") {
    try {
      static_cast<c10d::ProcessGroupNCCL*>(g.group.get())->shutdown();
    } catch (const std::exception&) {
    }
  }
#endif
}

void ProcessGroup::start_collectives(torch::Device device) {
  ProcessGroupImpl& g = *m_impl;
  const std::string& b = g.options.backend;
  const bool nccl = b == "nccl" || (b == "auto" && device.is_cuda() && nccl_available());
  if (nccl && !nccl_available()) {
    throw Error(g.prefix() + "backend nccl: this build has no NCCL (LibTorch without USE_C10D_NCCL, or nccl.h not " +
                "found at configure time: see the CMake message); --dist-backend gloo works on CUDA too");
  }
  if (nccl && !device.is_cuda()) throw Error(g.prefix() + "backend nccl needs device cuda (NCCL reduces on GPUs)");
  g.data_device = device;
  g.comm_device = nccl ? device : torch::Device(torch::kCPU);
  g.backend_name = nccl ? "nccl" : "gloo";
  auto pg_store = c10::make_intrusive<c10d::PrefixStore>("pg", g.store);
  try {
    if (nccl) {
#if defined(HEXNAV_WITH_NCCL)
      auto o = c10d::ProcessGroupNCCL::Options::create();
      o->timeout = milliseconds_of(g.options.timeout_seconds);
      g.group = c10::make_intrusive<c10d::ProcessGroupNCCL>(pg_store, g.launch.rank, g.launch.world_size, o);
#endif
    } else {
      auto o = c10d::ProcessGroupGloo::Options::create(milliseconds_of(g.options.timeout_seconds));
      const char* ifname = std::getenv("GLOO_SOCKET_IFNAME");
      if (ifname && *ifname) {
        o->devices.push_back(c10d::ProcessGroupGloo::createDeviceForInterface(ifname));
      } else if (is_loopback(g.launch.master_addr)) {
        o->devices.push_back(c10d::ProcessGroupGloo::createDeviceForHostname("127.0.0.1"));
      } else {
        o->devices.push_back(c10d::ProcessGroupGloo::createDefaultDevice());
      }
      o->threads = 1;
      g.group = c10::make_intrusive<c10d::ProcessGroupGloo>(pg_store, g.launch.rank, g.launch.world_size, o);
    }
  } catch (const std::exception& e) {
    g.watchdog->claim_stop();
    std::string missing;
    try {
      for (int32_t q = 0; q < g.launch.world_size; ++q) {
        if (!g.store->check({Watchdog::heartbeat_key(q)})) missing += (missing.empty() ? "" : ", ") + std::to_string(q);
      }
    } catch (const std::exception&) {
      missing = "?";
    }
    throw Error(g.prefix() + "cannot build the " + g.backend_name + " process group of " +
                std::to_string(g.launch.world_size) + " ranks" +
                (missing.empty() ? std::string() : " (ranks that never joined: " + missing + ")") + ": " + e.what());
  }
  barrier();  // every rank is connected
}

std::string ProcessGroup::shared(const std::string& key, const std::string& value, int32_t root) {
  ProcessGroupImpl& g = *m_impl;
  const std::string k = "shared/" + key;
  try {
    if (g.launch.rank == root) {
      g.store->set(k, bytes_of(value));
      return value;
    }
    g.store->wait({k}, milliseconds_of(g.options.timeout_seconds));
    return text_of(g.store->get(k));
  } catch (const std::exception& e) {
    throw Error(g.prefix() + "no " + key + " from rank " + std::to_string(root) + " within " +
                fmt_seconds(g.options.timeout_seconds) + ": " + e.what());
  }
}

int32_t ProcessGroup::rank() const { return m_impl->launch.rank; }
int32_t ProcessGroup::world_size() const { return m_impl->launch.world_size; }
const LaunchInfo& ProcessGroup::launch() const { return m_impl->launch; }
const std::string& ProcessGroup::backend() const { return m_impl->backend_name; }
const CollectiveStats& ProcessGroup::stats() const { return m_impl->stats; }

void ProcessGroup::all_reduce_sum(torch::Tensor& t) { m_impl->all_reduce(t, c10d::ReduceOp::SUM, "all-reduce"); }
void ProcessGroup::all_reduce_max(torch::Tensor& t) { m_impl->all_reduce(t, c10d::ReduceOp::MAX, "all-reduce"); }

void ProcessGroup::broadcast(torch::Tensor& t, int32_t root) {
  ProcessGroupImpl& g = *m_impl;
  const bool in_place = t.device() == g.comm_device && t.is_contiguous();
  torch::Tensor buffer = in_place ? t : t.contiguous().to(g.comm_device);
  std::vector<at::Tensor> tensors{buffer};
  c10d::BroadcastOptions o;
  o.rootRank = root;
  o.rootTensor = 0;
  g.run("broadcast", [&] { return g.group->broadcast(tensors, o); });
  if (!in_place) t.copy_(buffer);
}

void ProcessGroup::broadcast_bytes(std::vector<uint8_t>& bytes, int32_t root) {
  torch::Tensor size = torch::full({1}, int64_t(bytes.size()), torch::kInt64);
  broadcast(size, root);
  const int64_t n = size.item<int64_t>();
  torch::Tensor data = torch::empty({std::max<int64_t>(n, 1)}, torch::kUInt8);
  if (rank() == root && n > 0) std::memcpy(data.data_ptr<uint8_t>(), bytes.data(), size_t(n));
  broadcast(data, root);
  bytes.assign(data.data_ptr<uint8_t>(), data.data_ptr<uint8_t>() + n);
}

void ProcessGroup::barrier() {
  torch::Tensor one = torch::ones({1}, torch::kFloat32);
  m_impl->all_reduce(one, c10d::ReduceOp::SUM, "barrier", /*counted=*/false);
}

void ProcessGroup::report_failure(const std::string& what) {
  ProcessGroupImpl& g = *m_impl;
  if (!g.watchdog->claim_stop()) return;
  try {
    g.store->set("failed", bytes_of("rank " + std::to_string(g.launch.rank) + " failed: " + what));
  } catch (const std::exception&) {
  }
  g.linger_for_acknowledgements();
}

#endif  // HEXNAV_WITH_C10D

}  // namespace hexnav::learn
