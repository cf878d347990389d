// Data-parallel training (DESIGN section 5, "Multi-GPU"): torchrun's
// variables, Gloo ranks that stay identical and match one process averaging
// the same gradient batches, a data-parallel run that resumes bit for bit,
// two "hosts" on 127.0.0.1, a killed rank that stops the others, and no
// process left behind. Every rank is a process that the test starts itself
// (this binary in a child mode, or the hexnav program), on free ports, and
// every wait has a deadline.
//
// On the GPU machine the same cases run on CUDA with
//   HEXNAV_TEST_DIST_DEVICE=cuda HEXNAV_TEST_DIST_BACKEND=nccl HEXNAV_TEST_DIST_WORLD=1
//   HEXNAV_TEST_DIST_DEVICE=cuda HEXNAV_TEST_DIST_BACKEND=gloo HEXNAV_TEST_DIST_WORLD=2
// (defaults: cpu, gloo, 2). On CUDA the comparisons with the one-process
// reference hold within a tolerance (GPU reductions need not round alike in
// two processes) and the trainer runs are checked for their structure only.
#include "learn_test_util.h"

#include <netinet/in.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <condition_variable>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>
#include <thread>

#include "core/error.h"
#include "env/batch_env.h"
#include "learn/checkpoint_files.h"
#include "learn/distributed.h"
#include "learn/trainer.h"
#include "tensors/torch_tensors.h"

extern char** environ;

using namespace hexnav;
using namespace hexnav::learn;
namespace fs = std::filesystem;

using hexnav::learn::test::metrics_without_timing;
using hexnav::learn::test::read_text;
using hexnav::learn::test::remove_folder;

namespace {

std::string env_or(const char* name, const std::string& fallback) {
  const char* v = std::getenv(name);
  return v && *v ? std::string(v) : fallback;
}
std::string test_device() { return env_or("HEXNAV_TEST_DIST_DEVICE", "cpu"); }
std::string test_backend() { return env_or("HEXNAV_TEST_DIST_BACKEND", "gloo"); }
int test_world() { return std::atoi(env_or("HEXNAV_TEST_DIST_WORLD", "2").c_str()); }
bool exact() { return test_device() == "cpu"; }

bool device_answers() {
  if (test_device() != "cuda") return true;
  if (torch::cuda::is_available()) return true;
  WARN("HEXNAV_TEST_DIST_DEVICE=cuda but no CUDA device answers: skipped");
  return false;
}

std::string fresh_dir(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("hexnav-dist-test-" + name + "-" + std::to_string(::getpid()));
  remove_folder(p);
  return p.string();
}


// A port nothing listens on now (the kernel's choice for port 0).
int free_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  REQUIRE(fd >= 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  REQUIRE(::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0);
  socklen_t n = sizeof a;
  REQUIRE(::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &n) == 0);
  ::close(fd);
  return ntohs(a.sin_port);
}

// The variables a multi-node launcher sets for global rank `rank` of
// `world`, one rank per "host" (LOCAL_RANK 0 each), rank 0 serving the store.
std::map<std::string, std::string> host_variables(int rank, int world, int port) {
  return {{"RANK", std::to_string(rank)},        {"WORLD_SIZE", std::to_string(world)},
          {"LOCAL_RANK", "0"},                   {"LOCAL_WORLD_SIZE", "1"},
          {"GROUP_RANK", std::to_string(rank)},  {"MASTER_ADDR", "127.0.0.1"},
          {"MASTER_PORT", std::to_string(port)}, {"TORCHELASTIC_USE_AGENT_STORE", ""}};
}

// Starts `argv` with this environment plus `vars` (an empty value removes
// one), stdout and stderr into `log`.
pid_t spawn(const std::vector<std::string>& argv, const std::map<std::string, std::string>& vars,
            const std::string& log) {
  std::vector<std::string> env;
  for (char** e = environ; *e; ++e) {
    const std::string kv = *e;
    const std::string key = kv.substr(0, kv.find('='));
    if (!vars.count(key) && key != "RANK" && key != "WORLD_SIZE" && key != "MASTER_PORT") env.push_back(kv);
  }
  for (const auto& [k, v] : vars) {
    if (!v.empty()) env.push_back(k + "=" + v);
  }
  std::vector<char*> a, e;
  std::vector<std::string> args = argv;
  for (std::string& s : args) a.push_back(s.data());
  a.push_back(nullptr);
  for (std::string& s : env) e.push_back(s.data());
  e.push_back(nullptr);
  const pid_t pid = ::fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    ::freopen(log.c_str(), "w", stdout);
    ::dup2(::fileno(stdout), 2);
    ::execve(a[0], a.data(), e.data());
    ::_exit(127);
  }
  return pid;
}

