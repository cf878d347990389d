#pragma once
// The CUDA backend: plain C++ header.
#include <memory>

#include "env/batch_env.h"

namespace hexnav {

// Builds the CUDA backend on the current device; throws hexnav::Error with a
// clear message when no device answers.
std::unique_ptr<BatchEnv> make_cuda_batch_env(const EnvConfig& config);

// Number of CUDA devices that answer (0 on error or without a driver).
int cuda_device_count();

}  // namespace hexnav
