#include "models/aor/episode.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "tests/unit/test_models.h"

namespace rubi::aor {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using testing::MakeSharedTestModel;
using testing::MakeTestModel;
using testing::PeakedBelief;
using testing::TestModelSpec;
constexpr double kPi = std::numbers::pi;

std::string Msg(const absl::Status& s) { return std::string(s.message()); }

std::unique_ptr<Episode> MustCreate(std::shared_ptr<const ObjectModel> m, EpisodeOptions o) {
  auto ep = Episode::Create(std::move(m), o);
  EXPECT_TRUE(ep.ok()) << ep.status();
  return ep.ok() ? *std::move(ep) : nullptr;
}

EpisodeOptions Sequential(int max_steps = 6) {
  EpisodeOptions o;
  o.policy = "sequential";
  o.max_steps = max_steps;
  return o;
}

TEST(EpisodeCreate, RejectsBadOptions) {
  auto m = MakeSharedTestModel();
  auto code = [&](EpisodeOptions o) { return Episode::Create(m, o).status().code(); };
  EpisodeOptions o;
  o.max_steps = 0;
  EXPECT_EQ(code(o), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(Msg(Episode::Create(m, o).status()), HasSubstr("max_steps = 0"));
  o.max_steps = 1001;
  EXPECT_EQ(code(o), absl::StatusCode::kInvalidArgument);
  o.max_steps = 1000;
  EXPECT_EQ(code(o), absl::StatusCode::kOk);
  for (double c : {-0.1, 1.5, std::nan("")}) {
    EpisodeOptions bad;
    bad.confidence_stop = c;
    EXPECT_EQ(code(bad), absl::StatusCode::kInvalidArgument) << c;
  }
  EpisodeOptions unknown;
  unknown.policy = "bogus";
  EXPECT_EQ(code(unknown), absl::StatusCode::kInvalidArgument);
  EpisodeOptions far;
  far.initial_angle = 4.0;
  EXPECT_EQ(code(far), absl::StatusCode::kInvalidArgument);
  EpisodeOptions dir;
  dir.belief_update = BeliefUpdateKind::kDirichlet;
  auto s = Episode::Create(m, dir).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(Msg(s),
            "model 'test' has no Dirichlet parameters; use naive_bayes or load a model trained "
            "with them");
}

TEST(EpisodeCreate, DirichletStatePolicyNeedsDirichletUpdate) {
  TestModelSpec spec;
  spec.dirichlet = true;
  ObjectModel m = MakeTestModel(spec);  // C = 3, A = 4: 18 features
  auto q = std::make_shared<QNetworkWeights>();
  q->input = PolicyInput::kDirichletState;
  DenseLayer l;
  l.weight = Eigen::MatrixXf::Zero(4, 18);
  l.weight(2, 0) = 1.0f;
  l.bias = Eigen::VectorXf::Zero(4);
  q->layers = {l};
  m.learned_policies["dql"] = {LearnedPolicy::Kind::kQNetwork, "", q, nullptr};
  auto shared = std::make_shared<const ObjectModel>(m);
  EpisodeOptions o;
  o.policy = "dql";
  EXPECT_EQ(Episode::Create(shared, o).status().code(), absl::StatusCode::kInvalidArgument);
  o.belief_update = BeliefUpdateKind::kDirichlet;
  o.initial_angle = 1.0;
  auto ep = MustCreate(shared, o);
  ASSERT_NE(ep, nullptr);
  EXPECT_FALSE(ep->first_action().has_value());  // learned policies do not act on the prior
  auto r = ep->Observe(1.0, PeakedBelief(3, 1));
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->predicted_label, 1);
  ASSERT_TRUE(r->next_action.has_value());
  EXPECT_EQ(r->next_action->index, 2);  // Q = feature 0 for action 2, 0 elsewhere
}

TEST(Episode, FirstActionFromInitialAngle) {
  auto m = MakeSharedTestModel();
  EpisodeOptions o = Sequential();
  o.initial_angle = 0.0;
  auto ep = MustCreate(m, o);
  ASSERT_TRUE(ep->first_action().has_value());
  EXPECT_EQ(ep->first_action()->index, 2);  // +pi/8
  EXPECT_DOUBLE_EQ(ep->first_action()->target_angle, kPi / 8);
  EXPECT_DOUBLE_EQ(ep->first_action()->offset, kPi / 8);
  EXPECT_FALSE(MustCreate(m, Sequential())->first_action().has_value());
}

TEST(Episode, BudgetStopAndObserveAfterDone) {
  auto ep = MustCreate(MakeSharedTestModel(), Sequential(3));
  double angle = 0.0;
  for (int i = 1; i <= 3; ++i) {
    auto r = ep->Observe(angle, PeakedBelief(3, 0, 0.5f), i);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->step, i);
    EXPECT_EQ(r->predicted_label, 0);
    if (i < 3) {
      EXPECT_FALSE(r->done);
      ASSERT_TRUE(r->next_action.has_value());
      EXPECT_EQ(r->next_action->index, 2);
      EXPECT_DOUBLE_EQ(r->next_action->target_angle, angle + kPi / 8);
      angle = r->next_action->target_angle;
    } else {
      EXPECT_TRUE(r->done);
      EXPECT_EQ(r->done_reason, DoneReason::kBudget);
      EXPECT_FALSE(r->next_action.has_value());
    }
  }
  auto again = ep->Observe(angle, PeakedBelief(3, 0));
  EXPECT_EQ(again.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(Msg(again.status()),
            "episode finished after 3 observations (budget); start a new episode");
  const EpisodeSummary s = ep->Summary();
  EXPECT_EQ(s.steps, 3);
  EXPECT_THAT(s.visited_angles, ElementsAre(0.0, kPi / 8, kPi / 4));
  EXPECT_THAT(s.actions, ElementsAre(2, 2));
  EXPECT_TRUE(s.done);
  EXPECT_EQ(s.done_reason, DoneReason::kBudget);
  EXPECT_EQ(s.final_label, 0);
  // [0.5, 0.25, 0.25]^3 normalised: 0.125 / (0.125 + 2 * 0.015625) = 0.8.
  EXPECT_NEAR(s.final_confidence, 0.8, 1e-6);
  EXPECT_STREQ(DoneReasonName(DoneReason::kBudget), "budget");
}

TEST(Episode, ConfidenceStop) {
  EpisodeOptions o = Sequential();
  o.confidence_stop = 0.9;
  auto ep = MustCreate(MakeSharedTestModel(), o);
  auto r = ep->Observe(1.0, PeakedBelief(3, 2, 0.6f));
  ASSERT_TRUE(r.ok());
  EXPECT_FALSE(r->done);
  r = ep->Observe(r->next_action->target_angle, PeakedBelief(3, 2, 0.9f));
  ASSERT_TRUE(r.ok());
  // [0.2 * 0.05, 0.2 * 0.05, 0.6 * 0.9] -> 0.54 / 0.56 = 0.964 >= 0.9.
  EXPECT_NEAR(r->confidence, 0.54 / 0.56, 1e-5);
  EXPECT_TRUE(r->done);
  EXPECT_EQ(r->done_reason, DoneReason::kConfident);
  EXPECT_EQ(r->predicted_label, 2);
}

TEST(Episode, ExhaustedWhenEveryTargetVisited) {
  TestModelSpec spec;
  spec.kind = ActionKind::kAbsolute;
  spec.actions = {0.0, kPi};
  EpisodeOptions o;
  o.policy = "random";
  auto ep = MustCreate(MakeSharedTestModel(spec), o);
  auto r = ep->Observe(0.0, PeakedBelief(3, 0));
  ASSERT_TRUE(r.ok());
  ASSERT_TRUE(r->next_action.has_value());
  EXPECT_EQ(r->next_action->index, 1);  // position 0 is visited
  r = ep->Observe(kPi, PeakedBelief(3, 0));
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(r->done);
  EXPECT_EQ(r->done_reason, DoneReason::kExhausted);
  EXPECT_FALSE(r->next_action.has_value());
}

TEST(Episode, NonRepeatedVisitsMasksVisitedTargets) {
  TestModelSpec spec;
  spec.actions = {-kPi / 8, kPi / 8};
  auto m = MakeSharedTestModel(spec);
  bool revisit_seen = false;
  for (uint64_t seed = 0; seed < 40; ++seed) {
    for (bool nrv : {true, false}) {
      EpisodeOptions o;
      o.policy = "random";
      o.seed = seed;
      o.non_repeated_visits = nrv;
      auto ep = MustCreate(m, o);
      ASSERT_TRUE(ep->Observe(kPi / 2, PeakedBelief(3, 0)).ok());
      auto r = ep->Observe(kPi / 2 + kPi / 8, PeakedBelief(3, 0));
      ASSERT_TRUE(r.ok());
      ASSERT_TRUE(r->next_action.has_value());
      if (nrv) {
        EXPECT_EQ(r->next_action->index, 1) << seed;  // -pi/8 would go back to pi/2
      } else {
        revisit_seen |= r->next_action->index == 0;
      }
    }
  }
  EXPECT_TRUE(revisit_seen);
}

TEST(Episode, BadObservationsAreRejectedAndChangeNothing) {
  auto ep = MustCreate(MakeSharedTestModel(), Sequential());
  ASSERT_TRUE(ep->Observe(1.0, PeakedBelief(3, 1), 1).ok());
  const EpisodeSummary before = ep->Summary();
  const std::vector<double> post(ep->posterior().begin(), ep->posterior().end());
  const size_t mem = ep->MemoryBytes();

  auto check = [&](absl::StatusCode code, double angle, std::vector<float> b, int expected,
                   const std::string& want) {
    auto r = ep->Observe(angle, b, expected);
    EXPECT_EQ(r.status().code(), code) << want;
    EXPECT_THAT(Msg(r.status()), HasSubstr(want));
    EXPECT_EQ(ep->step(), 1);
    EXPECT_EQ(ep->Summary().visited_angles, before.visited_angles);
    EXPECT_EQ(ep->Summary().actions, before.actions);
    EXPECT_EQ(std::vector<double>(ep->posterior().begin(), ep->posterior().end()), post);
    EXPECT_FALSE(ep->done());
  };
  const auto good = PeakedBelief(3, 0);
  check(absl::StatusCode::kInvalidArgument, std::nan(""), good, 0, "right arm's range");
  check(absl::StatusCode::kInvalidArgument, INFINITY, good, 0, "wrist_angle = inf");
  check(absl::StatusCode::kInvalidArgument, kPi + 0.5, good, 0,
        "is outside the right arm's range [0, 3.14159]");
  check(absl::StatusCode::kInvalidArgument, -0.02, good, 0, "outside");
  check(absl::StatusCode::kInvalidArgument, 1.2, {0.5f, 0.5f}, 0,
        "belief has 2 entries but model has 3 labels");
  check(absl::StatusCode::kInvalidArgument, 1.2, {0.5f, -0.1f, 0.6f}, 0, "belief[1]");
  check(absl::StatusCode::kAborted, 1.2, good, 3,
        "episode is at step 1; this observation says step 3");
  check(absl::StatusCode::kAborted, 1.2, good, 1, "episode is at step 1");
  EXPECT_EQ(ep->MemoryBytes(), mem);

  // Within the tolerance outside the range: accepted and clamped.
  auto r = ep->Observe(kPi + 0.005, good, 2);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(ep->Summary().visited_angles.back(), kPi);
  // The slot is the action nearest to the move 1.0 -> pi: +pi/4 (index 3).
  EXPECT_THAT(ep->Summary().actions, ElementsAre(3));
}

TEST(Episode, DirichletBeliefEpisode) {
  TestModelSpec spec;
  spec.dirichlet = true;
  EpisodeOptions o = Sequential();
  o.belief_update = BeliefUpdateKind::kDirichlet;
  auto ep = MustCreate(MakeSharedTestModel(spec), o);
  auto r = ep->Observe(0.0, PeakedBelief(3, 1, 0.7f));
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->predicted_label, 1);
  EXPECT_GT(r->confidence, 0.5);
}

TEST(Episode, MemoryStaysSmallAt136Labels) {
  TestModelSpec spec;
  spec.num_labels = 136;
  auto ep = MustCreate(MakeSharedTestModel(spec), Sequential());
  double angle = 0.0;
  for (int i = 0; i < 6; ++i) {
    auto r = ep->Observe(angle, PeakedBelief(136, i, 0.3f));
    ASSERT_TRUE(r.ok());
    if (r->next_action) angle = r->next_action->target_angle;
  }
  // 10,000 such episodes must fit well inside 200 MB with the server's share.
  EXPECT_LT(ep->MemoryBytes(), 5000u);
  EXPECT_GT(ep->MemoryBytes(), 136u * 20);
}

}  // namespace
}  // namespace rubi::aor
