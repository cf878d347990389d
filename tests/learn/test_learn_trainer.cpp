// The training loop: exact resume, faults (divergence, unwritable folders,
// kill -9 at random moments), and the replay's bookkeeping. CPU, small size.
#include "learn_test_util.h"

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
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
  // the run folder holds what it promises
  for (const char* f : {"config.json", "metrics.csv", "curves.png", "map_ids.json", "model.txt"}) {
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
