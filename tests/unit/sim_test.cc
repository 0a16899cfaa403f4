// The simulated world: deterministic under a seed, valid model, single-view
// accuracy in the range the demo is designed for.
#include "models/aor/sim.h"

#include <algorithm>
#include <numeric>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace rubi::aor {
namespace {

SimOptions Small() {
  SimOptions o;
  o.num_objects = 12;
  o.train_tracks_per_arm = 2;
  o.test_tracks_per_arm = 1;
  o.dirichlet_samples = 40;
  o.dirichlet_iterations = 50;
  return o;
}

TEST(Sim, SameSeedSameWorldOtherSeedOtherWorld) {
  SimOptions o = Small();
  auto a = GenerateSimWorld(o), b = GenerateSimWorld(o);
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_EQ(a->test.size(), b->test.size());
  for (size_t i = 0; i < a->test.size(); ++i) {
    ASSERT_EQ(a->test[i].frames.size(), b->test[i].frames.size());
    for (size_t j = 0; j < a->test[i].frames.size(); ++j) {
      EXPECT_EQ(a->test[i].frames[j].angle, b->test[i].frames[j].angle);
      EXPECT_EQ(a->test[i].frames[j].belief, b->test[i].frames[j].belief);
    }
  }
  o.seed = 2;
  auto c = GenerateSimWorld(o);
  ASSERT_TRUE(c.ok());
  EXPECT_NE(a->test[0].frames[0].belief, c->test[0].frames[0].belief);
}

TEST(Sim, ShapesFollowTheOptions) {
  SimOptions o = Small();
  auto w = GenerateSimWorld(o);
  ASSERT_TRUE(w.ok());
  EXPECT_EQ(w->labels.size(), 12u);
  EXPECT_EQ(w->labels[0], "teddy_bear");
  EXPECT_EQ(w->train.size(), 12u * 2 * 2);
  EXPECT_EQ(w->test.size(), 12u * 2 * 1);
  for (const BeliefTrack& t : w->test) {
    ASSERT_EQ(t.frames.size(), 65u);
    EXPECT_TRUE(std::is_sorted(
        t.frames.begin(), t.frames.end(),
        [](const BeliefFrame& a, const BeliefFrame& b) { return a.angle < b.angle; }));
    EXPECT_GE(t.frames.front().angle, 0.0);
    EXPECT_LE(t.frames.back().angle, 3.14159266);
    for (const BeliefFrame& f : t.frames) {
      ASSERT_EQ(f.belief.size(), 12u);
      EXPECT_NEAR(std::accumulate(f.belief.begin(), f.belief.end(), 0.0), 1.0, 1e-4);
    }
  }
}

TEST(Sim, ToyNamesAreUnique) {
  std::vector<std::string> n = ToyNames(136);
  std::sort(n.begin(), n.end());
  EXPECT_EQ(std::adjacent_find(n.begin(), n.end()), n.end());
  EXPECT_EQ(ToyNames(41)[40], "teddy_bear_2");
}

TEST(Sim, RejectsBadOptions) {
  SimOptions o = Small();
  o.num_objects = 2;
  auto w = GenerateSimWorld(o);
  EXPECT_EQ(w.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(w.status().message()), ::testing::HasSubstr("objects = 2"));
}

TEST(Sim, SingleViewAccuracyIsInTheDesignedRange) {
  SimOptions o;  // the demo's defaults
  auto w = GenerateSimWorld(o);
  ASSERT_TRUE(w.ok());
  const double test_acc = SingleViewAccuracy(w->test);
  EXPECT_GT(test_acc, 0.40);
  EXPECT_LT(test_acc, 0.60);
  // Test hand-overs are harder than train grasps, as in GERMS.
  EXPECT_GT(SingleViewAccuracy(w->train), test_acc);
}

TEST(Sim, SingleViewAccuracyCountsArgmaxHits) {
  BeliefTrack t{"t", 1, Arm::kLeft, {{0.0, {0.1f, 0.9f}}, {1.0, {0.8f, 0.2f}}}};
  EXPECT_DOUBLE_EQ(SingleViewAccuracy({t}), 0.5);
  EXPECT_DOUBLE_EQ(SingleViewAccuracy({}), 0.0);
}

TEST(Sim, ModelValidatesAndIsSimulated) {
  SimOptions o = Small();
  auto w = GenerateSimWorld(o);
  ASSERT_TRUE(w.ok());
  auto m = BuildSimModel(*w, o);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_TRUE(m->Validate().ok());
  EXPECT_EQ(m->num_labels(), 12);
  EXPECT_EQ(m->actions.size(), 10u);
  EXPECT_THAT(m->provenance, ::testing::HasSubstr("simulated"));
  ASSERT_TRUE(m->observation[0].has_value());
  ASSERT_TRUE(m->observation[1].has_value());
  EXPECT_EQ(m->observation[0]->num_bins, 16);
  ASSERT_TRUE(m->dirichlet.has_value());
  EXPECT_EQ(m->dirichlet->num_slots, 11);
  EXPECT_TRUE(m->learned_policies.empty());
  // The observation model is diagonal-heavy on average: the true label is the
  // most likely argmax more often than chance (1/12).
  const ObservationModel& om = *m->observation[1];
  double diag = 0;
  for (int b = 0; b < om.num_bins; ++b) {
    for (int c = 0; c < om.num_labels; ++c) diag += om.Row(b, c)[c];
  }
  EXPECT_GT(diag / (om.num_bins * om.num_labels), 0.2);
  const std::string card = SimModelCard(*w, o);
  EXPECT_THAT(card, ::testing::HasSubstr("simulated"));
  EXPECT_THAT(card, ::testing::HasSubstr("seed: 1"));
}

}  // namespace
}  // namespace rubi::aor
