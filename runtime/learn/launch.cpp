#include "learn/launch.h"

#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <iostream>
#include <thread>

#include "core/error.h"

extern char** environ;

namespace hexnav::learn {
namespace {

int64_t parse_integer(const char* name, const char* text, int64_t lo, int64_t hi, const std::string& rule) {
  char* end = nullptr;
  errno = 0;
  const long long v = std::strtoll(text, &end, 10);
  if (errno != 0 || end == text || *end != '\0') {
    throw Error(std::string("launch: ") + name + " = \"" + text + "\" is not an integer");
  }
  if (v < lo || v > hi) throw Error(std::string("launch: ") + name + " = " + text + " " + rule);
  return v;
}

bool parse_flag(const char* name, const char* text) {
  const std::string v = text;
  if (v == "True" || v == "true" || v == "1") return true;
  if (v == "False" || v == "false" || v == "0" || v.empty()) return false;
  throw Error(std::string("launch: ") + name + " = \"" + v + "\" (expected True or False)");
}

}  // namespace

std::optional<LaunchInfo> launch_from_environment(const std::function<const char*(const char*)>& getenv) {
  auto get = [&](const char* name) -> const char* {
    const char* v = getenv(name);
    return v && *v ? v : nullptr;
  };
  const char* rank = get("RANK");
  const char* world = get("WORLD_SIZE");
  if (!rank && !world) return std::nullopt;
  if (!rank || !world) {
    throw Error(std::string("launch: ") + (rank ? "RANK" : "WORLD_SIZE") + " is set but " +
                (rank ? "WORLD_SIZE" : "RANK") + " is not (torchrun sets both)");
  }
  LaunchInfo l;
  l.world_size = int32_t(parse_integer("WORLD_SIZE", world, 1, kMaxWorldSize,
                                       "must be in [1, " + std::to_string(kMaxWorldSize) + "]"));
  l.rank = int32_t(parse_integer("RANK", rank, 0, l.world_size - 1,
                                 "is out of range: WORLD_SIZE = " + std::string(world) + " allows ranks 0 to " +
                                     std::to_string(l.world_size - 1)));
  const char* local_world = get("LOCAL_WORLD_SIZE");
  l.local_world_size = local_world ? int32_t(parse_integer("LOCAL_WORLD_SIZE", local_world, 1, l.world_size,
                                                           "must be in [1, WORLD_SIZE = " + std::string(world) + "]"))
                                   : l.world_size;
  const char* local_rank = get("LOCAL_RANK");
  l.local_rank = local_rank ? int32_t(parse_integer("LOCAL_RANK", local_rank, 0, l.local_world_size - 1,
                                                    "is out of range: LOCAL_WORLD_SIZE = " +
                                                        std::to_string(l.local_world_size) + " allows 0 to " +
                                                        std::to_string(l.local_world_size - 1)))
                            : (local_world ? 0 : l.rank);
  const char* addr = get("MASTER_ADDR");
  const char* port = get("MASTER_PORT");
  if (!addr || !port) {
    throw Error(std::string("launch: RANK and WORLD_SIZE are set but ") + (addr ? "MASTER_PORT" : "MASTER_ADDR") +
                " is not (the address and port of the store that rank 0 or the launcher serves)");
  }
  l.master_addr = addr;
  l.master_port = int32_t(parse_integer("MASTER_PORT", port, 1, 65535, "must be in [1, 65535]"));
  if (const char* agent = get("TORCHELASTIC_USE_AGENT_STORE")) l.agent_store = parse_flag("TORCHELASTIC_USE_AGENT_STORE", agent);
  if (const char* restarts = get("TORCHELASTIC_RESTART_COUNT")) {
    l.restart_count = int32_t(parse_integer("TORCHELASTIC_RESTART_COUNT", restarts, 0, 1 << 30, "must be >= 0"));
  }
  return l;
}

void validate(const DistributedOptions& o) {
  if (o.backend != "auto" && o.backend != "nccl" && o.backend != "gloo") {
    throw Error("distributed backend = \"" + o.backend + "\" (expected auto, nccl or gloo)");
  }
  if (!(o.timeout_seconds > 0 && std::isfinite(o.timeout_seconds))) {
    throw Error("distributed timeout = " + std::to_string(o.timeout_seconds) + " s must be a finite number > 0");
  }
}

// ------------------------------------------------------------- --nproc

namespace {

std::atomic<int> g_forward_signal{0};

void remember_signal(int sig) { g_forward_signal.store(sig); }

std::string describe_status(int status) {
  if (WIFEXITED(status)) return "exited with status " + std::to_string(WEXITSTATUS(status));
  if (WIFSIGNALED(status)) {
    const int sig = WTERMSIG(status);
    const char* name = strsignal(sig);
    return "was killed by signal " + std::to_string(sig) + (name ? std::string(" (") + name + ")" : std::string());
  }
  return "stopped (status " + std::to_string(status) + ")";
}

std::string self_path() {
  char buf[4096];
  const ssize_t n = ::readlink("/proc/self/exe", buf, sizeof buf - 1);
  if (n <= 0) throw Error("--nproc: cannot find this program's path (/proc/self/exe)");
  buf[n] = '\0';
  return buf;
}

}  // namespace

int launch_local_processes(int32_t nproc, const std::vector<std::string>& argv, double timeout_seconds,
                           double grace_seconds) {
  if (nproc < 1 || nproc > kMaxWorldSize) {
    throw Error("--nproc = " + std::to_string(nproc) + " must be in [1, " + std::to_string(kMaxWorldSize) + "]");
  }
  if (argv.empty()) throw Error("--nproc: no command to run");
  const std::string program = self_path();
  StoreServer server(0, nproc, timeout_seconds);
  const std::string port = std::to_string(server.port());

  // Everything the children need is built before the first fork: after it,
  // the child calls only async-signal-safe functions up to execve.
  std::vector<std::string> inherited;
  static const char* kOwn[] = {"RANK=", "LOCAL_RANK=", "WORLD_SIZE=", "LOCAL_WORLD_SIZE=", "GROUP_RANK=",
                               "ROLE_RANK=", "ROLE_WORLD_SIZE=", "GROUP_WORLD_SIZE=", "MASTER_ADDR=",
                               "MASTER_PORT=", "TORCHELASTIC_USE_AGENT_STORE=", "TORCHELASTIC_RESTART_COUNT="};
  for (char** e = environ; *e; ++e) {
    bool own = false;
    for (const char* k : kOwn) own = own || std::strncmp(*e, k, std::strlen(k)) == 0;
    if (!own) inherited.emplace_back(*e);
  }
  std::vector<std::vector<std::string>> envs(size_t(nproc), inherited);
  for (int32_t r = 0; r < nproc; ++r) {
    const std::string rs = std::to_string(r), ws = std::to_string(nproc);
    const std::vector<std::string> own = {"RANK=" + rs,
                                          "LOCAL_RANK=" + rs,
                                          "GROUP_RANK=0",
                                          "ROLE_RANK=" + rs,
                                          "WORLD_SIZE=" + ws,
                                          "LOCAL_WORLD_SIZE=" + ws,
                                          "ROLE_WORLD_SIZE=" + ws,
                                          "GROUP_WORLD_SIZE=1",
                                          "MASTER_ADDR=127.0.0.1",
                                          "MASTER_PORT=" + port,
                                          "TORCHELASTIC_USE_AGENT_STORE=True",
                                          "TORCHELASTIC_RESTART_COUNT=0"};
    envs[size_t(r)].insert(envs[size_t(r)].end(), own.begin(), own.end());
  }
  auto pointers = [](std::vector<std::string>& v) {
    std::vector<char*> p;
    for (std::string& s : v) p.push_back(s.data());
    p.push_back(nullptr);
    return p;
  };
  std::vector<std::string> args = argv;
  args[0] = program;
  std::vector<char*> arg_ptrs = pointers(args);
  std::vector<std::vector<char*>> env_ptrs;
  for (auto& e : envs) env_ptrs.push_back(pointers(e));

  struct sigaction forward {};
  forward.sa_handler = remember_signal;
  sigemptyset(&forward.sa_mask);
  struct sigaction old_int {}, old_term {};
  sigaction(SIGINT, &forward, &old_int);
  sigaction(SIGTERM, &forward, &old_term);

  const pid_t launcher = ::getpid();
  std::vector<pid_t> pids(size_t(nproc), -1);
  std::vector<int> statuses(size_t(nproc), 0);
  std::vector<bool> running(size_t(nproc), false);
  auto signal_all = [&](int sig) {
    for (int32_t r = 0; r < nproc; ++r) {
      if (running[size_t(r)]) ::kill(pids[size_t(r)], sig);
    }
  };
  for (int32_t r = 0; r < nproc; ++r) {
    const pid_t pid = ::fork();
    if (pid < 0) {
      signal_all(SIGKILL);
      throw Error("--nproc: cannot start rank " + std::to_string(r) + ": fork failed (" + std::strerror(errno) + ")");
    }
    if (pid == 0) {
      ::prctl(PR_SET_PDEATHSIG, SIGKILL);
      if (::getppid() != launcher) ::_exit(127);  // the launcher died before prctl
      ::signal(SIGINT, SIG_DFL);
      ::signal(SIGTERM, SIG_DFL);
      ::execve(program.c_str(), arg_ptrs.data(), env_ptrs[size_t(r)].data());
      ::_exit(127);
    }
    pids[size_t(r)] = pid;
    running[size_t(r)] = true;
  }

  using Clock = std::chrono::steady_clock;
  int32_t alive = nproc;
  int32_t first_failed = -1;
  bool stopping = false;
  bool killed = false;
  Clock::time_point stop_since{};
  while (alive > 0) {
    int status = 0;
    const pid_t pid = ::waitpid(-1, &status, WNOHANG);
    if (pid > 0) {
      for (int32_t r = 0; r < nproc; ++r) {
        if (pids[size_t(r)] != pid || !running[size_t(r)]) continue;
        running[size_t(r)] = false;
        statuses[size_t(r)] = status;
        --alive;
        const bool ok = WIFEXITED(status) && WEXITSTATUS(status) == 0;
        if (!ok && first_failed < 0 && !stopping) first_failed = r;
      }
      continue;
    }
    if (const int sig = g_forward_signal.exchange(0)) {
      signal_all(sig);
      if (!stopping) {
        stopping = true;
        stop_since = Clock::now();
      }
    }
    if (first_failed >= 0 && !stopping) {
      stopping = true;
      stop_since = Clock::now();
      signal_all(SIGTERM);
    }
    if (stopping && !killed &&
        std::chrono::duration<double>(Clock::now() - stop_since).count() > grace_seconds) {
      signal_all(SIGKILL);
      killed = true;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  sigaction(SIGINT, &old_int, nullptr);
  sigaction(SIGTERM, &old_term, nullptr);

  bool all_ok = true;
  for (int32_t r = 0; r < nproc; ++r) all_ok = all_ok && WIFEXITED(statuses[size_t(r)]) && WEXITSTATUS(statuses[size_t(r)]) == 0;
  if (all_ok) return 0;
  std::string report = "hexnav: --nproc " + std::to_string(nproc) + ": ";
  if (first_failed >= 0) {
    report += "rank " + std::to_string(first_failed) + " (pid " + std::to_string(pids[size_t(first_failed)]) + ") " +
              describe_status(statuses[size_t(first_failed)]) + " first; the launcher stopped the others";
  } else {
    report += "stopped by a signal";
  }
  for (int32_t r = 0; r < nproc; ++r) {
    if (r == first_failed) continue;
    report += "; rank " + std::to_string(r) + " " + describe_status(statuses[size_t(r)]);
  }
  std::cerr << report << "\n";
  return 1;
}

}  // namespace hexnav::learn
