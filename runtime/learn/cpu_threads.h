#pragma once
// The learner's CPU threads. Plain C++ (LibTorch stays in the .cpp).

namespace hexnav::learn {

// Uses `n` (>= 1) intra-op threads: LibTorch's pool and, where LibTorch's
// BLAS is OpenBLAS (Debian's libopenblas0-pthread), OpenBLAS's own pool,
// which at::set_num_threads does not reach. Left alone, OpenBLAS starts a
// worker per core whose idle loop spins in sched_yield: a "one-thread" run
// then keeps two cores busy, and two such runs side by side on 2 cores slow
// each other down.
void set_cpu_threads(int n);

}  // namespace hexnav::learn
