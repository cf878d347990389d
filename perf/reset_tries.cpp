// hexnav_reset_tries: how many tries the reset sampler needs, on the
// benchmark's maps (forest and ruins, complex budget) with the difficulty
// the curriculum draws under random actions (mean 0). A step waits for its
// slowest reset, so the figure that matters is the worst reset among the
// resets of one step: printed for the resets per step of each batch size,
// as tries (one thread per reset) and as rounds of a group of 1, 2 or 4
// warps per reset (32 W tries a round, kernels/env_step_kernel.cuh). Also
// times the sequential sampler (sample_start_goal) on one thread: ns per
// reset and per try.
#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <vector>

#include "core/parallel.h"
#include "env/batch_logic.h"
#include "maps/generators.h"
#include "maps/prepared.h"

using namespace hexnav;

namespace {

// Rounds a group of `width` threads runs for a reset that made `tries` tries
// (a round: `width` consecutive attempts).
int32_t group_rounds(int32_t tries, int32_t width) { return (tries + width - 1) / width; }

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"hexnav_reset_tries: tries per reset of the reset sampler"};
  int maps = 200, resets = 200000;
  double reset_rate = 0.017;  // resets per env-step measured by hexnav_bench under random actions
  app.add_option("--maps", maps, "maps (half forest, half ruins, complex budget)")->check(CLI::Range(2, 100000));
  app.add_option("--resets", resets, "resets to draw")->check(CLI::Range(1000, 100000000));
  app.add_option("--reset-rate", reset_rate, "resets per env-step")->check(CLI::Range(1e-6, 1.0));
  CLI11_PARSE(app, argc, argv);

  std::vector<PreparedMap> prepared(static_cast<size_t>(maps));
  parallel_for(maps, 0, [&](int64_t i) {
    prepared[size_t(i)] = prepare_map(generate_map(i % 2 == 0 ? "forest" : "ruins", uint64_t(i / 2),
                                                   parse_budget("complex")));
  });
  std::vector<MapView> views;
  for (const PreparedMap& p : prepared) views.push_back(view_of(p));

  const StepParams sp;
  // one thread, the sampler as the CPU backend runs it; the counts cost nothing
  std::vector<int32_t> tries(static_cast<size_t>(resets));
  float checksum = 0;
  const auto t0 = std::chrono::steady_clock::now();
  for (int32_t r = 0; r < resets; ++r) {
    const RngStream rng{1, uint32_t(r)};
    const float t = draw_difficulty(rng, 0, /*curriculum_mean=*/0.0f, -1.0f);
    const MapView& m = views[size_t(r) % views.size()];
    const StartGoal sg = sample_start_goal(
        m, rng, 0, t, sp, [&](Vec2 p, Vec2 q) { return segment_blocked_grid(m, p, q); }, &tries[size_t(r)]);
    checksum += sg.start.x + sg.goal.y;
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  double mean = 0;
  for (int32_t k : tries) mean += k;
  std::vector<int32_t> sorted = tries;
  std::sort(sorted.begin(), sorted.end());
  auto quantile = [&](double q) { return sorted[std::min(sorted.size() - 1, size_t(q * double(sorted.size())))]; };
  std::printf("%d resets over %d maps: tries mean %.2f, median %d, p99 %d, p99.99 %d, max %d\n", resets, maps,
              mean / resets, quantile(0.5), quantile(0.99), quantile(0.9999), sorted.back());
  std::printf("sequential sampler, one thread: %.0f ns per reset, %.0f ns per try (checksum %.3f)\n",
              1e9 * seconds / resets, 1e9 * seconds / mean, checksum);
  std::printf("%9s %14s %18s %30s\n", "B", "resets/step", "worst tries/step", "worst rounds/step (1, 2, 4 warps)");
  for (int64_t B : {1024, 4096, 16384, 65536, 262144}) {
    const int64_t group = std::max<int64_t>(1, int64_t(double(B) * reset_rate + 0.5));
    double worst_tries = 0, worst_rounds[3] = {0, 0, 0};
    int64_t groups = 0;
    for (int64_t i = 0; i + group <= resets; i += group, ++groups) {
      int32_t wt = 0;
      for (int64_t j = i; j < i + group; ++j) wt = std::max(wt, tries[size_t(j)]);
      worst_tries += wt;
      for (int k = 0; k < 3; ++k) worst_rounds[k] += group_rounds(wt, 32 << k);  // rounds grow with tries
    }
    std::printf("%9lld %14lld %18.1f %12.2f %8.2f %8.2f\n", (long long)B, (long long)group,
                worst_tries / double(groups), worst_rounds[0] / double(groups), worst_rounds[1] / double(groups),
                worst_rounds[2] / double(groups));
  }
}
