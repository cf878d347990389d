#pragma once
// Helpers shared by the environment tests (CPU and GPU).
#include <cstdint>
#include <cstring>
#include <vector>

#include "env/batch_env.h"

namespace hexnav::test {

// FNV-1a over bytes.
inline uint64_t fnv1a(const void* data, size_t n, uint64_t h = 1469598103934665603ull) {
  const auto* p = static_cast<const uint8_t*>(data);
  for (size_t i = 0; i < n; ++i) {
    h ^= p[i];
    h *= 1099511628211ull;
  }
  return h;
}

// A host copy of the state fields that define an episode, and the step's flags.
struct StateSnapshot {
  std::vector<float> position, goal, difficulty, reward;
  std::vector<int32_t> map_id, step_count;
  std::vector<uint32_t> episode;
  std::vector<uint8_t> terminated, truncated;
  Curriculum curriculum;

  // Per-environment hash of every field.
  uint64_t env_hash(int64_t e, uint64_t h) const {
    h = fnv1a(&position[size_t(2 * e)], 8, h);
    h = fnv1a(&goal[size_t(2 * e)], 8, h);
    h = fnv1a(&map_id[size_t(e)], 4, h);
    h = fnv1a(&step_count[size_t(e)], 4, h);
    h = fnv1a(&episode[size_t(e)], 4, h);
    h = fnv1a(&difficulty[size_t(e)], 4, h);
    h = fnv1a(&reward[size_t(e)], 4, h);
    h = fnv1a(&terminated[size_t(e)], 1, h);
    h = fnv1a(&truncated[size_t(e)], 1, h);
    return h;
  }
  uint64_t batch_hash() const {
    uint64_t h = fnv1a(&curriculum, sizeof(curriculum));
    for (size_t e = 0; e < map_id.size(); ++e) h = env_hash(int64_t(e), h);
    return h;
  }
};

// Copies a buffer to the host (cudaMemcpy for device buffers is supplied by
// the GPU tests through `copy_device`).
template <class T, class CopyDevice>
std::vector<T> host_copy(const BufferView& v, const CopyDevice& copy_device) {
  std::vector<T> out(size_t(v.elements()));
  if (v.device == DeviceKind::cpu) {
    std::memcpy(out.data(), v.data, size_t(v.bytes()));
  } else {
    copy_device(out.data(), v.data, size_t(v.bytes()));
  }
  return out;
}

template <class CopyDevice>
StateSnapshot snapshot(BatchEnv& env, const CopyDevice& copy_device) {
  StateSnapshot s;
  s.position = host_copy<float>(env.buffer("state/position"), copy_device);
  s.goal = host_copy<float>(env.buffer("state/goal"), copy_device);
  s.difficulty = host_copy<float>(env.buffer("state/difficulty"), copy_device);
  s.reward = host_copy<float>(env.buffer("reward"), copy_device);
  s.map_id = host_copy<int32_t>(env.buffer("state/map_id"), copy_device);
  s.step_count = host_copy<int32_t>(env.buffer("state/step_count"), copy_device);
  s.episode = host_copy<uint32_t>(env.buffer("state/episode"), copy_device);
  s.terminated = host_copy<uint8_t>(env.buffer("terminated"), copy_device);
  s.truncated = host_copy<uint8_t>(env.buffer("truncated"), copy_device);
  s.curriculum = env.curriculum();
  return s;
}

inline StateSnapshot snapshot(BatchEnv& env) {
  return snapshot(env, [](void*, const void*, size_t) {});
}

}  // namespace hexnav::test
