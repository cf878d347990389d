#include <catch2/catch.hpp>

#include "core/rng.h"

using namespace hexnav;

// Random123's published known-answer vectors (kat_vectors, "philox4x32 10"):
// counter (4 words), key (2 words), expected output (4 words).
TEST_CASE("philox4x32 matches Random123's known-answer vectors", "[core][rng]") {
  struct Kat {
    uint32_t ctr[4], key[2], out[4];
  };
  const Kat kats[] = {
      {{0, 0, 0, 0}, {0, 0}, {0x6627e8d5, 0xe169c58d, 0xbc57ac4c, 0x9b00dbd8}},
      {{0xffffffff, 0xffffffff, 0xffffffff, 0xffffffff},
       {0xffffffff, 0xffffffff},
       {0x408f276d, 0x41c83b0e, 0xa20bc7c6, 0x6d5451fd}},
      {{0x243f6a88, 0x85a308d3, 0x13198a2e, 0x03707344},
       {0xa4093822, 0x299f31d0},
       {0xd16cfe09, 0x94fdcceb, 0x5001e420, 0x24126ea1}},
  };
  for (const Kat& k : kats) {
    const RngWords w = philox_4x32_10(k.key[0], k.key[1], k.ctr[0], k.ctr[1], k.ctr[2], k.ctr[3]);
    for (int i = 0; i < 4; ++i) CHECK(w.w[i] == k.out[i]);
  }
}

TEST_CASE("an RngStream puts seed, stream and purpose where the layout says", "[core][rng]") {
  const RngStream s{0x0123456789abcdefull, 42};
  const RngWords a = s.draw(RngPurpose::reset_start, 7, 3);
  const RngWords b = philox_4x32_10(0x89abcdef, 42, uint32_t(RngPurpose::reset_start), 7, 3, 0x01234567);
  for (int i = 0; i < 4; ++i) CHECK(a.w[i] == b.w[i]);
  // another purpose, another number
  CHECK(s.draw(RngPurpose::reset_goal, 7, 3).w[0] != a.w[0]);
}

TEST_CASE("uniform01 and uniform_below stay in range at the extremes", "[core][rng]") {
  CHECK(uniform01(0) == 0.0f);
  CHECK(uniform01(0xffffffffu) < 1.0f);
  CHECK(uniform01(0xffffffffu) == 1.0f - 1.0f / 16777216.0f);
  CHECK(uniform_below(0, 10) == 0);
  CHECK(uniform_below(0xffffffffu, 10) == 9);
  CHECK(uniform_below(0xffffffffu, 1) == 0);
}
