#include <catch2/catch.hpp>

#include <algorithm>
#include <set>
#include <vector>

#include "core/hex.h"

using namespace hexnav;

TEST_CASE("hex cell centres round back to their cell", "[core][hex]") {
  for (float s : {0.15f, 0.05f, 1.0f, 0.333f}) {
    for (int q = -8; q <= 8; ++q) {
      for (int r = -8; r <= 8; ++r) {
        const Axial h{q, r};
        CHECK(hex_cell_of(hex_center(h, s), s) == h);
      }
    }
  }
}

TEST_CASE("points well inside a hexagon go to its cell", "[core][hex]") {
  const float s = 0.15f;
  const Axial h{2, -1};
  const Vec2 c = hex_center(h, s);
  // the inscribed circle has radius s*sqrt(3)/2; stay inside 0.8 of it
  for (int k = 0; k < 36; ++k) {
    const float t = float(k) * 0.17453292f;
    const float rad = 0.8f * s * 0.8660254f;
    const Vec2 p{c.x + rad * std::cos(t), c.y + rad * std::sin(t)};
    CHECK(hex_cell_of(p, s) == h);
  }
}

TEST_CASE("hex distance, key and dense index agree with their definitions", "[core][hex]") {
  const int R = 5;
  std::set<int> seen;
  int count = 0;
  for (int q = -2 * R; q <= 2 * R; ++q) {
    for (int r = -2 * R; r <= 2 * R; ++r) {
      const Axial h{q, r};
      const int d = (std::abs(q) + std::abs(r) + std::abs(q + r)) / 2;
      CHECK(hex_distance(h) == d);
      CHECK(hex_distance_key(h) == q * q + q * r + r * r);
      if (d > R) continue;
      ++count;
      const int i = hex_cell_index(h, R);
      CHECK(i >= 0);
      CHECK(i < hex_cell_count(R));
      CHECK(seen.insert(i).second);
      CHECK(hex_cell_at(i, R) == h);
    }
  }
  CHECK(count == hex_cell_count(R));
}

TEST_CASE("ring k holds exactly the 6k cells at hex distance k", "[core][hex]") {
  for (int k = 1; k <= 6; ++k) {
    std::set<std::pair<int, int>> ring;
    for (int i = 0; i < 6 * k; ++i) {
      const Axial h = hex_ring_cell(k, i);
      CHECK(hex_distance(h) == k);
      ring.insert({h.q, h.r});
    }
    CHECK(ring.size() == size_t(6 * k));
  }
}

TEST_CASE("the nearer-cell order sorts by key, then r, then q", "[core][hex]") {
  std::vector<Axial> cells;
  for (int i = 0; i < hex_cell_count(3); ++i) cells.push_back(hex_cell_at(i, 3));
  std::sort(cells.begin(), cells.end(), hex_nearer);
  CHECK(cells[0] == Axial{0, 0});
  CHECK(cells[1] == Axial{0, -1});  // key 1, lowest r, then lowest q: (0,-1) before (1,-1)
  CHECK(cells[2] == Axial{1, -1});
  for (size_t i = 1; i < cells.size(); ++i) {
    CHECK(hex_distance_key(cells[i - 1]) <= hex_distance_key(cells[i]));
  }
}
