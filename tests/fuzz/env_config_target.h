#pragma once
// The configuration fuzz target (issue 14): bytes decoded into an EnvConfig
// whose every setting is left at its default or set to a value within or
// beyond its bounds (0, 1, -1, the cap, the cap + 1, the type's extremes,
// NaN, infinities, denormals, random), then
//   - validate_config on it as decoded (the memory estimate against the
//     decoded memory_limit_bytes, so sizes up to the type's maximum),
//   - where it validates and its sizes are small enough to build in
//     milliseconds (at most 64 environments, 8 maps of at most 16 polygons
//     of 32 triangles, small observations; the sizes beyond are the
//     validation's to refuse), the CPU environment: reset, steps with
//     decoded actions (non-finite ones included), observe, observe_states
//     and set_state with decoded rows, and a save / serialize / parse /
//     restore round trip.
// Only hexnav::Error may come out; anything else (another exception, a
// sanitizer report, a crash, a hang or an allocation over libFuzzer's
// -malloc_limit_mb) is a finding. Built into the libFuzzer target
// fuzz_env_config (HEXNAV_FUZZ) and into hexnav_tests, which runs its
// corpus and a short deterministic random run.
#include <cstddef>
#include <cstdint>

namespace hexnav::fuzz {

// One input; returns whether the environment was built (for coverage counts).
bool run_env_config(const uint8_t* data, std::size_t size);

}  // namespace hexnav::fuzz
