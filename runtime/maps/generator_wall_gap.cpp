// wall-gap: a test family, not one of the paper's eight. One straight wall
// across D, from border to border, with one gap at a random place: start and
// goal without line of sight lie on opposite sides, and only a policy that
// reads the geometry finds the gap (the learner's "it learns" test).
#include "maps/generator_util.h"

namespace hexnav::gen {

std::vector<Polygon> generate_wall_gap(GenContext& ctx) {
  GenRng& rng = ctx.rng;
  const bool vertical = rng.coin(0.5);
  const double at = rng.uniform(0.4, 0.6);        // the wall's centre line
  const double half = 0.02;                        // half its thickness
  const double gap = rng.uniform(0.14, 0.2);       // the gap's width
  const double gap_lo = rng.uniform(0.1, 0.9 - gap);
  auto box = [&](double u0, double u1) {           // wall piece along [u0, u1]
    Polygon p;
    if (vertical) {
      p.outer = {{at - half, u0}, {at + half, u0}, {at + half, u1}, {at - half, u1}};
    } else {
      p.outer = {{u0, at - half}, {u1, at - half}, {u1, at + half}, {u0, at + half}};
    }
    return p;
  };
  return {box(0.0, gap_lo), box(gap_lo + gap, 1.0)};
}

}  // namespace hexnav::gen
