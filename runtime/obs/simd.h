#pragma once
// HEXNAV_SIMD_CLONES marks the few SoA loops of the CPU observation builders
// that GCC vectorises: it compiles them once for AVX2 and once for the
// baseline ISA and picks one at load time (ifunc). Every clone performs the
// same correctly rounded IEEE operations (no FMA: -ffp-contract=off, and
// rintf/floorf are exact), so the clones agree bit for bit; only the speed
// differs. The baseline x86-64 ISA (SSE2) cannot vectorise rintf/floorf.
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__) && \
    !defined(HEXNAV_NO_SIMD_CLONES)
#define HEXNAV_SIMD_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define HEXNAV_SIMD_CLONES
#endif
