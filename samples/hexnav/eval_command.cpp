#include "eval_command.h"

#include <sys/stat.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <filesystem>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/parallel.h"
#include "env/batch_env.h"
#include "eval/protocol.h"
#include "eval/saliency_image.h"
#include "figures.h"
#include "maps/generators.h"
#include "maps/map_io.h"
#include "render/raster_image.h"
#if defined(HEXNAV_WITH_TRAIN)
#include "learn/cpu_threads.h"
#include "learn/learned_policy.h"
#endif

namespace hexnav::cli {
namespace fs = std::filesystem;
namespace {

#if defined(HEXNAV_WITH_TRAIN)
// sweep's --M and --K-cell lists
std::vector<int32_t> parse_sizes(const std::string& text, const char* flag) {
  std::vector<int32_t> out;
  for (const std::string& item : split_commas(text)) {
    size_t used = 0;
    long v = 0;
    try {
      v = std::stol(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != item.size() || v < 1 || v > 4096) {
      throw Error(std::string(flag) + " \"" + text + "\": \"" + item + "\" is not a size in [1, 4096]");
    }
    out.push_back(int32_t(v));
  }
  if (out.empty()) throw Error(std::string(flag) + ": the list is empty");
  return out;
}
#endif

// Options shared by eval and sweep.
struct EvalOptions {
  std::vector<std::string> runs, checkpoints, labels;
  std::string splits = "id-seen,id-unseen,ood", difficulties = "0:1:0.1", device, out, references = "straight,random";
  std::string plot_script;
  int episodes = 256, maps = 256, draw = 0, threads = 0;
  uint64_t seed = 0;
  bool no_reachability = false, no_figures = false, quiet = false;
  // the setting of a reference-only evaluation (no --run)
  std::string generators = "forest,ruins", budget = "complex";
  int bounded_seeds = 1000, t_max = 256;
  std::vector<std::string> setting_flags_given;  // which of those flags the command line gave
  // sweep
  std::string sweep_M, sweep_K;
};

void add_shared_options(CLI::App* cmd, EvalOptions& o) {
  cmd->add_option("--splits", o.splits, "Comma-separated splits: id-seen, id-unseen, ood")->capture_default_str();
  cmd->add_option("--difficulties", o.difficulties, "Fixed difficulties: A:B:STEP or a list")->capture_default_str();
  cmd->add_option("--episodes", o.episodes, "Episodes per split and difficulty (one per environment)")
      ->check(CLI::Range(1, 1 << 20))
      ->capture_default_str();
  cmd->add_option("--maps", o.maps, "Distinct maps per split")->check(CLI::Range(1, 1 << 20))->capture_default_str();
  cmd->add_option("--seed", o.seed, "Episode seed (the same tasks for every policy)")
      ->check(seed_validator())
      ->capture_default_str();
  cmd->add_option("--device", o.device, "cuda or cpu (default: cuda where a device answers)")
      ->check(CLI::IsMember({"cuda", "cpu"}));
  cmd->add_option("--threads", o.threads, "CPU threads, 0 = all cores")->check(thread_count_validator())->capture_default_str();
  cmd->add_option("--out", o.out, "Output folder (created)")->required();
  cmd->add_option("--draw", o.draw, "Contact sheets of this many episodes per split and difficulty")
      ->check(CLI::Range(0, 64))
      ->capture_default_str();
  cmd->add_flag("--no-reachability", o.no_reachability,
                "Reachability rule off: goals from the whole free space (tasks without a path are counted)");
  cmd->add_flag("--no-figures", o.no_figures, "Write eval.json and eval.csv only");
  cmd->add_option("--plot-script", o.plot_script,
                  "A figure script run as: python3 SCRIPT EVAL_JSON OUT (default: python3 -m hexnav.plots eval OUT)");
  cmd->add_flag("--quiet", o.quiet, "No progress lines on stderr");
}

std::string default_device() { return cuda_available() ? "cuda" : "cpu"; }

eval::ProtocolSettings protocol_settings(const EvalOptions& o) {
  eval::ProtocolSettings s;
  s.splits = eval::parse_splits(o.splits);
  s.difficulties = eval::parse_difficulty_grid(o.difficulties);
  s.episodes = o.episodes;
  s.maps = o.maps;
  s.seed = o.seed;
  s.backend = (o.device.empty() ? default_device() : o.device) == "cuda" ? Backend::cuda : Backend::cpu;
  s.threads = o.threads;
  s.goal_in_start_component = !o.no_reachability;
  s.draw = o.draw;
  s.progress = !o.quiet;
  return s;
}

void check_out_folder(const std::string& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (!fs::is_directory(dir)) throw Error("--out " + dir + ": cannot create the folder" + (ec ? " (" + ec.message() + ")" : ""));
  write_file_atomically((fs::path(dir) / ".write-test").string(), "");
  fs::remove(fs::path(dir) / ".write-test", ec);
}

#if defined(HEXNAV_WITH_TRAIN)
eval::PolicyEntry learned_entry(const eval::RunRecord& run, const std::string& checkpoint, const std::string& label,
                                const std::string& device, int32_t M, int32_t K) {
  eval::PolicyEntry e;
  e.label = label.empty() ? run.encoder : label;
  e.run = run;
  e.checkpoint = learn::resolve_checkpoint(run.dir, checkpoint);
  e.M = M;
  e.K_cell = K;
  learn::LearnedPolicyOptions lo;
  lo.run_dir = run.dir;
  lo.checkpoint = e.checkpoint;
  lo.device = device;
  lo.M = M;
  lo.K_cell = K;
  // loaded now, so a bad checkpoint stops the command before any episode
  const std::shared_ptr<eval::Policy> loaded = learn::load_learned_policy(lo);
  e.make = [loaded]() -> std::unique_ptr<eval::Policy> {
    struct Shared final : eval::Policy {
      std::shared_ptr<eval::Policy> policy;
      void configure(EnvConfig& c) const override { policy->configure(c); }
      void step(BatchEnv& env, int32_t t) override { policy->step(env, t); }
    };
    auto shared = std::make_unique<Shared>();
    shared->policy = loaded;
    return shared;
  };
  return e;
}
#endif

[[noreturn]] [[maybe_unused]] void no_torch(const char* what) {
  throw Error(std::string(what) + " needs LibTorch: this hexnav was built without HEXNAV_TORCH (learned policies)");
}

std::vector<eval::RunRecord> read_runs(const EvalOptions& o) {
  if (!o.runs.empty() && !o.setting_flags_given.empty()) {
    throw Error(o.setting_flags_given.front() + " with --run: the runs' own splits (their config.json) decide the maps; " +
                "these flags set the maps of a reference-only evaluation (no --run)");
  }
  for (size_t i = 0; i < o.runs.size(); ++i) {
    for (size_t j = 0; j < i; ++j) {
      struct stat a, b;
      const bool same = ::stat(o.runs[i].c_str(), &a) == 0 && ::stat(o.runs[j].c_str(), &b) == 0 &&
                        a.st_dev == b.st_dev && a.st_ino == b.st_ino;
      if (o.runs[i] == o.runs[j] || same) {
        throw Error("--run " + o.runs[i] + " is given twice (as --run " + o.runs[j] +
                    "): one run would count as two seeds");
      }
    }
  }
  std::vector<eval::RunRecord> runs;
  for (const std::string& dir : o.runs) runs.push_back(eval::read_run_record(dir));
  if (!o.checkpoints.empty() && o.checkpoints.size() != o.runs.size()) {
    throw Error("--checkpoint given " + std::to_string(o.checkpoints.size()) + " times for " +
                std::to_string(o.runs.size()) + " --run folders (give one per run, in the same order, or none)");
  }
  if (!o.labels.empty() && o.labels.size() != o.runs.size()) {
    throw Error("--label given " + std::to_string(o.labels.size()) + " times for " + std::to_string(o.runs.size()) +
                " --run folders (give one per run, in the same order, or none)");
  }
  return runs;
}

void add_references(const EvalOptions& o, const eval::RunRecord& setting, std::vector<eval::PolicyEntry>* entries) {
  for (const std::string& name : split_commas(o.references)) {
    if (name == "none") continue;
    eval::PolicyEntry e;
    e.label = name;
    e.reference = true;
    e.run = setting;
    const uint64_t seed = o.seed;
    if (name == "straight") {
      e.make = [] { return eval::make_straight_policy(); };
    } else if (name == "random") {
      e.make = [seed] { return eval::make_random_policy(seed); };
    } else {
      throw Error("--references: unknown reference policy \"" + name + "\" (expected straight, random or none)");
    }
    entries->push_back(e);
  }
}

// The evaluation's figures: hexnav.plots eval (figures.h), or the script
// given; returns the line to print.
std::string draw_figures(const EvalOptions& o, const std::string& json_path, const std::string& out) {
  if (o.no_figures) return "figures: skipped (--no-figures)";
  const std::string log = (fs::path(out) / "figures.log").string();
  if (o.plot_script.empty()) return "figures: " + run_plots({"eval", out}, log);
  if (!fs::is_regular_file(o.plot_script)) return "figures: skipped (no figure script at " + o.plot_script + ")";
  std::string drawn;
  if (!run_python({o.plot_script, json_path, out}, log, &drawn))
    return "figures: skipped (the figure script failed; see " + log + ")";
  return "figures: " + drawn;
}

void write_report(const EvalOptions& o, const eval::EvalReport& report, const std::string& name) {
  const std::string json_path = (fs::path(o.out) / (name + ".json")).string();
  write_file_atomically(json_path, eval::report_json(report));
  write_file_atomically((fs::path(o.out) / (name + ".csv")).string(), eval::report_csv(report));
  std::cout << "wrote " << json_path << " and " << name << ".csv (" << report.rows.size() << " rows, "
            << report.seconds << " s)\n";
  for (const std::string& f : eval::draw_contact_sheets(report, o.out)) std::cout << "contact sheet: " << f << "\n";
  std::cout << draw_figures(o, json_path, o.out) << "\n";  // run_python cut its trailing blanks
}

int run_eval(const EvalOptions& o) {
  const eval::ProtocolSettings settings = protocol_settings(o);
  const std::vector<eval::RunRecord> runs = read_runs(o);
  check_output_not_input(o.out, {}, o.runs);
  check_out_folder(o.out);
  std::vector<eval::PolicyEntry> entries;
  const std::string device = settings.backend == Backend::cuda ? "cuda" : "cpu";
#if defined(HEXNAV_WITH_TRAIN)
  if (!runs.empty()) learn::set_cpu_threads(resolve_threads(o.threads));  // not ATen's default, OMP_NUM_THREADS
#endif
  for (size_t i = 0; i < runs.size(); ++i) {
#if defined(HEXNAV_WITH_TRAIN)
    entries.push_back(learned_entry(runs[i], o.checkpoints.empty() ? "" : o.checkpoints[i],
                                    o.labels.empty() ? "" : o.labels[i], device, -1, -1));
#else
    (void)device;
    no_torch("evaluating --run");
#endif
  }
  eval::RunRecord setting;
  if (!runs.empty()) {
    setting = runs.front();  // the references run on the first run's splits
  } else {
    setting.regime = "bounded";
    setting.generators = split_commas(o.generators);
    setting.budget = o.budget;
    setting.bounded_seeds = o.bounded_seeds;
    setting.t_max = o.t_max;
    for (const std::string& g : setting.generators) {
      if (!is_generator(g)) throw Error("--generators: unknown generator \"" + g + "\"");
    }
  }
  add_references(o, setting, &entries);
  if (entries.empty()) throw Error("nothing to evaluate: give --run folders or reference policies");
  write_report(o, eval::evaluate(entries, settings), "eval");
  return kExitOk;
}

int run_sweep(const EvalOptions& o) {
#if defined(HEXNAV_WITH_TRAIN)
  eval::ProtocolSettings settings = protocol_settings(o);
  if (o.runs.size() != 1) throw Error("sweep: give exactly one --run");
  const std::vector<eval::RunRecord> runs = read_runs(o);
  const std::vector<int32_t> Ms = parse_sizes(o.sweep_M, "--M"), Ks = parse_sizes(o.sweep_K, "--K-cell");
  check_output_not_input(o.out, {}, o.runs);
  check_out_folder(o.out);
  learn::set_cpu_threads(resolve_threads(o.threads));
  const std::string device = settings.backend == Backend::cuda ? "cuda" : "cpu";
  std::vector<eval::PolicyEntry> entries;
  for (int32_t M : Ms) {
    for (int32_t K : Ks) {
      const std::string label = "M=" + std::to_string(M) + " K_cell=" + std::to_string(K);
      entries.push_back(learned_entry(runs[0], o.checkpoints.empty() ? "" : o.checkpoints[0], label, device, M, K));
    }
  }
  write_report(o, eval::evaluate(entries, settings), "sweep");
  return kExitOk;
#else
  (void)o;
  no_torch("sweep");
#endif
}

struct ExplainOptions {
  std::string run, checkpoint, map_file, out;
  std::vector<float> agent, goal;
  int size = 600;
};

int run_explain(const ExplainOptions& o) {
#if defined(HEXNAV_WITH_TRAIN)
  for (const auto& [v, flag] : {std::pair<const std::vector<float>*, const char*>{&o.agent, "--agent"}, {&o.goal, "--goal"}}) {
    if (v->size() != 2 || !std::isfinite((*v)[0]) || !std::isfinite((*v)[1]) || (*v)[0] < 0 || (*v)[0] > 1 ||
        (*v)[1] < 0 || (*v)[1] > 1) {
      throw Error(std::string(flag) + " takes two finite numbers X Y in [0, 1]");
    }
  }
  if (o.agent == o.goal) throw Error("--agent and --goal are the same point (the observation needs a direction)");
  const Map map = load_map(o.map_file);
  check_output_not_input(o.out, {o.map_file}, {o.run, o.checkpoint});
  learn::set_cpu_threads(resolve_threads(0));
  learn::LearnedPolicyOptions lo;
  lo.run_dir = o.run;
  lo.checkpoint = o.checkpoint;
  const eval::RunRecord run = eval::read_run_record(o.run);
  const eval::Saliency s = learn::policy_saliency(lo, map, {o.agent[0], o.agent[1]}, {o.goal[0], o.goal[1]});
  char title[256];
  std::snprintf(title, sizeof title, "%s saliency of log pi(a|s): action (%.2f, %.2f), log pi %.2f", run.encoder.c_str(),
                double(s.action.x), double(s.action.y), s.log_prob);
  write_png(eval::render_saliency(map, s, title, o.size), o.out);
  double total = 0;
  for (float v : s.triangle) total += v;
  std::cout << "wrote " << o.out << ": " << run.encoder << " (" << learn::resolve_checkpoint(o.run, o.checkpoint)
            << "), action (" << s.action.x << ", " << s.action.y << "), gradient magnitude summed over triangles "
            << total << "\n";
  return kExitOk;
#else
  (void)o;
  no_torch("explain");
#endif
}

}  // namespace

void add_eval_commands(CLI::App& app, Action* action) {
  {
    auto o = std::make_shared<EvalOptions>();
    CLI::App* cmd = app.add_subcommand(
        "eval", "Evaluate trained runs and the reference policies by split, difficulty and family (DESIGN section 8)");
    cmd->add_option("--run", o->runs, "A training run's folder (repeat for several runs: seeds of one label are aggregated)");
    cmd->add_option("--checkpoint", o->checkpoints, "Checkpoint folder per --run, in order (default: the newest)");
    cmd->add_option("--label", o->labels, "Label per --run, in order (default: the run's encoder)");
    cmd->add_option("--references", o->references, "Reference policies: straight, random, or none")->capture_default_str();
    add_shared_options(cmd, *o);
    // without --run: the setting of the reference policies (env/settings.h)
    add_setting_option(cmd, "generators", &o->generators);
    add_setting_option(cmd, "budget", &o->budget);
    add_setting_option(cmd, "bounded_seeds", &o->bounded_seeds)->check(CLI::Range(1, 1 << 24));
    add_setting_option(cmd, "t_max", &o->t_max)->check(CLI::Range(1, 1 << 20));
    cmd->callback([o, action, cmd] {
      for (const char* flag : {"--generators", "--budget", "--bounded-seeds", "--t-max"}) {
        if (cmd->count(flag)) o->setting_flags_given.push_back(flag);
      }
      *action = [o] { return run_eval(*o); };
    });
  }
  {
    auto o = std::make_shared<EvalOptions>();
    o->splits = "id-unseen";
    o->references = "none";
    CLI::App* cmd = app.add_subcommand(
        "sweep", "Deployment-time truncation sweep: one HEX checkpoint evaluated at other M and K_cell (appendix D.3)");
    cmd->add_option("--run", o->runs, "The training run's folder")->required();
    cmd->add_option("--checkpoint", o->checkpoints, "Checkpoint folder (default: the newest)");
    cmd->add_option("--M", o->sweep_M, "Cells kept, comma-separated (e.g. 4,8,16,24)")->required();
    cmd->add_option("--K-cell", o->sweep_K, "Triangles kept per cell, comma-separated (e.g. 4,8,16,32,64)")->required();
    add_shared_options(cmd, *o);
    cmd->callback([o, action] { *action = [o] { return run_sweep(*o); }; });
  }
  {
    auto o = std::make_shared<ExplainOptions>();
    CLI::App* cmd = app.add_subcommand(
        "explain", "Saliency of one observation: |d log pi(a|s) / d triangle features| per triangle and cell, as PNG");
    cmd->add_option("--run", o->run, "The training run's folder")->required();
    cmd->add_option("--checkpoint", o->checkpoint, "Checkpoint folder (default: the newest)");
    cmd->add_option("--map", o->map_file, "Map file (hexnav-map/1 or GeoJSON)")->required();
    cmd->add_option("--agent", o->agent, "Agent position X Y")->expected(2)->required();
    cmd->add_option("--goal", o->goal, "Goal position X Y")->expected(2)->required();
    cmd->add_option("-o,--out", o->out, "Output PNG")->required();
    cmd->add_option("--size", o->size, "Side of one panel, pixels")->check(CLI::Range(64, 4096))->capture_default_str();
    cmd->callback([o, action] { *action = [o] { return run_explain(*o); }; });
  }
}

}  // namespace hexnav::cli
