#include "learn/cpu_threads.h"

#include <ATen/Parallel.h>
#include <dlfcn.h>

#include <string>

#include "core/error.h"

namespace hexnav::learn {

void set_cpu_threads(int n) {
  if (n < 1) throw Error("set_cpu_threads: n = " + std::to_string(n) + " (expected >= 1)");
  at::set_num_threads(n);
  // Looked up at run time: the BLAS behind LibTorch is whichever the system's
  // libblas.so.3 points to, and only OpenBLAS has this entry point.
  using SetThreads = void (*)(int);
  if (auto openblas = reinterpret_cast<SetThreads>(::dlsym(RTLD_DEFAULT, "openblas_set_num_threads"))) openblas(n);
}

}  // namespace hexnav::learn
