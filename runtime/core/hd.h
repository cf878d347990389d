#pragma once
// rintf, floorf, fabsf, sqrtf in the global namespace, as CUDA device code has them.
#include <math.h>

// HEXNAV_HD marks the functions that are compiled both into CUDA kernels and
// into the CPU loops: the one place each formula is written (DESIGN section 1).
#if defined(__CUDACC__)
#define HEXNAV_HD __host__ __device__ inline
#else
#define HEXNAV_HD inline
#endif
