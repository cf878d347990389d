#pragma once
// The one throwing check for CUDA runtime calls and launches, and a
// non-throwing variant for destructors. Host-only; includes only the
// runtime API header.
#include <cuda_runtime_api.h>

#include <cstdio>
#include <string>

#include "core/error.h"

namespace hexnav {

[[noreturn]] inline void throw_cuda_error(cudaError_t err, const char* expr, const char* file, int line) {
  throw Error(std::string("CUDA error at ") + file + ":" + std::to_string(line) + ": " + expr + ": " +
              cudaGetErrorName(err) + " (" + cudaGetErrorString(err) + ")");
}

}  // namespace hexnav

#define HEXNAV_CUDA_CHECK(expr)                                                        \
  do {                                                                                 \
    const cudaError_t hexnav_err_ = (expr);                                            \
    if (hexnav_err_ != cudaSuccess) ::hexnav::throw_cuda_error(hexnav_err_, #expr, __FILE__, __LINE__); \
  } while (0)

// For destructors: report and carry on.
#define HEXNAV_CUDA_CHECK_NOTHROW(expr)                                                \
  do {                                                                                 \
    const cudaError_t hexnav_err_ = (expr);                                            \
    if (hexnav_err_ != cudaSuccess)                                                    \
      std::fprintf(stderr, "hexnav: CUDA error at %s:%d: %s: %s\n", __FILE__, __LINE__, #expr, \
                   cudaGetErrorString(hexnav_err_));                                   \
  } while (0)
