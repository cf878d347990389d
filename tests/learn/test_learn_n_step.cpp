// n-step returns (learn/n_step.h): a row's return spans at most n
// transitions of its own episode, never past the episode's end or the
// newest written row, and its reward, termination, x' and bootstrap factor
// are the hand-computed ones; n = 1 is the one-step target.
#include "learn_test_util.h"

#include <cmath>

#include "learn/n_step.h"

using namespace hexnav::learn;
using Ring = hexnav::learn::test::EpisodeRing;

namespace {

// Replay columns for a ring: row i has reward i / 100, terminated where its
// environment's episode ends at that row, x' = (i, -i).
ReplayColumns columns_of(const Ring& r) {
  const int64_t R = r.ring.B * r.ring.steps;
  ReplayColumns c;
  c.reward = torch::arange(R, torch::kFloat32) / 100;
  c.terminated = torch::zeros({R});
  for (int64_t i = 0; i < R; ++i)
    if (r.steps[size_t(i)] == 2 + i % r.ring.B) c.terminated[i] = 1;  // the episode's last step
  c.x2 = torch::stack({torch::arange(R, torch::kFloat32), -torch::arange(R, torch::kFloat32)}, 1);
  return c;
}

}  // namespace

TEST_CASE("n-step spans stop at the episode's end and at the newest written row", "[learn][nstep]") {
  Ring r;
  r.add_steps(10);
  // environment 2 (episodes of 5): its episode from slot 5 has steps 0..4 in slots 5..9
  const int64_t start2 = 5 * 3 + 2;
  CHECK(n_step_spans({start2}, r.steps, r.ring, 1) == std::vector<int64_t>{1});
  CHECK(n_step_spans({start2}, r.steps, r.ring, 3) == std::vector<int64_t>{3});
  CHECK(n_step_spans({start2}, r.steps, r.ring, 64) == std::vector<int64_t>{5});
  // environment 0 (episodes of 3): slot 1 holds step 1, its episode ends at slot 2
  CHECK(n_step_spans({1 * 3 + 0}, r.steps, r.ring, 5) == std::vector<int64_t>{2});
  // the newest row: nothing after it is written
  CHECK(n_step_spans({9 * 3 + 1}, r.steps, r.ring, 5) == std::vector<int64_t>{1});
  // wrapped (slots hold vector steps 3..12): slot 9 continues in slot 0
  r.add_steps(3);
  const int64_t row = 9 * 3 + 1;  // environment 1 (episodes of 4) at vector step 9: step 1
  REQUIRE(r.steps[size_t(row)] == 1);
  CHECK(n_step_spans({row}, r.steps, r.ring, 5) == std::vector<int64_t>{3});
  CHECK_THROWS_WITH(n_step_spans({row}, r.steps, r.ring, 0), Catch::Contains("n = 0"));
  CHECK_THROWS_WITH(n_step_spans({30}, r.steps, r.ring, 2), Catch::Contains("not a written row"));
}

TEST_CASE("n-step targets sum the discounted rewards and bootstrap from the span's last x'", "[learn][nstep]") {
  Ring r;
  r.add_steps(13);  // wrapped
  const ReplayColumns c = columns_of(r);
  const double gamma = 0.9;
  // environment 1 at slot 9 (step 1): its span of 3 goes through slots 9, 0, 1
  const std::vector<int64_t> rows = {9 * 3 + 1, 5 * 3 + 2, 1 * 3 + 0};
  const std::vector<int64_t> spans = n_step_spans(rows, r.steps, r.ring, 3);
  REQUIRE(spans == std::vector<int64_t>({3, 3, 1}));
  const NStepTargets t =
      n_step_targets(c, r.ring, torch::tensor(rows), torch::tensor(spans), 3, gamma);
  const std::vector<std::vector<int64_t>> spanned = {{28, 1, 4}, {17, 20, 23}, {3}};
  for (size_t i = 0; i < rows.size(); ++i) {
    INFO("row " << rows[i]);
    double reward = 0;
    for (size_t j = 0; j < spanned[i].size(); ++j) reward += std::pow(gamma, double(j)) * double(spanned[i][j]) / 100;
    const int64_t last = spanned[i].back();
    CHECK(t.reward[int64_t(i)].item<float>() == Approx(reward).epsilon(1e-6));
    CHECK(t.terminated[int64_t(i)].item<float>() == c.terminated[last].item<float>());
    CHECK(t.x2[int64_t(i)][0].item<float>() == float(last));
    CHECK(t.x2[int64_t(i)][1].item<float>() == -float(last));
    CHECK(t.discount[int64_t(i)].item<float>() == Approx(std::pow(gamma, double(spanned[i].size()))).epsilon(1e-6));
  }
  // the episode of environment 1 from slot 0 (step 2) ends at slot 1 (step 3): terminated there
  CHECK(t.terminated[0].item<float>() == 1);
}

TEST_CASE("one-step targets are the rows themselves", "[learn][nstep]") {
  Ring r;
  r.add_steps(13);
  const ReplayColumns c = columns_of(r);
  const std::vector<int64_t> rows = hexnav::learn::test::all_rows(r);
  const torch::Tensor idx = torch::tensor(rows);
  const NStepTargets t = n_step_targets(c, r.ring, idx, torch::tensor(n_step_spans(rows, r.steps, r.ring, 1)), 1, 0.97);
  CHECK(torch::equal(t.reward, c.reward.index_select(0, idx)));
  CHECK(torch::equal(t.terminated, c.terminated.index_select(0, idx)));
  CHECK(torch::equal(t.x2, c.x2.index_select(0, idx)));
  CHECK(torch::allclose(t.discount, torch::full({int64_t(rows.size())}, 0.97f)));
}
