// Chooses the backend at run time (DESIGN section 4).
#include "core/error.h"
#include "cpu/cpu_backend.h"
#include "env/batch_env.h"
#if defined(HEXNAV_WITH_CUDA)
#include "cuda_backend.h"
#endif

namespace hexnav {

bool cuda_available() {
#if defined(HEXNAV_WITH_CUDA)
  return cuda_device_count() > 0;
#else
  return false;
#endif
}

std::unique_ptr<BatchEnv> make_batch_env(const EnvConfig& config) {
  if (config.backend == Backend::cpu) return make_cpu_batch_env(config);
#if defined(HEXNAV_WITH_CUDA)
  return make_cuda_batch_env(config);
#else
  validate_config(config);
  throw Error("device cuda was asked for, but this hexnav was built without the CUDA backend (HEXNAV_CUDA=OFF); use device cpu");
#endif
}

}  // namespace hexnav
