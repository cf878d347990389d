#pragma once
#include <memory>

#include "env/batch_env.h"

namespace hexnav {

// The CPU backend: Embree collision queries, observation loops over all
// cores (config.num_threads), results independent of the thread count.
std::unique_ptr<BatchEnv> make_cpu_batch_env(const EnvConfig& config);

}  // namespace hexnav
