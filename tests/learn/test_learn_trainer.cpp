// The training loop: exact resume, faults (divergence, unwritable folders,
// kill -9 at random moments), and the replay's bookkeeping. CPU, small size.
#include "learn_test_util.h"

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <thread>

#include "core/error.h"
#include "learn/checkpoint_files.h"
#include "learn/trainer.h"

using namespace hexnav;
using namespace hexnav::learn;
namespace fs = std::filesystem;

using hexnav::learn::test::metrics_without_timing;
using hexnav::learn::test::read_text;
using hexnav::learn::test::remove_folder;

namespace {

std::string fresh_dir(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("hexnav-learn-test-" + name + "-" + std::to_string(::getpid()));
  remove_folder(p);
  return p.string();
}

TrainConfig tiny(const std::string& out) { return hexnav::learn::test::tiny_run(out); }



// Every parameter and optimiser moment of an agent checkpoint blob, by name.
std::vector<std::pair<std::string, torch::Tensor>> agent_tensors(const std::vector<uint8_t>& blob) {
  SacAgent agent(EncoderKind::hex_pma, model_config(ModelSize::small), SacConfig{}, torch::kCPU);
  torch::serialize::InputArchive ar;
  std::istringstream in(std::string(blob.begin(), blob.end()));
  ar.load_from(in);
  agent.load(ar);
  std::vector<std::pair<std::string, torch::Tensor>> out;
  for (auto* m : {static_cast<torch::nn::Module*>(agent.actor().get()),
                  static_cast<torch::nn::Module*>(agent.critic().get()),
                  static_cast<torch::nn::Module*>(agent.target_critic().get())}) {
    for (const auto& p : m->named_parameters()) out.emplace_back(p.key(), p.value().detach().clone());
  }
  out.emplace_back("log_alpha", agent.log_alpha().detach().clone());
  for (DeviceAdam* opt : {&agent.actor_optimizer(), &agent.critic_optimizer(), &agent.alpha_optimizer()}) {
    torch::serialize::OutputArchive saved;
    opt->save(saved);
    std::ostringstream bytes;
    saved.save_to(bytes);
    torch::serialize::InputArchive back;
    std::istringstream again(bytes.str());
    back.load_from(again);
    for (const char* key : {"exp_avg", "exp_avg_sq", "step"}) {
      torch::Tensor t;
      back.read(key, t);
      out.emplace_back(std::string("adam.") + key, t);
    }
  }
  return out;
}

}  // namespace

TEST_CASE("a resumed run is bit-identical to an uninterrupted one", "[learn][trainer]") {
  test::deterministic_setup(0);
  const std::string a = fresh_dir("whole"), b = fresh_dir("pieces");
  TrainConfig whole = tiny(a);
  whole.hindsight_fraction = 0.5;  // its draws resume too
  train(whole);
  TrainConfig first = tiny(b);
  first.hindsight_fraction = 0.5;
  first.steps = 240;  // stops between checkpoints: resume continues from step 160
  train(first);
  const TrainResult r = resume(b, 480);
  CHECK(r.env_steps == 480);
  const auto ca = list_checkpoints(a + "/checkpoints"), cb = list_checkpoints(b + "/checkpoints");
  REQUIRE(!ca.empty());
  REQUIRE(!cb.empty());
  CHECK(fs::path(ca.back()).filename() == fs::path(cb.back()).filename());
  const CheckpointBlobs x = read_checkpoint(ca.back()), y = read_checkpoint(cb.back());
  const auto ta = agent_tensors(x.at("agent")), tb = agent_tensors(y.at("agent"));
  REQUIRE(ta.size() == tb.size());
  int64_t equal = 0;
  for (size_t i = 0; i < ta.size(); ++i) equal += ta[i].first == tb[i].first && torch::equal(ta[i].second, tb[i].second);
  CHECK(equal == int64_t(ta.size()));
  CHECK(x.at("replay") == y.at("replay"));
  CHECK(x.at("env") == y.at("env"));
  CHECK(metrics_without_timing(a) == metrics_without_timing(b));
  // the run folder holds what it promises (curves.png is the command line's: install_cli)
  for (const char* f : {"config.json", "metrics.csv", "map_ids.json", "model.txt"}) {
    INFO(f);
    CHECK(fs::exists(fs::path(a) / f));
  }
  for (const auto& entry : fs::directory_iterator(ca.back())) {
    CHECK(int64_t(fs::file_size(entry.path())) <= kMaxCheckpointFileBytes);
  }
  CHECK(ca.size() <= 3);
  remove_folder(a);
  remove_folder(b);
}

