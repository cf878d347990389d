#pragma once
// Uniform sampling of free space (area-weighted triangle, then a uniform
// barycentric point): one formula for the reset sampler of every backend and
// for the statistics of `hexnav maps stats`.
#include <cstdint>

#include "core/hd.h"
#include "core/vec2.h"

namespace hexnav {

// The first index i in [0, n) with u < cdf[i] (cdf non-decreasing,
// cdf[n-1] = 1, u in [0, 1)); n >= 1. Branch-free binary search: the range
// [first, first + len) always holds the answer, and its length halves with
// a select rather than a jump, so the loop runs ceil(log2 n) times whatever
// u is. The reset sampler uses the guided form below; this one builds the
// guide table and serves the statistics of `hexnav maps stats`.
HEXNAV_HD int32_t pick_by_cdf(const float* cdf, int32_t n, float u) {
  int32_t first = 0;
  for (int32_t len = n; len > 1;) {
    const int32_t half = len / 2;
    first = cdf[first + half - 1] <= u ? first + half : first;
    len -= half;
  }
  return first;
}

// The guide table of a cdf: guide[k] = pick_by_cdf(cdf, n, k / G) for
// k = 0 .. G, G = 2^bits. Bits for n entries: G >= n, so a bucket
// [k/G, (k+1)/G) spans about one entry.
HEXNAV_HD int32_t guide_bits_for(int32_t n) {
  int32_t bits = 0;
  while ((int32_t(1) << bits) < n && bits < 20) ++bits;
  return bits;
}

// pick_by_cdf of N draws u[0..N) at once through the guide table (u in
// [0, 1]), the same indices; the searches share one loop, so their loads
// overlap (the reset sampler's start and goal).
// pick_by_cdf is non-decreasing in u, so for u in bucket k its answer lies
// in [guide[k], guide[k + 1]], and the same search over that range (which
// holds the answer, its invariant) finds it: one dependent load and a
// search of about one entry instead of log2(n) dependent loads.
template <int N>
HEXNAV_HD void pick_by_guided_cdf_n(const float* cdf, const int32_t* guide, int32_t bits, const float* u,
                                    int32_t* out) {
  const int32_t buckets = int32_t(1) << bits;
  int32_t first[N], len[N], longest = 1;
  for (int k = 0; k < N; ++k) {
    int32_t b = int32_t(u[k] * float(buckets));  // exact: a power-of-two scaling, then truncation
    b = b < buckets ? b : buckets - 1;           // u = 1
    first[k] = guide[b];
    len[k] = guide[b + 1] - first[k] + 1;
    longest = len[k] > longest ? len[k] : longest;
  }
  for (; longest > 1; longest -= longest / 2) {
    for (int k = 0; k < N; ++k) {
      if (len[k] > 1) {
        const int32_t half = len[k] / 2;
        first[k] = cdf[first[k] + half - 1] <= u[k] ? first[k] + half : first[k];
        len[k] -= half;
      }
    }
  }
  for (int k = 0; k < N; ++k) out[k] = first[k];
}

// A uniform point of triangle (a, b, c) from two uniforms in [0, 1): fold
// the unit square onto the unit triangle.
HEXNAV_HD Vec2 point_in_triangle_at(Vec2 a, Vec2 b, Vec2 c, float u, float v) {
  if (u + v > 1.0f) {
    u = 1.0f - u;
    v = 1.0f - v;
  }
  return {a.x + u * (b.x - a.x) + v * (c.x - a.x), a.y + u * (b.y - a.y) + v * (c.y - a.y)};
}

}  // namespace hexnav
