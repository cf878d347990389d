#pragma once
// The evaluation splits of DESIGN section 8, on the maps a training run
// recorded: ID-Seen (the maps the run trained on: its bounded pool, or the
// map ids an unbounded run recorded in map_ids.json), ID-Unseen (the
// training generators at the held-out map seeds 2^63 + n) and OOD (the
// other generators, at the same held-out seeds). Plain C++: no LibTorch.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "env/config.h"
#include "maps/map.h"

namespace hexnav::eval {

enum class Split { id_seen, id_unseen, ood };

// "id-seen", "id-unseen", "ood".
std::string split_name(Split split);
// The inverse; throws hexnav::Error naming the value and the accepted names.
Split parse_split(const std::string& name);
// A comma-separated list ("id-seen,ood"); empty items are an error, as is a
// repeated split.
std::vector<Split> parse_splits(const std::string& list);

// Difficulties: "A:B:STEP" (A, A + STEP, ... up to B inclusive, within a
// rounding of STEP / 1000; STEP > 0) or a comma-separated list. Every value
// must lie in [0, 1]; the grid may not be empty nor hold a value twice.
// Throws hexnav::Error naming the text and the rule it broke.
std::vector<float> parse_difficulty_grid(const std::string& text);

// What the evaluation needs of a training run: its config.json settings and
// map_ids.json (no LibTorch: the learner's own parser is not needed here).
struct RunRecord {
  std::string dir;                      // the run folder ("" for a run described by flags)
  std::string encoder = "hex-pma";      // config.json "encoder"
  std::string size = "paper";           // "paper" / "small"
  uint64_t seed = 0;                    // the training seed (its unbounded map stream)
  std::string regime = "unbounded";     // "bounded" / "unbounded"
  std::vector<std::string> generators = {"forest", "ruins"};  // training generators
  std::string budget = "complex";
  int32_t bounded_seeds = 1000;         // bounded: seeds 0 .. bounded_seeds - 1 of each generator
  int32_t t_max = 256;                  // episode length limit of the run
  float no_sight_probability = 0.5f;    // the reset sampler's line-of-sight coin, times t
  bool zero_geometry = false;  // a control run (the learned policy applies it too)
  std::vector<int32_t> map_ids;         // map_ids.json, sorted ascending (unbounded: stream indices)
};

// Reads `dir`/config.json and `dir`/map_ids.json. Throws hexnav::Error
// naming the folder and what is missing or wrong (no such folder, no
// config.json, not JSON, a setting of the wrong type, an unknown generator,
// map_ids.json missing for an unbounded run or not a list of ids).
RunRecord read_run_record(const std::string& dir);

// One map of a split: its family and seed, and for ID-Seen the run's id.
struct MapKey {
  std::string generator;
  uint64_t seed = 0;
  int64_t training_id = -1;  // ID-Seen: the map id the run recorded (bounded: g * bounded_seeds + i)

  bool same_map(const MapKey& o) const { return generator == o.generator && seed == o.seed; }
};

// Every map the run trained on (bounded: its whole pool; unbounded: the
// recorded ids), in id order. ID-Seen draws from these.
std::vector<MapKey> training_map_keys(const RunRecord& run);

// The generators a run did not train on: the eight families of
// generator_names() minus the training ones (the test family wall-gap is
// never OOD).
std::vector<std::string> ood_generators(const RunRecord& run);

// The maps of `split` for `run`, at most `max_maps` of them, deterministic:
//   id-seen: evenly spaced over training_map_keys (all of them when fewer);
//   id-unseen: map n = 0 .. max_maps - 1 of the held-out stream, generator
//              generators[n mod G], seed 2^63 + n (env/config.h stream_map_seed);
//   ood: the same over ood_generators(run).
// Throws hexnav::Error where the split has no map (an unbounded run that
// recorded none, a run trained on every family asked for OOD).
std::vector<MapKey> split_map_keys(const RunRecord& run, Split split, int32_t max_maps);

// The maps of `keys` (generate_map at `budget`), over `threads` cores
// (0 = all), in order.
std::vector<std::shared_ptr<const Map>> generate_split_maps(const std::vector<MapKey>& keys, const Budget& budget,
                                                            int32_t threads = 0);

}  // namespace hexnav::eval