TEST_CASE("n-step returns change the critic's targets, and their settings are checked", "[learn][trainer][nstep]") {
  test::deterministic_setup(0);
  const std::string a = fresh_dir("one-step"), b = fresh_dir("four-step");
  TrainConfig one = tiny(a), four = tiny(b);
  four.n_step = 4;
  four.steps = one.steps = 320;
  train(one);
  train(four);
  const auto ca = list_checkpoints(a + "/checkpoints"), cb = list_checkpoints(b + "/checkpoints");
  REQUIRE(!ca.empty());
  REQUIRE(!cb.empty());
  // the same seed, so the same initial networks, warm-up and draws: only the targets differ
  CHECK(read_checkpoint(ca.back()).at("agent") != read_checkpoint(cb.back()).at("agent"));
  CHECK(train_config_from_json(train_config_json(four)).n_step == 4);
  remove_folder(a);
  remove_folder(b);

  TrainConfig c = tiny(fresh_dir("settings"));
  c.n_step = 0;
  CHECK_THROWS_WITH(validate(c), Catch::Contains("n_step = 0"));
  c.n_step = kMaxNStep + 1;
  CHECK_THROWS_WITH(validate(c), Catch::Contains("n_step = 65"));
  c.n_step = 3;
  c.hindsight_fraction = 0.5;
  CHECK_THROWS_WITH(validate(c), Catch::Contains("hindsight_fraction"));
  c.hindsight_fraction = 0;
  CHECK_NOTHROW(validate(c));
}

