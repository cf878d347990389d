#pragma once
// The evaluation protocol of DESIGN section 8 (`hexnav eval`, `hexnav
// sweep`): policies (learned checkpoints and the reference policies) run on
// each split's maps at each fixed difficulty, scored per split, difficulty
// and generator family; the report aggregates the runs of one label (the
// training seeds of one encoder) as mean and standard deviation, and is
// written as eval.json and eval.csv. Plain C++.
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "eval/episodes.h"
#include "eval/splits.h"

namespace hexnav::eval {

// What the protocol measures over a set of episodes.
struct Metrics {
  int64_t episodes = 0;
  int64_t successes = 0, collisions = 0, timeouts = 0;
  int64_t unreachable = 0;    // tasks without a path (the oracle's); 0 while the reachability rule is on
  double success_rate = 0;    // successes / episodes
  double efficiency = 0;      // mean path efficiency over the successful episodes; NaN without one
  double episode_length = 0;  // mean steps per episode
  double collision_rate = 0, timeout_rate = 0;
};

// Metrics of episodes[i] for i in `which` (oracle[i]: the oracle length, NaN = no path).
Metrics summarize(const std::vector<Episode>& episodes, const std::vector<double>& oracle,
                  const std::vector<int32_t>& which);

// One policy to evaluate: a learned checkpoint of one run, or a reference.
struct PolicyEntry {
  std::string label;        // its line in the figures; runs of one label are aggregated (training seeds)
  bool reference = false;   // a reference policy (drawn dashed)
  RunRecord run;            // the splits, budget and task settings it is evaluated with
  std::string checkpoint;   // learned: the checkpoint folder (recorded in the report)
  int32_t M = -1, K_cell = -1;  // HEX sizes it observes with, where it does (the truncation sweep)
  std::function<std::unique_ptr<Policy>()> make;  // builds the policy
};

struct ProtocolSettings {
  std::vector<Split> splits = {Split::id_seen, Split::id_unseen, Split::ood};
  std::vector<float> difficulties = {0.0f, 0.1f, 0.2f, 0.3f, 0.4f, 0.5f, 0.6f, 0.7f, 0.8f, 0.9f, 1.0f};
  int32_t episodes = 256;     // per split and difficulty (and run)
  int32_t maps = 256;         // distinct maps per split (split_map_keys)
  uint64_t seed = 0;          // the episodes' seed: the same tasks for every policy
  Backend backend = Backend::cpu;
  int32_t threads = 0;        // CPU threads (simulator, oracle, map generation), 0 = all cores
  bool goal_in_start_component = true;  // the reachability rule; off: tasks without a path are counted
  int32_t draw = 0;           // episodes per split and difficulty kept with their paths (contact sheets)
  bool progress = false;      // a line per split and difficulty on stderr
};

// One row of results: one entry, split, difficulty and family ("all" or a generator).
struct ResultRow {
  size_t entry = 0;
  Split split = Split::id_seen;
  float difficulty = 0;
  std::string family;
  Metrics metrics;
};

// Episodes kept for the contact sheets, with their maps and oracle lengths.
struct DrawnEpisodes {
  size_t entry = 0;
  Split split = Split::id_seen;
  float difficulty = 0;
  std::vector<Episode> episodes;
  std::vector<double> oracle;
  std::vector<std::shared_ptr<const Map>> maps;  // episodes[i].map indexes these
  std::vector<MapKey> keys;
};

struct EvalReport {
  ProtocolSettings settings;
  std::vector<PolicyEntry> entries;  // `make` left empty
  std::vector<ResultRow> rows;
  std::vector<DrawnEpisodes> drawn;
  double seconds = 0;
};

// Runs the protocol. Every entry of a label must be of one kind (reference
// or not). Throws hexnav::Error naming the entry, split or setting at fault.
EvalReport evaluate(const std::vector<PolicyEntry>& entries, const ProtocolSettings& settings);

// eval.json: settings, entries, per-run rows and, per label, split,
// difficulty and family the mean and standard deviation over its runs
// ("aggregate"), and per label and split the averages over difficulties
// ("averages"). Format "hexnav-eval/1".
std::string report_json(const EvalReport& report);
// eval.csv: one row per entry, split, difficulty and family.
std::string report_csv(const EvalReport& report);

// Contact sheets of the drawn episodes, one PNG per label and split
// (`dir`/episodes-<label>-<split>.png): rows are difficulties, each tile a
// map with the executed path, start, goal (its disc) and the oracle's path.
// Returns the files written.
std::vector<std::string> draw_contact_sheets(const EvalReport& report, const std::string& dir, int32_t tile_px = 200);

}  // namespace hexnav::eval