// Waits for `pid` at most `seconds`; a process still running then is
// killed (the test fails, it never hangs). Returns the wait status.
int wait_for(pid_t pid, double seconds, double* took = nullptr) {
  const auto start = std::chrono::steady_clock::now();
  for (;;) {
    int status = 0;
    const pid_t r = ::waitpid(pid, &status, WNOHANG);
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (r == pid) {
      if (took) *took = elapsed;
      return status;
    }
    if (elapsed > seconds) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      FAIL("process " << pid << " still ran after " << seconds << " s: killed");
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

bool exited_ok(int status) { return WIFEXITED(status) && WEXITSTATUS(status) == 0; }

std::string self_path() { return fs::read_symlink("/proc/self/exe").string(); }

// ------------------------------------------------------------- agent level

constexpr int kUpdates = 50;
constexpr int64_t kRows = 8;  // transitions per rank and update

// The batch rank `rank` trains on at update `k` (its own seed, so the
// reference can rebuild it).
Batch rank_batch(int rank, int k, const ModelConfig& c, torch::Device device) {
  torch::manual_seed(uint64_t(7919 * (k + 1) + rank));
  Batch b;
  b.obs = test::random_obs(EncoderKind::hex_pma, c, kRows);
  b.next_obs = test::random_obs(EncoderKind::hex_pma, c, kRows);
  b.action = torch::rand({kRows, c.action_dim}) * 2.0 - 1.0;
  b.reward = torch::randn({kRows});
  b.terminated = (torch::rand({kRows}) < 0.3).to(torch::kFloat32);
  b.discount = torch::tensor(0.98);
  for (torch::Tensor* t : {&b.obs.E, &b.obs.tri_mask, &b.obs.centers, &b.obs.cell_mask, &b.obs.nav, &b.next_obs.E,
                           &b.next_obs.tri_mask, &b.next_obs.centers, &b.next_obs.cell_mask, &b.next_obs.nav,
                           &b.action, &b.reward, &b.terminated}) {
    *t = t->to(device);
  }
  return b;
}

std::unique_ptr<SacAgent> make_agent(int rank, torch::Device device) {
  torch::manual_seed(0);
  SacConfig sac;
  sac.seed = uint64_t(100 + rank);
  return std::make_unique<SacAgent>(EncoderKind::hex_pma, model_config(ModelSize::small), sac, device);
}

std::vector<torch::Tensor> agent_state(SacAgent& agent) {
  std::vector<torch::Tensor> out;
  for (auto* m : {static_cast<torch::nn::Module*>(agent.actor().get()),
                  static_cast<torch::nn::Module*>(agent.critic().get()),
                  static_cast<torch::nn::Module*>(agent.target_critic().get())}) {
    for (auto& p : m->parameters()) out.push_back(p.detach().cpu().clone());
  }
  out.push_back(agent.log_alpha().detach().cpu().clone());
  return out;
}

// One process's stand-in for the all-reduce: W threads, one agent each,
// meet at every reduction; their gradients are summed in rank order and
// divided by W.
class ThreadAverage {
 public:
  explicit ThreadAverage(int world) : m_world(world), m_slots(size_t(world)) {}

  void reduce(int rank, torch::Tensor& g) {
    std::unique_lock<std::mutex> lock(m_mutex);
    const int64_t generation = m_generation;
    m_slots[size_t(rank)] = g;
    if (++m_arrived == m_world) {
      m_sum = m_slots[0].clone();
      for (int r = 1; r < m_world; ++r) m_sum += m_slots[size_t(r)];
      m_arrived = 0;
      ++m_generation;
      m_cv.notify_all();
    } else {
      m_cv.wait(lock, [&] { return m_generation != generation; });
    }
    g.copy_(m_sum);
    if (m_world > 1) g.div_(double(m_world));
  }

 private:
  int m_world;
  std::vector<torch::Tensor> m_slots;
  torch::Tensor m_sum;
  int m_arrived = 0;
  int64_t m_generation = 0;
  std::mutex m_mutex;
  std::condition_variable m_cv;
};

}  // namespace

TEST_CASE("torchrun's variables give the launch, and a bad one is an error naming it", "[learn][dist]") {
  using Vars = std::map<std::string, std::string>;
  auto launch = [](const Vars& v) {
    return launch_from_environment([&v](const char* name) -> const char* {
      auto it = v.find(name);
      return it == v.end() ? nullptr : it->second.c_str();
    });
  };
  CHECK_FALSE(launch({}).has_value());
  const Vars torchrun = {{"RANK", "3"},        {"WORLD_SIZE", "8"},           {"LOCAL_RANK", "1"},
                         {"LOCAL_WORLD_SIZE", "2"}, {"MASTER_ADDR", "node0"},  {"MASTER_PORT", "29500"},
                         {"TORCHELASTIC_USE_AGENT_STORE", "True"}, {"TORCHELASTIC_RESTART_COUNT", "2"}};
  const auto l = launch(torchrun);
  REQUIRE(l.has_value());
  CHECK(l->rank == 3);
  CHECK(l->world_size == 8);
  CHECK(l->local_rank == 1);
  CHECK(l->local_world_size == 2);
  CHECK(l->master_addr == "node0");
  CHECK(l->master_port == 29500);
  CHECK(l->agent_store);
  CHECK(l->restart_count == 2);
  auto with = [&](const std::string& k, const std::string& v) {
    Vars x = torchrun;
    if (v.empty()) x.erase(k); else x[k] = v;
    return x;
  };
  CHECK_THROWS_WITH(launch(with("RANK", "8")), Catch::Contains("RANK = 8") && Catch::Contains("out of range"));
  CHECK_THROWS_WITH(launch(with("RANK", "-1")), Catch::Contains("RANK"));
  CHECK_THROWS_WITH(launch(with("RANK", "x")), Catch::Contains("RANK = \"x\" is not an integer"));
  CHECK_THROWS_WITH(launch(with("WORLD_SIZE", "")), Catch::Contains("WORLD_SIZE is not"));
  CHECK_THROWS_WITH(launch(with("WORLD_SIZE", "300")), Catch::Contains("WORLD_SIZE = 300"));
  CHECK_THROWS_WITH(launch(with("LOCAL_RANK", "2")), Catch::Contains("LOCAL_RANK = 2"));
  CHECK_THROWS_WITH(launch(with("MASTER_PORT", "70000")), Catch::Contains("MASTER_PORT = 70000"));
  CHECK_THROWS_WITH(launch(with("MASTER_ADDR", "")), Catch::Contains("MASTER_ADDR is not"));
  CHECK_THROWS_WITH(launch(with("TORCHELASTIC_USE_AGENT_STORE", "maybe")), Catch::Contains("TORCHELASTIC_USE_AGENT_STORE"));
  DistributedOptions o;
  o.backend = "mpi";
  CHECK_THROWS_WITH(validate(o), Catch::Contains("mpi"));
}

TEST_CASE("a rank's environments have their own reset streams, and rank 0's are a one-process run's", "[learn][dist]") {
  // the bounded regime: every rank draws from the same maps, so only the
  // streams keep two ranks' episodes apart
  EnvConfig c;
  c.num_envs = 16;
  c.seed = 3;
  c.regime = Regime::bounded;
  c.bounded_seeds = 4;
  c.budget = parse_budget("simple");
  c.obs = ObsKind::none;
  c.num_threads = 1;
  auto starts = [&](int32_t rank) {
    EnvConfig e = c;
    e.rank = rank;
    auto env = make_batch_env(e);
    const torch::Tensor x = as_tensors(*env).at("state/position").clone();
    return x;
  };
  const torch::Tensor one_process = starts(0);
  CHECK(torch::equal(one_process, starts(0)));
  const torch::Tensor rank1 = starts(1), rank2 = starts(2);
  CHECK(!torch::equal(one_process, rank1));
  CHECK(!torch::equal(rank1, rank2));
  EnvConfig big = c;
  big.rank = 1;
  big.num_envs = (1 << 24) + 1;
  CHECK_THROWS_WITH(validate_config(big), Catch::Contains("2^24"));
}

TEST_CASE("an unreachable master is an error naming MASTER_ADDR:MASTER_PORT", "[learn][dist]") {
  if (!distributed_available()) {
    WARN("no c10d in this build: skipped");
    return;
  }
  LaunchInfo l;
  l.rank = 1;
  l.world_size = 2;
  l.master_port = free_port();  // nothing listens there
  DistributedOptions o;
  o.timeout_seconds = 1.0;
  const auto start = std::chrono::steady_clock::now();
  CHECK_THROWS_WITH(ProcessGroup::join(l, o), Catch::Contains("rank 1: cannot reach the store at 127.0.0.1:" +
                                                              std::to_string(l.master_port)) &&
                                                  Catch::Contains("MASTER_ADDR:MASTER_PORT"));
  CHECK(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() < 20.0);
}

// The child mode of the next case: one rank (its launch in the variables),
// kUpdates updates on its own batches, its final parameters into a file.
TEST_CASE("data-parallel child: one rank of the agent test", "[.dist-child]") {
  const auto launch = launch_from_environment();
  if (!launch || !std::getenv("HEXNAV_TEST_DIST_OUT")) return;  // only as a child of the next case
  test::deterministic_setup(0);
  const torch::Device device = test_device() == "cuda" ? torch::Device(torch::kCUDA, 0) : torch::Device(torch::kCPU);
  DistributedOptions o;
  o.backend = test_backend();
  o.timeout_seconds = 30;
  auto pg = ProcessGroup::join(*launch, o);
  pg->start_collectives(device);
  const ModelConfig c = model_config(ModelSize::small);
  std::vector<Batch> batches;
  for (int k = 0; k < kUpdates; ++k) batches.push_back(rank_batch(launch->rank, k, c, device));
  auto agent = make_agent(launch->rank, device);
  // as the trainer does: rank 0's parameters, a target copy, the averaging reducer
  for (DeviceAdam* opt : {&agent->actor_optimizer(), &agent->critic_optimizer(), &agent->alpha_optimizer()}) {
    pg->broadcast(opt->flat_parameters(), 0);
  }
  ProcessGroup* group = pg.get();
  const double world = double(launch->world_size);
  agent->set_gradient_reducer([group, world](torch::Tensor& g) {
    group->all_reduce_sum(g);
    if (world > 1) g.div_(world);
  });
  for (int k = 0; k < kUpdates; ++k) agent->update(batches[size_t(k)]);
  torch::save(agent_state(*agent), env_or("HEXNAV_TEST_DIST_OUT", "/dev/null"));
  pg->barrier();
}

TEST_CASE("Gloo ranks stay identical after 50 updates, equal to one process averaging the same gradient batches",
          "[learn][dist]") {
  if (!distributed_available() || !device_answers()) return;
  const int world = test_world();
  const std::string dir = fresh_dir("agent");
  fs::create_directories(dir);
  const int port = free_port();
  std::vector<pid_t> pids;
  for (int r = 0; r < world; ++r) {
    auto vars = host_variables(r, world, port);
    vars["HEXNAV_TEST_DIST_OUT"] = dir + "/rank-" + std::to_string(r) + ".pt";
    pids.push_back(spawn({self_path(), "data-parallel child: one rank of the agent test"}, vars,
                         dir + "/rank-" + std::to_string(r) + ".log"));
  }
  for (int r = 0; r < world; ++r) {
    const int status = wait_for(pids[size_t(r)], 240);
    INFO("rank " << r << ":\n" << read_text(dir + "/rank-" + std::to_string(r) + ".log"));
    REQUIRE(exited_ok(status));
  }
  std::vector<std::vector<torch::Tensor>> ranks{size_t(world)};
  for (int r = 0; r < world; ++r) torch::load(ranks[size_t(r)], dir + "/rank-" + std::to_string(r) + ".pt");

  if (!exact() && world > 1) {
    // On CUDA every agent of one process draws its noise from the device's
    // one default generator: the threads' draws interleave, so no
    // one-process reference exists; the ranks' agreement is the test.
    for (int r = 1; r < world; ++r) {
      int64_t same = 0;
      for (size_t i = 0; i < ranks[0].size(); ++i) same += torch::equal(ranks[size_t(r)][i], ranks[0][i]);
      CHECK(same == int64_t(ranks[0].size()));
    }
    remove_folder(dir);
    return;
  }
  // the reference: one process, one thread and agent per rank, gradients averaged in memory
  test::deterministic_setup(0);
  const torch::Device device = test_device() == "cuda" ? torch::Device(torch::kCUDA, 0) : torch::Device(torch::kCPU);
  const ModelConfig c = model_config(ModelSize::small);
  std::vector<std::vector<Batch>> batches{size_t(world)};
  std::vector<std::unique_ptr<SacAgent>> agents;
  for (int r = 0; r < world; ++r) {
    for (int k = 0; k < kUpdates; ++k) batches[size_t(r)].push_back(rank_batch(r, k, c, device));
    agents.push_back(make_agent(r, device));
  }
  ThreadAverage average(world);
  std::vector<std::thread> threads;
  for (int r = 0; r < world; ++r) {
    agents[size_t(r)]->set_gradient_reducer([&average, r](torch::Tensor& g) { average.reduce(r, g); });
    threads.emplace_back([&, r] {
      at::set_num_threads(1);
      for (int k = 0; k < kUpdates; ++k) agents[size_t(r)]->update(batches[size_t(r)][size_t(k)]);
    });
  }
  for (auto& t : threads) t.join();
  const std::vector<torch::Tensor> reference = agent_state(*agents[0]);

  REQUIRE(ranks[0].size() == reference.size());
  const std::vector<torch::Tensor> initial = agent_state(*make_agent(0, device));
  int64_t moved = 0;
  for (size_t i = 0; i < reference.size(); ++i) moved += !torch::equal(reference[i], initial[i]);
  CHECK(moved > int64_t(reference.size()) / 2);  // the updates did change the agent
  for (int r = 0; r < world; ++r) {
    int64_t same_as_rank0 = 0, same_as_reference = 0;
    double worst = 0;
    for (size_t i = 0; i < reference.size(); ++i) {
      same_as_rank0 += torch::equal(ranks[size_t(r)][i], ranks[0][i]);
      same_as_reference += torch::equal(ranks[size_t(r)][i], reference[i]);
      worst = std::max(worst, test::max_abs_diff(ranks[size_t(r)][i], reference[i]));
    }
    INFO("rank " << r << ": largest difference from the reference " << worst);
    CHECK(same_as_rank0 == int64_t(reference.size()));  // replicas never drift apart, on any device
    if (exact()) {
      CHECK(same_as_reference == int64_t(reference.size()));  // bit for bit on the CPU
    } else {
      CHECK(worst < 1e-3);  // CUDA: two processes' reductions need not round alike
    }
  }
  remove_folder(dir);
}

// ------------------------------------------------------------- trainer level

namespace {

// A tiny run for `world` ranks (the trainer test's `tiny`, its envs and
// batch multiples of the world size).
std::string tiny_config(const std::string& path, const std::string& out, int64_t steps) {
  TrainConfig c = hexnav::learn::test::tiny_run(out);
  c.device = test_device();
  c.steps = steps;
  std::ofstream(path) << train_config_json(c);
  return path;
}

std::vector<std::string> train_args(const std::string& config) {
  return {HEXNAV_CLI, "train", "--config", config, "--dist-backend", test_backend(), "--dist-timeout", "20"};
}


// The checkpoint's parts without their clocks (the trainer part holds wall times).
std::map<std::string, std::vector<uint8_t>> comparable_parts(const std::string& checkpoint) {
  CheckpointBlobs b = read_checkpoint(checkpoint);
  b.erase("trainer");
  return b;
}

}  // namespace

TEST_CASE("a data-parallel run resumes bit for bit, and two hosts on 127.0.0.1 train as --nproc does",
          "[learn][dist][trainer]") {
  if (!distributed_available() || !device_answers()) return;
  const int world = test_world();
  const std::string w = std::to_string(world);
  const std::string a = fresh_dir("whole"), b = fresh_dir("pieces");
  // A: --nproc, uninterrupted
  {
    const pid_t pid = spawn([&] {
      auto v = train_args(tiny_config(a + ".json", a, 480));
      v.insert(v.end(), {"--nproc", w});
      return v;
    }(), {}, a + ".log");
    const int status = wait_for(pid, 300);
    INFO(read_text(a + ".log"));
    REQUIRE(exited_ok(status));
  }
  // B: the ranks started as on separate hosts (rank 0 serves the store) to
  // step 240, between checkpoints; then resumed by --nproc to 480
  {
    tiny_config(b + ".json", b, 240);
    const int port = free_port();
    std::vector<pid_t> pids;
    for (int r = 0; r < world; ++r) {
      pids.push_back(spawn(train_args(b + ".json"), host_variables(r, world, port), b + "." + std::to_string(r) + ".log"));
    }
    for (int r = 0; r < world; ++r) {
      const int status = wait_for(pids[size_t(r)], 300);
      INFO("rank " << r << ":\n" << read_text(b + "." + std::to_string(r) + ".log"));
      REQUIRE(exited_ok(status));
    }
    const pid_t pid = spawn({HEXNAV_CLI, "train", "--resume", b, "--steps", "480", "--nproc", w, "--dist-backend",
                             test_backend(), "--dist-timeout", "20"},
                            {}, b + ".resume.log");
    const int status = wait_for(pid, 300);
    INFO(read_text(b + ".resume.log"));
    REQUIRE(exited_ok(status));
  }
  for (int r = 0; r < world; ++r) {
    INFO("rank " << r);
    const fs::path ra = r == 0 ? fs::path(a) : fs::path(a) / "ranks" / ("rank-" + std::to_string(r));
    const fs::path rb = r == 0 ? fs::path(b) : fs::path(b) / "ranks" / ("rank-" + std::to_string(r));
    const auto ca = list_checkpoints((ra / "checkpoints").string()), cb = list_checkpoints((rb / "checkpoints").string());
    REQUIRE(!ca.empty());
    REQUIRE(!cb.empty());
    CHECK(fs::path(ca.back()).filename() == "step-000000000480");
    CHECK(fs::path(cb.back()).filename() == fs::path(ca.back()).filename());
    CHECK(ca.size() <= 3);
    for (const char* f : {"config.json", "map_ids.json"}) CHECK(fs::exists(ra / f));
    const auto pa = comparable_parts(ca.back()), pb = comparable_parts(cb.back());
    CHECK(pa.count("env") == 1);
    CHECK(pa.count("replay") == 1);
    CHECK(pa.count("agent") == size_t(r == 0));  // the agent is rank 0's part alone
    if (exact()) {
      for (const auto& [name, bytes] : pa) {
        INFO("part " << name);
        CHECK((pb.count(name) && pb.at(name) == bytes));
      }
    }
  }
  if (exact()) CHECK(metrics_without_timing(a) == metrics_without_timing(b));
  // a one-process resume of a two-process run names both world sizes
  if (world > 1) {
    const pid_t pid = spawn({HEXNAV_CLI, "train", "--resume", a, "--steps", "640"}, {}, a + ".mismatch.log");
    const int status = wait_for(pid, 120);
    const std::string log = read_text(a + ".mismatch.log");
    INFO(log);
    CHECK(WIFEXITED(status));
    CHECK(WEXITSTATUS(status) == 1);
    CHECK_THAT(log, Catch::Contains("world size " + w) && Catch::Contains("world size 1"));
  }
  for (const std::string& d : {a, b}) {
    remove_folder(d);
    for (const char* ext : {".json", ".log", ".0.log", ".1.log", ".resume.log", ".mismatch.log"}) fs::remove(d + ext);
  }
}

TEST_CASE("a killed rank stops the others within the timeout, naming it, and --nproc leaves no process behind",
          "[learn][dist][trainer][faults]") {
  if (!distributed_available() || !device_answers()) return;
  if (test_backend() == "nccl" && torch::cuda::device_count() < 2) {
    WARN("NCCL needs a GPU per rank and this test two ranks: skipped (run it with HEXNAV_TEST_DIST_BACKEND=gloo)");
    return;
  }
  const int world = std::max(2, test_world());
  const std::string dir = fresh_dir("kill");
  const double timeout = 10;
  const std::string config = tiny_config(dir + ".json", dir, 400000);  // far more than the test waits for
  auto args = train_args(config);
  args[args.size() - 1] = "10";  // --dist-timeout
  auto underway = [&](const std::string& run) {
    // the ranks update (past warm-up) once rank 1 has written a checkpoint
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
    while (std::chrono::steady_clock::now() < deadline) {
      if (!list_checkpoints(run + "/ranks/rank-1/checkpoints").empty()) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return false;
  };

  SECTION("two hosts: kill -9 of rank 1 stops rank 0, which names rank 1") {
    const int port = free_port();
    std::vector<pid_t> pids;
    for (int r = 0; r < world; ++r) {
      pids.push_back(spawn(args, host_variables(r, world, port), dir + "." + std::to_string(r) + ".log"));
    }
    const bool started = underway(dir);
    ::kill(pids[1], SIGKILL);
    ::waitpid(pids[1], nullptr, 0);
    REQUIRE(started);
    double took = 0;
    const int status = wait_for(pids[0], timeout + 30, &took);
    const std::string log = read_text(dir + ".0.log");
    INFO(log);
    CHECK(!exited_ok(status));
    CHECK(took < timeout + 5);
    CHECK_THAT(log, Catch::Contains("rank 1"));
    for (int r = 2; r < world; ++r) CHECK(!exited_ok(wait_for(pids[size_t(r)], timeout + 30)));
  }

  SECTION("--nproc: kill -9 of a rank stops the launcher and every rank") {
    // orphans would come to this process: none may be left once the launcher is gone
    REQUIRE(::prctl(PR_SET_CHILD_SUBREAPER, 1) == 0);
    auto v = args;
    v.insert(v.end(), {"--nproc", std::to_string(world)});
    const pid_t launcher = spawn(v, {}, dir + ".launcher.log");
    const bool started = underway(dir);
    std::vector<pid_t> ranks;
    {
      std::ifstream children("/proc/" + std::to_string(launcher) + "/task/" + std::to_string(launcher) + "/children");
      for (pid_t p; children >> p;) ranks.push_back(p);
    }
    REQUIRE(started);
    REQUIRE(ranks.size() == size_t(world));
    ::kill(ranks.back(), SIGKILL);
    double took = 0;
    const int status = wait_for(launcher, timeout + 30, &took);
    const std::string log = read_text(dir + ".launcher.log");
    INFO(log);
    CHECK(!exited_ok(status));
    CHECK(took < timeout + 15);
    CHECK_THAT(log, Catch::Contains("was killed by signal 9"));
    // every rank is gone: reaped by the launcher, or (an orphan) by us now
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    int left = 0;
    for (pid_t p : ranks) {
      if (::waitpid(p, nullptr, WNOHANG) == 0) {  // an orphan of ours that still runs
        ++left;
        ::kill(p, SIGKILL);
        ::waitpid(p, nullptr, 0);
      }
    }
    CHECK(left == 0);
    for (pid_t p : ranks) CHECK((::kill(p, 0) != 0 && errno == ESRCH));
    ::prctl(PR_SET_CHILD_SUBREAPER, 0);
  }
  remove_folder(dir);
  for (const char* ext : {".json", ".0.log", ".1.log", ".launcher.log"}) fs::remove(dir + ext);
}

TEST_CASE("a rank that fails on its own error stops the others, which name it and the error", "[learn][dist][faults]") {
  if (!distributed_available() || !device_answers()) return;
  const std::string dir = fresh_dir("differ");
  tiny_config(dir + ".json", dir, 480);
  const int port = free_port();
  // rank 1 is given other settings: it stops before training, and so must rank 0
  auto args0 = train_args(dir + ".json"), args1 = train_args(dir + ".json");
  args1.insert(args1.end(), {"--steps", "960"});
  const pid_t p0 = spawn(args0, host_variables(0, 2, port), dir + ".0.log");
  const pid_t p1 = spawn(args1, host_variables(1, 2, port), dir + ".1.log");
  const int s1 = wait_for(p1, 60), s0 = wait_for(p0, 60);
  const std::string log0 = read_text(dir + ".0.log"), log1 = read_text(dir + ".1.log");
  INFO("rank 0:\n" << log0 << "\nrank 1:\n" << log1);
  CHECK(!exited_ok(s0));
  CHECK(!exited_ok(s1));
  CHECK_THAT(log1, Catch::Contains("rank 1's settings differ from rank 0's") && Catch::Contains("\"steps\" = 960"));
  CHECK_THAT(log0, Catch::Contains("rank 1 failed") && Catch::Contains("settings differ"));
  remove_folder(dir);
  for (const char* ext : {".json", ".0.log", ".1.log"}) fs::remove(dir + ext);
}
