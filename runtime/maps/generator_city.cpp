// city: a street grid on a 256 x 256 grid. Streets of varying width (one a
// wider avenue) separate rectangular blocks; each block is built up by a 2 x 2
// or 2 x 3 set of buildings with their own setbacks from the street, so a
// block is one axis-aligned, stepped polygon. A few blocks are parks.
#include <algorithm>
#include <cmath>

#include "maps/generator_util.h"

namespace hexnav {
namespace gen {

namespace {

constexpr int kGrid = 256;

// Splits [0, kGrid) into `blocks` block intervals separated by streets
// (a margin street along D's border included); returns the intervals.
std::vector<std::pair<int, int>> street_grid(int blocks, GenRng& rng) {
  std::vector<int> street(static_cast<size_t>(blocks + 1));
  for (int k = 0; k <= blocks; ++k) street[size_t(k)] = rng.range(10, 14);
  street[0] = rng.range(6, 9);
  street[size_t(blocks)] = rng.range(6, 9);
  if (blocks >= 2) street[size_t(rng.range(1, blocks - 1))] = rng.range(18, 22);  // the avenue
  int used = 0;
  for (int s : street) used += s;
  const int room = kGrid - used;
  std::vector<double> weight(static_cast<size_t>(blocks));
  double total = 0;
  for (double& w : weight) total += (w = rng.uniform(0.75, 1.25));
  std::vector<std::pair<int, int>> out;
  int x = street[0];
  int left = room;
  for (int k = 0; k < blocks; ++k) {
    const int len = k + 1 == blocks ? left : int(room * weight[size_t(k)] / total);
    out.push_back({x, x + len});
    left -= len;
    x += len + street[size_t(k + 1)];
  }
  return out;
}

}  // namespace

std::vector<Polygon> generate_city(GenContext& ctx) {
  GenRng& rng = ctx.rng;
  const int P = ctx.budget.polygons, T = ctx.budget.triangles_per_polygon;
  int nx = rng.coin(0.5) ? 3 : 4, ny = 7 - nx;
  while (nx * ny > P + 2 && (nx > 1 || ny > 1)) (nx >= ny ? nx : ny) -= 1;
  const bool stepped = T >= 16;
  const std::vector<std::pair<int, int>> cols = street_grid(nx, rng), rows = street_grid(ny, rng);

  LabelGrid g(kGrid, kGrid, 0.0, 0.0, 1.0 / kGrid);
  int label = 0;
  for (const auto& r : rows) {
    for (const auto& c : cols) {
      if (rng.coin(0.035)) continue;  // a park
      ++label;
      const int w = c.second - c.first, h = r.second - r.first;
      if (!stepped) {
        g.fill(r.first, c.first, r.second, c.second, label);
        continue;
      }
      // lots: 2 or 3 along the longer side, 2 across
      const int lx = w >= h ? (rng.coin(0.7) ? 3 : 2) : 2, ly = w >= h ? 2 : (rng.coin(0.7) ? 3 : 2);  // lots
      std::vector<int> xs{c.first}, ys{r.first};
      for (int k = 1; k < lx; ++k) xs.push_back(c.first + w * k / lx + rng.range(-w / 8, w / 8));
      for (int k = 1; k < ly; ++k) ys.push_back(r.first + h * k / ly + rng.range(-h / 8, h / 8));
      xs.push_back(c.second);
      ys.push_back(r.second);
      for (int a = 0; a < ly; ++a) {
        for (int b = 0; b < lx; ++b) {
          // setbacks from the street sides only; inner sides fill to the lot line
          auto setback = [&]() { return rng.coin(0.25) ? 0 : rng.range(1, 5); };
          const int x0 = xs[size_t(b)] + (b == 0 ? setback() : 0);
          const int x1 = xs[size_t(b + 1)] - (b + 1 == lx ? setback() : 0);
          const int y0 = ys[size_t(a)] + (a == 0 ? setback() : 0);
          const int y1 = ys[size_t(a + 1)] - (a + 1 == ly ? setback() : 0);
          g.fill(y0, x0, y1, x1, label);
        }
      }
    }
  }
  fill_diagonal_pinches(g);
  std::vector<Polygon> out = trace_label_grid(g, 4);
  if (int(out.size()) > P) out.resize(size_t(P));
  return out;
}

}  // namespace gen
}  // namespace hexnav