TEST_CASE("settings that would train nothing, never end or mean nothing are refused by name", "[learn][trainer][faults]") {
  TrainConfig c = tiny("unused");
  CHECK_NOTHROW(validate(c));
  c.batch = c.replay + 1;
  CHECK_THROWS_WITH(validate(c), Catch::Contains("batch = 321 must be <= replay = 320"));
  c = tiny("unused");
  c.updates_per_transition = 1e9;
  CHECK_THROWS_WITH(validate(c), Catch::Contains("updates_per_transition = 1e+09 must be <= 1024"));
  c.updates_per_transition = kMaxUpdatesPerTransition;
  CHECK_NOTHROW(validate(c));
  c = tiny("unused");
  c.tau = 2;
  CHECK_THROWS_WITH(validate(c), Catch::Contains("tau = 2 must be <= 1"));
  c.tau = 1;
  CHECK_NOTHROW(validate(c));
  for (double bad : {std::nan(""), double(INFINITY), -double(INFINITY)}) {
    c = tiny("unused");
    c.target_entropy = bad;
    CHECK_THROWS_WITH(validate(c), Catch::Contains("target_entropy") && Catch::Contains("must be finite"));
  }
  c = tiny("unused");  // on the CPU
  c.precision = "bf16";
  CHECK_THROWS_WITH(validate(c), Catch::Contains("precision = \"bf16\" needs device = cuda"));
  c.precision = "fp16";
  CHECK_THROWS_WITH(validate(c), Catch::Contains("precision = \"fp16\": fp32, tf32 or bf16"));
  {
    SacConfig sac;
    sac.bf16 = true;
    CHECK_THROWS_WITH(SacAgent(EncoderKind::hex_pma, model_config(ModelSize::small), sac, torch::kCPU),
                      Catch::Contains("needs a CUDA device"));
  }
  c = tiny("unused");
  c.overlap_actor = true;
  CHECK_THROWS_WITH(validate(c), Catch::Contains("overlap_actor = true needs fewer_passes = true"));
  c.fewer_passes = true;
  CHECK_NOTHROW(validate(c));
  c = tiny("unused");
  c.target_entropy = -2;  // SAC's usual -|A|: a negative target is a setting, not an error
  CHECK_NOTHROW(validate(c));
  // sizes whose replay or observation batches cannot fit are refused before anything is allocated
  c = tiny("unused");
  c.replay = 100000000000;  // 1e11 transitions: 4.8 TB
  CHECK_THROWS_WITH(validate(c), Catch::Contains("the trainer needs at least") &&
                                     Catch::Contains("replay = 100000000000 transitions take"));
  c.replay = 20000000;
  c.batch = 20000000;  // 2e7 observations of s and s' a batch
  CHECK_THROWS_WITH(validate(c), Catch::Contains("the trainer needs at least") && Catch::Contains("batch = 20000000 takes"));
  // a settings file: whole numbers for counts, numbers for rates, each setting once
  CHECK(train_config_from_json("{\"steps\": 1600, \"tau\": 0.01}").steps == 1600);
  CHECK_THROWS_WITH(train_config_from_json("{\"steps\": 16.5}"),
                    Catch::Contains("\"steps\"") && Catch::Contains("expected a whole number"));
  CHECK_THROWS_WITH(train_config_from_json("{\"steps\": 1e30}"), Catch::Contains("expected a whole number"));
  CHECK_THROWS_WITH(train_config_from_json("{\"envs\": 4294967296}"), Catch::Contains("expected a whole number"));
  CHECK_THROWS_WITH(train_config_from_json("{\"seed\": -1}"), Catch::Contains("expected a whole number"));
  CHECK_THROWS_WITH(train_config_from_json("{\"tau\": true}"), Catch::Contains("expected a number"));
  CHECK_THROWS_WITH(train_config_from_json("{\"progress\": 1}"), Catch::Contains("expected true or false"));
  CHECK_THROWS_WITH(train_config_from_json("{\"steps\": 100, \"steps\": 200}"),
                    Catch::Contains("\"steps\" is given twice"));
  // on the command line a count out of range is refused, not saturated to INT64_MAX
  const std::string err = fresh_dir("flags") + ".err";
  for (const char* flag : {"--steps 99999999999999999999", "--log-every 0", "--checkpoint-every 1e9", "--batch 0"}) {
    INFO(flag);
    const int status = std::system((std::string(HEXNAV_CLI) + " train --dry-run --size small --device cpu --out x " +
                                    flag + " >/dev/null 2>" + err).c_str());
    CHECK(WEXITSTATUS(status) == 2);
    CHECK_THAT(read_text(err), Catch::Contains("must be a whole number from"));
  }
  fs::remove(err);
}

TEST_CASE("a diverging run stops naming the update and keeps its last good checkpoint", "[learn][trainer][faults]") {
  test::deterministic_setup(1);
  const std::string dir = fresh_dir("diverge");
  TrainConfig c = tiny(dir);
  c.critic_lr = 1e30;  // the critic's first steps overflow
  c.actor_lr = 1e30;
  c.checkpoint_every = 80;  // one checkpoint before the first update
  bool stopped = false;
  try {
    train(c);
  } catch (const Error& e) {
    stopped = true;
    const std::string what = e.what();
    CHECK_THAT(what, Catch::Contains("diverged") && Catch::Contains("not finite"));
    CHECK_THAT(what, Catch::Contains("checkpoint"));
  }
  CHECK(stopped);
  const auto kept = list_checkpoints(dir + "/checkpoints");
  REQUIRE(!kept.empty());  // the one written during warm-up, before any update
  CHECK_NOTHROW(read_checkpoint(kept.back()));
  remove_folder(dir);
  // with no metrics row or checkpoint due before the actor's output turns
  // non-finite, the environment refuses its actions: still a divergence
  c.log_every = c.steps;
  c.checkpoint_every = c.steps;
  CHECK_THROWS_WITH(train(c), Catch::Contains("training diverged") && Catch::Contains("the last good checkpoint is none") &&
                                  !Catch::Contains("actions[0][0]"));
  remove_folder(dir);
}

