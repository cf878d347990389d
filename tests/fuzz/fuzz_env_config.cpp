// libFuzzer entry of the configuration fuzz target (env_config_target.h);
// tests/fuzz/run.sh builds and runs it (HEXNAV_FUZZ_TARGET=fuzz_env_config).
#include <cstddef>
#include <cstdint>

#include "env_config_target.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  hexnav::fuzz::run_env_config(data, size);
  return 0;
}
