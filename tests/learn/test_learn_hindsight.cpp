// Hindsight goals (learn/hindsight.h): a relabelled row's goal comes from
// the same environment's episode, never from after the episode's end or
// from rows not written yet, and the draws are a function of (seed, rank,
// update) alone.
#include "learn_test_util.h"

#include <map>
#include <set>

#include "learn/hindsight.h"

using namespace hexnav::learn;
using Ring = hexnav::learn::test::EpisodeRing;
using hexnav::learn::test::all_rows;

namespace {

void check_same_episode(const Ring& r, const std::vector<int64_t>& rows, const std::vector<int64_t>& later) {
  for (size_t i = 0; i < rows.size(); ++i) {
    if (later[i] < 0) continue;
    const int64_t a = rows[i], b = later[i];
    INFO("row " << a << " -> " << b);
    CHECK(a % r.ring.B == b % r.ring.B);  // the same environment
    const int64_t k = r.logical(b) - r.logical(a);
    CHECK(k >= 0);
    CHECK(r.logical(b) <= r.ring.written - 1);  // written already
    CHECK(r.steps[size_t(b)] == r.steps[size_t(a)] + k);  // the same episode
  }
}

}  // namespace

TEST_CASE("hindsight goals come from later in the same episode", "[learn][hindsight]") {
  Ring r;
  r.add_steps(7);  // not wrapped
  std::vector<int64_t> rows = all_rows(r);
  std::vector<int64_t> later = hindsight_rows(rows, r.steps, r.ring, 1.0, 5, 0, 0);
  check_same_episode(r, rows, later);
  for (int64_t l : later) CHECK(l >= 0);  // fraction 1: every row, itself at least
  r.add_steps(16);  // wrapped: slots hold steps 13..22
  rows = all_rows(r);
  for (int64_t update = 0; update < 50; ++update) check_same_episode(r, rows, hindsight_rows(rows, r.steps, r.ring, 1.0, 5, 0, update));
}

TEST_CASE("hindsight offsets cover the rest of the episode, and the fraction is kept", "[learn][hindsight]") {
  Ring r;
  r.add_steps(10);
  // environment 2's episodes have 5 steps; the row at step 0 of its episode
  // starting at vector step 5 (slot 5) has 4 later rows written
  const int64_t row = 5 * 3 + 2;
  REQUIRE(r.steps[size_t(row)] == 0);
  std::map<int64_t, int> offsets;
  for (int64_t update = 0; update < 400; ++update) {
    const int64_t b = hindsight_rows({row}, r.steps, r.ring, 1.0, 9, 0, update)[0];
    ++offsets[r.logical(b) - r.logical(row)];
  }
  CHECK(offsets.size() == 5);  // k = 0 .. 4
  for (const auto& [k, n] : offsets) CHECK(n > 40);
  // the newest row of an unfinished episode: itself only
  const int64_t newest = 9 * 3 + 0;
  CHECK(hindsight_rows({newest}, r.steps, r.ring, 1.0, 9, 0, 3)[0] == newest);
  // fraction 0: none; 0.25: about a quarter
  const std::vector<int64_t> rows = all_rows(r);
  for (int64_t l : hindsight_rows(rows, r.steps, r.ring, 0.0, 1, 0, 0)) CHECK(l == -1);
  int chosen = 0, total = 0;
  for (int64_t update = 0; update < 100; ++update)
    for (int64_t l : hindsight_rows(rows, r.steps, r.ring, 0.25, 1, 0, update)) chosen += l >= 0, ++total;
  CHECK(double(chosen) / total == Approx(0.25).margin(0.03));
}