TEST_CASE("an unusable output folder is an error before training", "[learn][trainer][faults]") {
  TrainConfig c = tiny("/proc/hexnav-cannot-be-created");
  CHECK_THROWS_WITH(train(c), Catch::Contains("output folder"));
  const std::string file = fresh_dir("a-file");
  std::ofstream(file) << "x";
  c.out = file;
  CHECK_THROWS_WITH(train(c), Catch::Contains("output folder"));
  fs::remove(file);
  CHECK_THROWS_WITH(resume("/nonexistent-run"), Catch::Contains("config.json"));
}

TEST_CASE("a new training refuses a folder holding files of its own or a run, and takes an empty one",
          "[learn][trainer][faults]") {
  const std::string dir = fresh_dir("not-a-run");
  CHECK_NOTHROW(check_new_run_folder(dir));  // a new path
  fs::create_directories(dir);
  CHECK_NOTHROW(check_new_run_folder(dir));  // an empty folder
  std::ofstream(dir + "/config.json") << "{\"mine\": true}\n";
  CHECK_THROWS_WITH(check_new_run_folder(dir), Catch::Contains("is not empty and holds no run (it holds config.json)"));
  CHECK_THROWS_WITH(train(tiny(dir)), Catch::Contains("is not empty and holds no run"));
  CHECK(read_text(dir + "/config.json") == "{\"mine\": true}\n");  // untouched
  CHECK_THROWS_WITH(check_new_run_folder("/"), Catch::Contains("output folder / is not empty and holds no run"));
  CHECK_THROWS_WITH(check_new_run_folder(dir + "/config.json"), Catch::Contains("is not a folder"));
  fs::remove(dir + "/config.json");
  // a run's folder passes; the training refuses it once it holds a checkpoint
  std::ofstream(dir + "/" + kRunMarker) << "process 1\n";
  std::ofstream(dir + "/metrics.csv") << "env_steps\n";
  CHECK_NOTHROW(check_new_run_folder(dir));
  fs::remove(dir + "/" + kRunMarker);
  fs::create_directories(dir + "/checkpoints");
  write_checkpoint(dir + "/checkpoints/" + checkpoint_folder_name(320), {{"agent", {1, 2, 3}}});
  CHECK_NOTHROW(check_new_run_folder(dir));  // a run from before the marker
  CHECK_THROWS_WITH(train(tiny(dir)), Catch::Contains("holds a run already: resume it with --resume"));
  remove_folder(dir);
}

TEST_CASE("a run folder is locked while it is written: a second lock is refused naming the holder, and dies with it",
          "[learn][trainer][faults]") {
  const std::string dir = fresh_dir("lock");
  {
    const RunFolderLock first(dir);
    CHECK_THROWS_WITH(RunFolderLock(dir), Catch::Contains("run folder " + dir + " is in use by another training or "
                                                          "resume (process " + std::to_string(::getpid()) + ")"));
  }
  CHECK_NOTHROW(RunFolderLock(dir));  // released with its holder
  // a process that holds it and is killed leaves no stale lock
  int ready[2];
  REQUIRE(::pipe(ready) == 0);
  const pid_t pid = ::fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    try {
      const RunFolderLock held(dir);
      (void)!::write(ready[1], "1", 1);
      ::pause();
    } catch (...) {
    }
    ::_exit(1);
  }
  char byte = 0;
  REQUIRE(::read(ready[0], &byte, 1) == 1);
  CHECK_THROWS_WITH(RunFolderLock(dir), Catch::Contains("(process " + std::to_string(pid) + ")"));
  ::kill(pid, SIGKILL);
  ::waitpid(pid, nullptr, 0);
  ::close(ready[0]);
  ::close(ready[1]);
  CHECK_NOTHROW(RunFolderLock(dir));
  remove_folder(dir);
}

