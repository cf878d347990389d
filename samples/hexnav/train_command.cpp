#include "train_command.h"

#include <torch/cuda.h>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <set>
#include <sstream>

#include "core/error.h"
#include "env/batch_env.h"
#include "figures.h"
#include "learn/parameter_report.h"
#include "learn/trainer.h"

namespace hexnav::cli {
namespace {

// The largest count a step, batch or interval flag takes (1e12, far past
// any run: input beyond it is refused rather than saturated)
constexpr int64_t kMaxCount = 1000000000000;

struct TrainOptions {
  learn::TrainConfig config;
  std::string encoder = "hex-pma", size = "paper", device, config_file, resume, generators = "forest,ruins";
  bool dry_run = false, no_progress = false;
  int32_t nproc = 0;                      // --nproc: launch this many ranks here
  learn::DistributedOptions distributed;  // --dist-backend, --dist-timeout, --time-collectives
};

// This process's own command line (/proc/self/cmdline), for --nproc to run again.
std::vector<std::string> own_command_line() {
  std::ifstream in("/proc/self/cmdline", std::ios::binary);
  std::vector<std::string> out;
  for (std::string arg; std::getline(in, arg, '\0');) out.push_back(arg);
  return out;
}

// The command line without --nproc and its value (the ranks' command line).
std::vector<std::string> without_nproc(const std::vector<std::string>& argv) {
  std::vector<std::string> out;
  for (size_t i = 0; i < argv.size(); ++i) {
    if (argv[i] == "--nproc") {
      ++i;
      continue;
    }
    if (argv[i].rfind("--nproc=", 0) == 0) continue;
    out.push_back(argv[i]);
  }
  return out;
}

// An eager LibTorch update allocates and frees the same few-hundred-kB
// tensors thousands of times a second. glibc's defaults give blocks above
// its mmap threshold back to the kernel at once, so every update paid page
// faults and page clearing (a fifth of a small CPU update's time). Keep
// freed memory in the process instead; the resident set stays bounded by
// the largest update's working set.
void keep_freed_memory() {
#if defined(__GLIBC__)
  mallopt(M_MMAP_THRESHOLD, 256 << 20);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  mallopt(M_TOP_PAD, 64 << 20);
#endif
}

// A run a signal stopped: where it stands and how to go on; exit status 130
// (the shell's for an interrupted command).
// The run's training curves (RUN/curves.png) from hexnav.plots; the line to print.
std::string draw_curves(const std::string& run_dir) {
  const std::string png = (std::filesystem::path(run_dir) / "curves.png").string();
  return "curves: " + run_plots({"train", run_dir, "-o", png},
                                (std::filesystem::path(run_dir) / "curves.log").string());
}

int stopped_by_signal(const std::string& run_dir, const learn::TrainResult& r) {
  std::cerr << draw_curves(run_dir) << "\n";
  std::cerr << "stopped by a signal at " << r.env_steps << " environment steps (" << r.updates
            << " updates); checkpoint " << r.last_checkpoint << " written: continue with hexnav train --resume "
            << run_dir << "\n";
  return 130;
}

int run_train(CLI::App* cmd, TrainOptions& o) {
  keep_freed_memory();
  learn::validate(o.distributed);
  learn::DataParallel parallel;
  parallel.launch = learn::launch_from_environment();
  parallel.options = o.distributed;
  if (o.nproc > 0 && !o.dry_run) {
    if (parallel.launch) {
      throw Error("--nproc " + std::to_string(o.nproc) + " inside a launch (RANK and WORLD_SIZE are set, e.g. by " +
                  "torchrun): one launcher at a time");
    }
    return learn::launch_local_processes(o.nproc, without_nproc(own_command_line()), o.distributed.timeout_seconds);
  }
  if (!o.resume.empty()) {
    // a resume continues the run's own settings (its config.json): what it
    // cannot change is refused, not ignored
    const std::set<std::string> resumable = {"--resume",  "--steps",        "--no-progress",      "--nproc",
                                             "--dist-backend", "--dist-timeout", "--time-collectives"};
    for (const CLI::Option* option : cmd->get_options()) {
      const std::string name = option->get_lnames().empty() ? option->get_name() : "--" + option->get_lnames().front();
      if (option->count() == 0 || resumable.count(name)) continue;
      throw Error(name + " with --resume: a resume keeps every setting of " + o.resume +
                  "/config.json; it takes only --steps (past the run's own) and --no-progress (and a launch's flags)");
    }
    const int64_t steps = cmd->count("--steps") ? o.config.steps : 0;
    const learn::TrainResult r = learn::resume(o.resume, steps, parallel);
    if (r.world_size > 1 && parallel.launch->rank != 0) return kExitOk;  // rank 0 speaks for the run
    if (r.stopped) return stopped_by_signal(o.resume, r);
    std::cout << "resumed " << o.resume << " to " << r.env_steps << " environment steps (" << r.updates
              << " updates, " << r.wall_seconds << " s in all); curriculum mean " << r.curriculum_mean
              << ", success " << r.success_rate << "; run folder " << o.resume << "\n"
              << draw_curves(o.resume) << "\n";
    return kExitOk;
  }
  // defaults, then the size's budgets, then the file, then the flags given
  learn::TrainConfig given = o.config;
  learn::TrainConfig c;
  c.size = learn::parse_model_size(o.size);
  if (c.size == learn::ModelSize::small) c = learn::small_train_config(c);
  if (!o.config_file.empty()) {
    std::ifstream in(o.config_file);
    if (!in) throw Error("--config " + o.config_file + ": cannot read it");
    std::stringstream text;
    text << in.rdbuf();
    c = learn::train_config_from_json(text.str(), c);
  }
  if (cmd->count("--encoder") || o.config_file.empty()) c.encoder = learn::parse_encoder_kind(o.encoder);
  if (!o.device.empty()) {
    c.device = o.device;
  } else if (o.config_file.empty()) {
    c.device = torch::cuda::is_available() ? "cuda" : "cpu";
  }
  if (cmd->count("--generators")) c.generators = split_commas(o.generators);
#define HEXNAV_TAKE(flag, field) \
  if (cmd->count(flag)) c.field = given.field;
  HEXNAV_TAKE("--steps", steps)
  HEXNAV_TAKE("--envs", envs)
  HEXNAV_TAKE("--seed", seed)
  HEXNAV_TAKE("--out", out)
  HEXNAV_TAKE("--regime", regime)
  HEXNAV_TAKE("--budget", budget)
  HEXNAV_TAKE("--pool-size", pool_size)
  HEXNAV_TAKE("--refresh-steps", refresh_steps)
  HEXNAV_TAKE("--bounded-seeds", bounded_seeds)
  HEXNAV_TAKE("--t-max", t_max)
  HEXNAV_TAKE("--fixed-difficulty", fixed_difficulty)
  HEXNAV_TAKE("--no-sight-probability", no_sight_probability)
  HEXNAV_TAKE("--threads", num_threads)
  HEXNAV_TAKE("--batch", batch)
  HEXNAV_TAKE("--updates-per-transition", updates_per_transition)
  HEXNAV_TAKE("--replay", replay)
  HEXNAV_TAKE("--warmup", warmup)
  HEXNAV_TAKE("--actor-lr", actor_lr)
  HEXNAV_TAKE("--critic-lr", critic_lr)
  HEXNAV_TAKE("--alpha-lr", alpha_lr)
  HEXNAV_TAKE("--tau", tau)
  HEXNAV_TAKE("--target-entropy", target_entropy)
  HEXNAV_TAKE("--discount-steps", discount_steps)
  HEXNAV_TAKE("--hindsight-fraction", hindsight_fraction)
  HEXNAV_TAKE("--n-step", n_step)
  HEXNAV_TAKE("--log-every", log_every)
  HEXNAV_TAKE("--checkpoint-every", checkpoint_every)
  HEXNAV_TAKE("--keep-checkpoints", keep_checkpoints)
  HEXNAV_TAKE("--zero-geometry", zero_geometry)
  HEXNAV_TAKE("--initial-alpha", initial_alpha)
  HEXNAV_TAKE("--discount-start", discount_start)
  HEXNAV_TAKE("--discount-end", discount_end)
  HEXNAV_TAKE("--cuda-graph", cuda_graph)
  HEXNAV_TAKE("--precision", precision)
  HEXNAV_TAKE("--token-capacity", token_capacity)
  HEXNAV_TAKE("--fewer-passes", fewer_passes)
  HEXNAV_TAKE("--overlap-actor", overlap_actor)
#undef HEXNAV_TAKE
  if (o.no_progress) c.progress = false;
  if (o.dry_run) {
    if (c.out.empty()) c.out = "(dry run)";
    learn::validate(c);
    const learn::ParameterReport r = learn::parameter_report(c.encoder, learn::model_config(c.size));
    std::cout << learn::format_parameter_report(r) << "\n" << learn::train_config_json(c) << "\n";
    return kExitOk;
  }
  const learn::TrainResult r = learn::train(c, parallel);
  if (r.world_size > 1 && parallel.launch->rank != 0) return kExitOk;  // rank 0 speaks for the run
  if (r.stopped) return stopped_by_signal(c.out, r);
  std::cout << "trained " << learn::encoder_kind_name(c.encoder) << " for " << r.env_steps << " environment steps ("
            << r.updates << " updates) in " << r.wall_seconds << " s"
            << (r.world_size > 1 ? " on " + std::to_string(r.world_size) + " ranks (" + r.backend + ")" : std::string())
            << "; curriculum mean " << r.curriculum_mean
            << ", success " << r.success_rate << "; run folder " << c.out << " (metrics.csv, checkpoints/)\n"
            << draw_curves(c.out) << "\n";
  return kExitOk;
}

}  // namespace

void add_train_command(CLI::App& app, Action* action) {
  auto o = std::make_shared<TrainOptions>();
  learn::TrainConfig& c = o->config;
  CLI::App* cmd = app.add_subcommand("train", "Train a SAC agent on the simulator (DESIGN section 5), or resume a run");
  cmd->add_option("--encoder", o->encoder, "hex-pma, hex-attn, transformer, impala or impoola")
      ->check(CLI::IsMember({"hex-pma", "hex-attn", "transformer", "impala", "impoola"}))
      ->capture_default_str();
  cmd->add_option("--size", o->size, "Network size: paper (Table 5) or small (tests, CPU runs)")
      ->check(CLI::IsMember({"paper", "small"}))
      ->capture_default_str();
  cmd->add_option("--device", o->device, "cuda or cpu (default: cuda where a device answers)")
      ->check(CLI::IsMember({"cuda", "cpu"}));
  cmd->add_option("--config", o->config_file, "A JSON file of settings (the names of config.json)");
  cmd->add_option("--resume", o->resume, "Continue the run in this folder from its newest complete checkpoint");
  cmd->add_flag("--dry-run", o->dry_run, "Print the parameter counts and the resolved settings, train nothing");
  cmd->add_flag("--no-progress", o->no_progress, "No progress line on stderr");
  cmd->add_option("--out", c.out, "The run folder (created; must not hold a run)");
  cmd->add_option("--steps", c.steps, "Environment steps (transitions) in all")->check(whole_number_validator(1, kMaxCount))->capture_default_str();
  add_setting_option(cmd, "num_envs", &c.envs, "--envs");
  cmd->add_option("--seed", c.seed, "Training seed")->check(seed_validator())->capture_default_str();
  // the environment's settings: help, ranges and words from env/settings.h
  add_setting_option(cmd, "regime", &c.regime);
  add_setting_option(cmd, "generators", &o->generators);
  add_setting_option(cmd, "budget", &c.budget);
  add_setting_option(cmd, "pool_size", &c.pool_size);
  add_setting_option(cmd, "refresh_steps", &c.refresh_steps);
  add_setting_option(cmd, "bounded_seeds", &c.bounded_seeds);
  add_setting_option(cmd, "t_max", &c.t_max);
  add_setting_option(cmd, "fixed_difficulty", &c.fixed_difficulty)->check(CLI::Range(-1.0f, 1.0f));
  add_setting_option(cmd, "no_sight_probability", &c.no_sight_probability);
  cmd->add_option("--threads", c.num_threads, "CPU threads (simulator and LibTorch), 0 = all cores")->capture_default_str();
  cmd->add_option("--batch", c.batch, "Transitions per update")->check(whole_number_validator(1, kMaxCount))->capture_default_str();
  cmd->add_option("--updates-per-transition", c.updates_per_transition, "Replay ratio / batch")->capture_default_str();
  cmd->add_option("--replay", c.replay, "Replay capacity, transitions")->check(whole_number_validator(1, kMaxCount))->capture_default_str();
  cmd->add_option("--warmup", c.warmup, "Transitions of uniform actions before learning")->check(whole_number_validator(0, kMaxCount))->capture_default_str();
  cmd->add_option("--actor-lr", c.actor_lr, "Actor learning rate")->capture_default_str();
  cmd->add_option("--critic-lr", c.critic_lr, "Critic learning rate")->capture_default_str();
  cmd->add_option("--alpha-lr", c.alpha_lr, "Temperature learning rate")->capture_default_str();
  cmd->add_option("--tau", c.tau, "Polyak factor of the target critics")->capture_default_str();
  cmd->add_option("--target-entropy", c.target_entropy, "Target entropy")->capture_default_str();
  cmd->add_option("--initial-alpha", c.initial_alpha, "Temperature at the start")->capture_default_str();
  cmd->add_option("--discount-start", c.discount_start, "Discount at environment step 0")->capture_default_str();
  cmd->add_option("--discount-end", c.discount_end, "Discount from --discount-steps on")->capture_default_str();
  cmd->add_option("--cuda-graph", c.cuda_graph,
                  "CUDA, one process: replay each update as a captured CUDA graph (false: eager, packed slots)")
      ->capture_default_str();
  cmd->add_option("--fewer-passes", c.fewer_passes,
                  "The actor and temperature losses reuse the critic loss's encoding of x and the actor loss's "
                  "log pi (two encoder passes fewer an update; false: CleanRL's order)")
      ->capture_default_str();
  cmd->add_option("--overlap-actor", c.overlap_actor,
                  "With --fewer-passes true: the actor loss reads the critic from before its step, and on CUDA "
                  "runs beside the critic's backward pass")
      ->capture_default_str();
  cmd->add_option("--token-capacity", c.token_capacity,
                  "HEX-PMA, graphed update: triangle tokens per observation its batch pools; a fuller batch drops "
                  "its lowest-ranked triangles (metrics.csv: dropped_triangles)")
      ->check(whole_number_validator(1, 1536))
      ->capture_default_str();
  cmd->add_option("--precision", c.precision,
                  "CUDA networks' maths: fp32, tf32 (TensorFloat-32) or bf16 (bfloat16 autocast, LibTorch 2.x)")
      ->check(CLI::IsMember({"fp32", "tf32", "bf16"}))
      ->capture_default_str();
  cmd->add_option("--discount-steps", c.discount_steps, "Environment steps of the discount schedule 0.975 -> 0.99")
      ->check(whole_number_validator(1, kMaxCount))->capture_default_str();
  cmd->add_option("--hindsight-fraction", c.hindsight_fraction,
                  "Share of sampled transitions relabelled with a goal their episode reached later (HER), 0 to 1")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  cmd->add_option("--n-step", c.n_step,
                  "Transitions per target before it bootstraps (n-step returns; 1 = one-step, as the paper)")
      ->check(CLI::Range(1, int(learn::kMaxNStep)))
      ->capture_default_str();
  cmd->add_option("--log-every", c.log_every, "Environment steps between metrics rows")->check(whole_number_validator(1, kMaxCount))->capture_default_str();
  cmd->add_option("--checkpoint-every", c.checkpoint_every, "Environment steps between checkpoints")
      ->check(whole_number_validator(1, kMaxCount))->capture_default_str();
  cmd->add_option("--keep-checkpoints", c.keep_checkpoints, "Checkpoints kept")->capture_default_str();
  cmd->add_flag("--zero-geometry", c.zero_geometry,
                "Control run: the encoders see no geometry (triangle features, masks, cell centres, rasters zeroed)");
  cmd->add_option("--nproc", o->nproc,
                  "Data-parallel: run N ranks on this host (torchrun's variables, a store served here); "
                  "envs and batch are split among them")
      ->check(CLI::Range(1, learn::kMaxWorldSize));
  cmd->add_option("--dist-backend", o->distributed.backend,
                  "Data-parallel reduction: auto (NCCL on CUDA where built in, else Gloo), nccl or gloo")
      ->check(CLI::IsMember({"auto", "nccl", "gloo"}))
      ->capture_default_str();
  cmd->add_option("--dist-timeout", o->distributed.timeout_seconds,
                  "Data-parallel: seconds after which a rank that died or hangs stops the others")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_flag("--time-collectives", o->distributed.time_collectives,
                "Data-parallel: time the all-reduces against the update (collectives.json in the run folder)");
  cmd->callback([cmd, o, action] { *action = [cmd, o] { return run_train(cmd, *o); }; });
}

}  // namespace hexnav::cli