TEST_CASE("hindsight draws depend on seed, rank and update only", "[learn][hindsight]") {
  Ring r;
  r.add_steps(10);
  const std::vector<int64_t> rows = all_rows(r);
  const auto a = hindsight_rows(rows, r.steps, r.ring, 0.5, 3, 1, 7);
  CHECK(a == hindsight_rows(rows, r.steps, r.ring, 0.5, 3, 1, 7));
  CHECK(a != hindsight_rows(rows, r.steps, r.ring, 0.5, 3, 1, 8));
  CHECK(a != hindsight_rows(rows, r.steps, r.ring, 0.5, 3, 2, 7));
  CHECK(a != hindsight_rows(rows, r.steps, r.ring, 0.5, 4, 1, 7));
  CHECK_THROWS_WITH(hindsight_rows({30}, r.steps, r.ring, 0.5, 3, 1, 7), Catch::Contains("not a written row"));
  CHECK_THROWS_WITH(hindsight_rows({0}, std::vector<int32_t>(5), r.ring, 0.5, 3, 1, 7), Catch::Contains("ring of 30 rows"));
}

TEST_CASE("a relabelled transition keeps its world move and takes the new goal's reward", "[learn][hindsight]") {
  const float eps = 0.03f;
  // row 0: x (0, 0) toward g (1, 0), action (0.5, 0.5) moves to (0.015, 0.015); new goal (0, 1):
  //        the same move in the new ego frame is (0.5, -0.5), not reached
  // row 1: action (1, 0) moves to (0.03, 0); new goal (0.05, 0): reached, terminated
  // row 2: action (1, 1) toward a goal at 45 degrees turns to (1.414, 0): outside the box, kept
  // row 3: the new goal within epsilon of x: kept
  // row 4: not chosen: kept
  Transitions t;
  t.x = torch::tensor({0.f, 0.f, 0.f, 0.f, 0.f, 0.f, 0.f, 0.f, 0.f, 0.f}).view({5, 2});
  t.goal = torch::tensor({1.f, 0.f, 1.f, 0.f, 1.f, 0.f, 1.f, 0.f, 1.f, 0.f}).view({5, 2});
  t.action = torch::tensor({0.5f, 0.5f, 1.f, 0.f, 1.f, 1.f, 0.5f, 0.5f, 0.5f, 0.5f}).view({5, 2});
  t.x2 = t.x + 0.03f * t.action;  // the goals lie along +x: R = identity
  t.reward = torch::zeros({5});
  t.terminated = torch::zeros({5});
  const torch::Tensor new_goal =
      torch::tensor({0.f, 1.f, 0.05f, 0.f, 0.5f, 0.5f, 0.01f, 0.f, 0.f, 1.f}).view({5, 2});
  const torch::Tensor chosen = torch::tensor({true, true, true, true, false});
  const Transitions r = relabel_goals_to(t, new_goal, chosen, eps);
  CHECK(torch::allclose(r.action[0], torch::tensor({0.5f, -0.5f}), 1e-6, 1e-6));
  CHECK(torch::equal(r.goal[0], new_goal[0]));
  CHECK(r.reward[0].item<float>() == 0);
  CHECK(r.terminated[0].item<float>() == 0);
  CHECK(torch::allclose(r.action[1], torch::tensor({1.f, 0.f}), 1e-6, 1e-6));
  CHECK(torch::equal(r.goal[1], new_goal[1]));
  CHECK(r.reward[1].item<float>() == 1);
  CHECK(r.terminated[1].item<float>() == 1);
  for (int64_t i : {2, 3, 4}) {
    INFO("row " << i);
    CHECK(torch::equal(r.goal[i], t.goal[i]));
    CHECK(torch::equal(r.action[i], t.action[i]));
    CHECK(r.reward[i].item<float>() == 0);
  }
  // the turned action makes the same world move: x + alpha R' a' = x'
  const torch::Tensor v = torch::tensor({0.f, 1.f});  // the new goal's ego x-axis for row 0
  const torch::Tensor world = r.action[0][0] * v + r.action[0][1] * torch::tensor({-1.f, 0.f});
  CHECK(torch::allclose(t.x[0] + 0.03f * world, t.x2[0], 1e-6, 1e-7));
}