TEST_CASE("two trainings started on one folder: the second is refused naming the first, which goes on unharmed",
          "[learn][trainer][faults]") {
  const std::string dir = fresh_dir("two-at-once");
  TrainConfig c = tiny(dir);
  c.steps = 1000000;  // the first trains until this test stops it, so the second surely meets it running
  std::ofstream(dir + ".json") << train_config_json(c);
  const std::string cli = HEXNAV_CLI;
  const pid_t first = ::fork();
  REQUIRE(first >= 0);
  if (first == 0) {
    ::freopen("/dev/null", "w", stdout);
    ::freopen("/dev/null", "w", stderr);
    ::execl(cli.c_str(), cli.c_str(), "train", "--config", (dir + ".json").c_str(), "--size", "small", "--device", "cpu",
            "--no-progress", (char*)nullptr);
    ::_exit(127);
  }
  // the first holds the folder once its marker names it
  const std::string holder = "process " + std::to_string(first);
  for (int i = 0; i < 600 && read_text(dir + "/" + kRunMarker).find(holder) == std::string::npos; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  REQUIRE(read_text(dir + "/" + kRunMarker).find(holder) != std::string::npos);
  const std::string second_err = dir + ".second.err";
  const std::string second = cli + " train --config " + dir + ".json --size small --device cpu --no-progress >/dev/null 2>" +
                             second_err;
  const int status = std::system(second.c_str());
  CHECK(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 1);
  CHECK_THAT(read_text(second_err), Catch::Contains("is in use by another training or resume (" + holder + ")"));
  // the first logs on after the refusal; then SIGINT stops it with a checkpoint (exit 130)
  auto metrics_rows = [&] {
    std::istringstream in(read_text(dir + "/metrics.csv"));
    int64_t n = -1;  // the header
    for (std::string row; std::getline(in, row);) ++n;
    return n;
  };
  const int64_t rows_at_refusal = metrics_rows();
  for (int i = 0; i < 600 && metrics_rows() <= std::max<int64_t>(rows_at_refusal, 0); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  CHECK(metrics_rows() > rows_at_refusal);
  ::kill(first, SIGINT);
  int first_status = 0;
  ::waitpid(first, &first_status, 0);
  CHECK(WIFEXITED(first_status));
  CHECK(WEXITSTATUS(first_status) == 130);
  // the first's run is whole: its checkpoints read back, its metrics rows count up once each
  const auto checkpoints = list_checkpoints(dir + "/checkpoints");
  REQUIRE(!checkpoints.empty());
  CHECK_NOTHROW(read_checkpoint(checkpoints.back()));
  std::istringstream metrics(read_text(dir + "/metrics.csv"));
  std::string line;
  std::getline(metrics, line);  // the header
  int64_t last = -1, rows = 0;
  while (std::getline(metrics, line)) {
    const int64_t steps = std::stoll(line.substr(0, line.find(',')));
    CHECK(steps > last);
    last = steps;
    ++rows;
  }
  CHECK(rows > 0);
  remove_folder(dir);
  fs::remove(dir + ".json");
  fs::remove(second_err);
}

TEST_CASE("a resume refuses the settings it cannot change and steps it has passed, changing nothing",
          "[learn][trainer][faults]") {
  const std::string dir = fresh_dir("resume-flags");
  train(tiny(dir));  // 480 steps
  const std::string config = read_text(dir + "/config.json"), metrics = read_text(dir + "/metrics.csv");
  const std::string err = dir + ".err";
  const auto hexnav_train = [&](const std::string& args) {
    const int status = std::system((std::string(HEXNAV_CLI) + " train --resume " + dir + " " + args +
                                    " >/dev/null 2>" + err).c_str());
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  };
  for (const char* flag : {"--envs 4", "--encoder hex-attn", "--seed 9", "--tau 0.01", "--out /tmp/x", "--dry-run",
                           "--config x.json"}) {
    INFO(flag);
    CHECK(hexnav_train(flag) == 1);
    const std::string name = std::string(flag).substr(0, std::string(flag).find(' '));
    CHECK_THAT(read_text(err), Catch::Contains(name + " with --resume: a resume keeps every setting of " + dir));
  }
  CHECK(hexnav_train("--steps 100") == 1);
  CHECK_THAT(read_text(err), Catch::Contains("--steps 100 is not past the run's 480 environment steps"));
  CHECK(hexnav_train("--steps 480") == 1);
  CHECK(read_text(dir + "/config.json") == config);
  CHECK(read_text(dir + "/metrics.csv") == metrics);
  CHECK(list_checkpoints(dir + "/checkpoints").size() == 3);
  // a deleted metrics.csv comes back with its header
  const std::string header = metrics.substr(0, metrics.find('\n') + 1);
  fs::remove(dir + "/metrics.csv");
  CHECK(resume(dir, 560).env_steps == 560);
  const std::string again = read_text(dir + "/metrics.csv");
  CHECK(again.substr(0, header.size()) == header);
  CHECK(again.size() > header.size());
  // a config.json edited to another encoder is named, not an internal error
  std::string edited = config;
  const size_t at = edited.find("\"hex-pma\"");
  REQUIRE(at != std::string::npos);
  edited.replace(at, 9, "\"hex-attn\"");
  std::ofstream(dir + "/config.json") << edited;
  CHECK_THROWS_WITH(resume(dir, 640), Catch::Contains("does not hold the networks that " + dir +
                                                      "/config.json describes (encoder hex-attn"));
  remove_folder(dir);
  fs::remove(err);
}

TEST_CASE("SIGINT stops a training after a checkpoint at the step it reached, and the run resumes from it",
          "[learn][trainer][faults]") {
  const std::string dir = fresh_dir("sigint");
  TrainConfig c = tiny(dir);
  c.steps = 1000000;
  c.checkpoint_every = 1000000;  // no checkpoint would come before the end
  std::ofstream(dir + ".json") << train_config_json(c);
  const std::string cli = HEXNAV_CLI, err = dir + ".err";
  const auto start = [&] {
    const pid_t pid = ::fork();
    if (pid == 0) {
      ::freopen("/dev/null", "w", stdout);
      ::freopen(err.c_str(), "w", stderr);
      ::execl(cli.c_str(), cli.c_str(), "train", "--config", (dir + ".json").c_str(), "--size", "small", "--device",
              "cpu", "--no-progress", (char*)nullptr);
      ::_exit(127);
    }
    // until the run has logged a row past warm-up (its loop is running)
    for (int i = 0; i < 1200; ++i) {
      std::istringstream rows(read_text(dir + "/metrics.csv"));
      std::string line;
      int n = 0;
      while (std::getline(rows, line)) ++n;
      if (n >= 4) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return pid;
  };
  const pid_t pid = start();
  REQUIRE(pid > 0);
  ::kill(pid, SIGINT);
  int status = 0;
  ::waitpid(pid, &status, 0);
  REQUIRE(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 130);
  CHECK_THAT(read_text(err), Catch::Contains("stopped by a signal at") && Catch::Contains("--resume " + dir));
  const auto checkpoints = list_checkpoints(dir + "/checkpoints");
  REQUIRE(checkpoints.size() == 1);
  const int64_t at = checkpoint_env_steps(checkpoints.back());
  CHECK(at > c.warmup);
  CHECK_NOTHROW(read_checkpoint(checkpoints.back()));
  CHECK(resume(dir, at + 80).env_steps == at + 80);  // it goes on from there
  remove_folder(dir);
  fs::remove(dir + ".json");
  fs::remove(err);
}

TEST_CASE("a damaged newest checkpoint is set aside with a warning, and stray folders never count as checkpoints",
          "[learn][trainer][faults]") {
  const std::string dir = fresh_dir("damaged");
  train(tiny(dir));  // checkpoints at 160, 320 and 480
  const std::string ckpts = dir + "/checkpoints";
  REQUIRE(list_checkpoints(ckpts).size() == 3);
  // a flipped byte in the newest one's first part
  const std::string newest = ckpts + "/" + checkpoint_folder_name(480);
  std::string part;
  for (const auto& entry : fs::directory_iterator(newest)) {
    if (entry.path().filename() != "manifest.json") part = entry.path().string();
  }
  REQUIRE(!part.empty());
  {
    std::fstream f(part, std::ios::in | std::ios::out | std::ios::binary);
    char byte = 0;
    f.seekg(10);
    f.get(byte);
    f.seekp(10);
    f.put(char(byte ^ 0x40));
  }
  fs::create_directories(ckpts + "/" + checkpoint_folder_name(999) + ".tmp");  // stray folders
  fs::create_directories(ckpts + "/.partial-" + checkpoint_folder_name(640));
  CHECK(list_checkpoints(ckpts).size() == 3);  // the stray ones are no checkpoints
  CHECK(resume(dir, 560).env_steps == 560);    // from 320
  CHECK(fs::exists(newest + ".damaged"));     // kept for a look, out of the kept set
  CHECK(!fs::exists(ckpts + "/.partial-" + checkpoint_folder_name(640)));
  std::vector<std::string> kept;
  for (const std::string& c : list_checkpoints(ckpts)) kept.push_back(fs::path(c).filename().string());
  CHECK(kept == std::vector<std::string>{checkpoint_folder_name(320), checkpoint_folder_name(480),
                                         checkpoint_folder_name(560)});
  for (const std::string& c : list_checkpoints(ckpts)) CHECK_NOTHROW(read_checkpoint(c));
  remove_folder(dir);
}

TEST_CASE("kill -9 at random moments always resumes from the newest complete checkpoint", "[learn][trainer][faults]") {
  const std::string dir = fresh_dir("kill");
  TrainConfig c = tiny(dir);
  c.steps = 800;
  c.checkpoint_every = 40;  // checkpoints often, so kills land inside their writes too
  c.log_every = 40;
  std::ofstream(dir + ".json") << train_config_json(c);
  std::mt19937 rng(7);
  const std::string cli = HEXNAV_CLI;
  int resumed = 0;
  for (int trial = 0; trial < 20; ++trial) {
    const bool have = !list_checkpoints(dir + "/checkpoints").empty();
    const pid_t pid = ::fork();
    REQUIRE(pid >= 0);
    if (pid == 0) {
      ::freopen("/dev/null", "w", stdout);
      ::freopen("/dev/null", "w", stderr);
      if (have) {
        ::execl(cli.c_str(), cli.c_str(), "train", "--resume", dir.c_str(), (char*)nullptr);
      } else {
        remove_tree(dir);  // never throws in the child; a folder left over fails the training, by name
        ::execl(cli.c_str(), cli.c_str(), "train", "--config", (dir + ".json").c_str(), "--size", "small",
                "--device", "cpu", "--no-progress", (char*)nullptr);
      }
      ::_exit(127);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(300 + rng() % 2500));
    ::kill(pid, SIGKILL);
    int status = 0;
    ::waitpid(pid, &status, 0);
    const auto checkpoints = list_checkpoints(dir + "/checkpoints");
    if (!checkpoints.empty()) {
      CHECK_NOTHROW(read_checkpoint(checkpoints.back()));
      resumed += have;
    }
  }
  INFO("trials that resumed a checkpoint: " << resumed);
  CHECK(resumed > 0);
  REQUIRE(!list_checkpoints(dir + "/checkpoints").empty());
  const TrainResult r = resume(dir);
  CHECK(r.env_steps == 800);
  remove_folder(dir);
  fs::remove(dir + ".json");
}

TEST_CASE("a checkpoint streamed in uneven pieces is the folder write_checkpoint writes, and an uncommitted one leaves nothing",
          "[learn][trainer][files]") {
  const std::string root = fresh_dir("stream");
  fs::create_directories(root);
  CheckpointBlobs blobs;
  std::vector<uint8_t> big(size_t(2 * kMaxCheckpointFileBytes + 5));  // three parts, the last of 5 bytes
  for (size_t i = 0; i < big.size(); ++i) big[i] = uint8_t(i * 2654435761u >> 24);
  blobs["a"] = big;
  blobs["b"] = {};  // an empty blob: one part of 0 bytes
  blobs["c"] = {1, 2, 3};
  const std::string whole = root + "/" + checkpoint_folder_name(1), streamed = root + "/" + checkpoint_folder_name(2);
  write_checkpoint(whole, blobs);
  {
    CheckpointWriter writer(streamed);
    for (size_t at = 0; at < big.size();) {  // pieces that straddle the part boundaries
      const size_t n = std::min(big.size() - at, size_t(1000003));
      writer.write("a", big.data() + at, n);
      at += n;
    }
    writer.write("b", nullptr, 0);
    writer.write("c", blobs["c"].data(), 3);
    CHECK_THROWS_WITH(writer.write("a", big.data(), 1), Catch::Contains("blob a written twice"));
    writer.commit();
  }
  CHECK(read_checkpoint(streamed) == blobs);
  CHECK(read_text(streamed + "/manifest.json") == read_text(whole + "/manifest.json"));
  {
    CheckpointWriter abandoned(root + "/" + checkpoint_folder_name(3));
    abandoned.write("a", big.data(), 100);
  }  // destroyed before its commit
  CHECK(list_checkpoints(root) == std::vector<std::string>{whole, streamed});
  CHECK(!fs::exists(root + "/.partial-" + checkpoint_folder_name(3)));
  remove_folder(root);
}

TEST_CASE("remove_tree removes a folder tree without following its links", "[learn][trainer][files]") {
  const fs::path root = fresh_dir("remove-tree");
  const fs::path outside = fs::path(fresh_dir("remove-tree-outside"));
  fs::create_directories(root / "a" / "b" / "c");
  fs::create_directories(outside);
  for (const fs::path& f : {root / "top.bin", root / "a" / "one", root / "a" / "b" / "c" / "deep"}) {
    std::ofstream(f) << "x";
  }
  std::ofstream(outside / "kept") << "kept";
  fs::create_directory_symlink(outside, root / "a" / "link");
  CHECK(remove_tree(root.string()).empty());
  CHECK(!fs::exists(fs::symlink_status(root)));
  CHECK(read_text((outside / "kept").string()) == "kept");  // the link went, not what it names
  CHECK(remove_tree(root.string()).empty());                // a missing path is no error
  // a path through a file cannot be removed, and the message names it
  const std::string through_file = (outside / "kept" / "below").string();
  const std::string failed = remove_tree(through_file);
  CHECK(failed.find(through_file) != std::string::npos);
  remove_folder(outside);
}

TEST_CASE("pruning keeps the newest checkpoints and removes the others with their parts", "[learn][trainer][files]") {
  const fs::path dir = fresh_dir("prune");
  for (int step : {100, 200, 300, 400}) {
    write_checkpoint((dir / checkpoint_folder_name(step)).string(), {{"agent", std::vector<uint8_t>(10, uint8_t(step))}});
  }
  prune_checkpoints(dir.string(), 2);
  const std::vector<std::string> kept = list_checkpoints(dir.string());
  REQUIRE(kept.size() == 2);
  CHECK(fs::path(kept[0]).filename() == "step-000000000300");
  CHECK(fs::path(kept[1]).filename() == "step-000000000400");
  CHECK(read_checkpoint(kept[1]).at("agent") == std::vector<uint8_t>(10, uint8_t(400 % 256)));
  CHECK(!fs::exists(dir / "step-000000000100"));
  remove_folder(dir);
}
