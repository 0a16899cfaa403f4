// The guided baselines of chapter 6 (models/aor_learn/guided.h): on a toy
// task where one wrist position is informative and the others are not, GNFQ
// and guided actor-critic trained on BTS-softmax rollouts must beat random
// through the benchmark's own path (Evaluate: Episode on the model); the
// inputs they refuse; the static-OR evaluation row.
#include <cmath>
#include <memory>
#include <numbers>
#include <random>

#include "gtest/gtest.h"
#include "models/aor_learn/eval.h"
#include "models/aor_learn/guided.h"
#include "models/aor_learn/learners.h"

namespace rubi::aor::learn {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr int kLabels = 4;

ObjectModel ToyModel() {
  ObjectModel m;
  m.name = "toy";
  m.labels = {"a", "b", "c", "d"};
  m.actions.kind = ActionKind::kAbsolute;
  m.actions.values = {0.0, kPi / 2, kPi};
  m.angle_tolerance = 0.1;
  return m;
}

// Frames at 0, pi/2, pi: only pi/2 shows the label (0.7 on it); the ends are
// near-uniform noise. Random over the unvisited positions finds pi/2 with the
// first action from an end half of the time; a learned policy always can.
std::vector<BeliefTrack> ToyTracks(int per_label, Arm arm, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::vector<BeliefTrack> out;
  for (int c = 0; c < kLabels; ++c) {
    for (int k = 0; k < per_label; ++k) {
      BeliefTrack t;
      t.id = "toy" + std::to_string(c) + "_" + std::to_string(k);
      t.label = c;
      t.arm = arm;
      for (double angle : {0.0, kPi / 2, kPi}) {
        std::vector<float> b(kLabels);
        float s = 0;
        for (int j = 0; j < kLabels; ++j) s += b[j] = 1.0f + 0.3f * u(rng);
        for (float& x : b) x /= s;
        if (angle == kPi / 2) {
          for (float& x : b) x *= 0.3f;
          b[c] += 0.7f;
        }
        t.frames.push_back({angle, b});
      }
      out.push_back(std::move(t));
    }
  }
  return out;
}

struct Toy {
  ObjectModel model = ToyModel();
  std::vector<BeliefTrack> train = ToyTracks(6, Arm::kRight, 1);
  std::vector<BeliefTrack> test = ToyTracks(6, Arm::kRight, 2);
  BtsResult bts;
  Toy() {
    BtsOptions bo;
    bo.input = PolicyInput::kRankedContext;
    bo.rollouts_per_root = 2;
    bts = RunBts(model, train, bo);
  }
};

double AfterOneAction(const Toy& toy, std::shared_ptr<const ObjectModel> m,
                      const std::string& policy) {
  absl::StatusOr<EvalResult> r = Evaluate(Row(policy, m, &toy.test, policy), Arm::kRight, 2, 5);
  EXPECT_TRUE(r.ok()) << r.status();
  return r.ok() ? r->mean[1] : 0.0;
}

TEST(GuidedLearnersTest, GnfqAndGuidedActorCriticBeatRandomOnTheToyTask) {
  Toy toy;
  ASSERT_FALSE(toy.bts.rollouts.empty());
  for (const Rollout& ro : toy.bts.rollouts) {
    ASSERT_EQ(ro.rewards.size(), ro.actions.size());
    ASSERT_EQ(ro.behaviour.size(), ro.actions.size());
  }
  GuidedOptions go;
  go.epochs = 60;
  go.batch = 32;
  ObjectModel m = toy.model;
  for (const char* name : {"gnfq", "acg"}) {
    GuidedStats st;
    absl::StatusOr<QNetworkWeights> w =
        std::string(name) == "gnfq"
            ? TrainGnfq(toy.bts.rollouts, 3, PolicyInput::kRankedContext, go, {}, &st)
            : TrainGuidedActorCritic(toy.bts.rollouts, 3, PolicyInput::kRankedContext, go, {}, &st);
    ASSERT_TRUE(w.ok()) << w.status();
    EXPECT_EQ(w->input, PolicyInput::kRankedContext);
    ASSERT_EQ(st.epoch_loss.size(), 60u);
    EXPECT_LT(st.epoch_loss.back(), st.epoch_loss.front()) << name;
    EXPECT_GT(st.ess_share, 0.0);
    EXPECT_LE(st.ess_share, 1.0 + 1e-9);
    LearnedPolicy lp;
    lp.kind = LearnedPolicy::Kind::kQNetwork;
    lp.qnet = std::make_shared<QNetworkWeights>(*std::move(w));
    m.learned_policies[name] = lp;
  }
  auto shared = std::make_shared<const ObjectModel>(m);
  const double random = AfterOneAction(toy, shared, "random");
  const double gnfq = AfterOneAction(toy, shared, "gnfq");
  const double acg = AfterOneAction(toy, shared, "acg");
  // Random finds pi/2 from an end half of the time (about 0.67 overall here);
  // always going to pi/2 gives nearly 1.
  EXPECT_LT(random, 0.85);
  EXPECT_GT(gnfq, random + 0.15) << "random " << random;
  EXPECT_GT(acg, random + 0.15) << "random " << random;
}

TEST(GuidedLearnersTest, UnguidedRandomRolloutsCarryUniformBehaviour) {
  Toy toy;
  const std::vector<Rollout> ro =
      RandomRollouts(toy.model, toy.train, PolicyInput::kRankedContext, 1, 2, 10.0, 3);
  ASSERT_EQ(ro.size(), toy.train.size() * 3);
  for (const Rollout& r : ro) {
    ASSERT_EQ(r.actions.size(), 2u);  // 3 positions: 2 unvisited after the first view
    EXPECT_FLOAT_EQ(r.behaviour[0], 0.5f);
    EXPECT_FLOAT_EQ(r.behaviour[1], 1.0f);
    for (float x : r.rewards) EXPECT_TRUE(x == 10.0f || x == -10.0f);
  }
  GuidedOptions go;
  go.guided = false;
  go.epochs = 2;
  GuidedStats st;
  ASSERT_TRUE(TrainGnfq(ro, 3, PolicyInput::kRankedContext, go, {}, &st).ok());
  EXPECT_DOUBLE_EQ(st.ess_share, 1.0);
}

TEST(GuidedLearnersTest, RefusesRolloutsWithoutRewardsOrWithWrongShapes) {
  Toy toy;
  std::vector<Rollout> ro = toy.bts.rollouts;
  ro[0].rewards.clear();
  absl::StatusOr<QNetworkWeights> w =
      TrainGnfq(ro, 3, PolicyInput::kRankedContext, GuidedOptions{});
  ASSERT_FALSE(w.ok());
  EXPECT_EQ(w.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(w.status().message().find("rollout 0"), std::string::npos) << w.status();
  ro = toy.bts.rollouts;
  ro[1].actions[0] = 7;
  w = TrainGuidedActorCritic(ro, 3, PolicyInput::kRankedContext, GuidedOptions{});
  ASSERT_FALSE(w.ok());
  EXPECT_NE(w.status().message().find("action 7 of 3"), std::string::npos) << w.status();
  EXPECT_FALSE(TrainGnfq({}, 3, PolicyInput::kRankedContext, GuidedOptions{}).ok());
}

TEST(StaticBaselineTest, RandomViewsIgnoreThePolicysTargets) {
  // With random views the fused frames are drawn from the whole track, so
  // from a start at pi/2 with "sequential" (which would go to 0 first) the
  // static row's accuracy after 1 action differs from the sequential row's
  // and varies over evaluation seeds.
  Toy toy;
  auto m = std::make_shared<const ObjectModel>(toy.model);
  EvalRow seq = Row("sequential", m, &toy.test, "sequential", BeliefUpdateKind::kNaiveBayes, false);
  EvalRow stat = seq;
  stat.random_views = true;
  absl::StatusOr<EvalResult> a = Evaluate(seq, Arm::kRight, 2, 5);
  absl::StatusOr<EvalResult> b = Evaluate(stat, Arm::kRight, 2, 5);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->seeds, 1);
  EXPECT_EQ(b->seeds, 5);
  EXPECT_DOUBLE_EQ(a->mean[0], b->mean[0]);
  EXPECT_GT(b->std[1], 0.0);
  EXPECT_NE(a->mean[1], b->mean[1]);
}

EvalResult Result(std::string name, std::vector<double> mean, std::vector<double> std, int seeds) {
  EvalResult r;
  r.name = std::move(name);
  r.mean = std::move(mean);
  r.std = std::move(std);
  r.seeds = seeds;
  r.starts = 10;
  return r;
}

TEST(AggregateOverRunsTest, SeedIndependentRowsKeepTheirEvaluationSpread) {
  const EvalResult fixed = Result("random", {0.5, 0.6}, {0.0, 0.02}, 5);
  const EvalResult l1 = Result("gnfq", {0.5, 0.7}, {0.0, 0.0}, 1);
  const EvalResult l2 = Result("gnfq", {0.5, 0.8}, {0.0, 0.0}, 1);
  absl::StatusOr<std::vector<EvalResult>> agg = AggregateOverRuns({{fixed, l1}, {fixed, l2}});
  ASSERT_TRUE(agg.ok()) << agg.status();
  ASSERT_EQ(agg->size(), 2u);
  EXPECT_FALSE((*agg)[0].over_training_seeds);
  EXPECT_EQ((*agg)[0].seeds, 5);
  EXPECT_DOUBLE_EQ((*agg)[0].std[1], 0.02);
  EXPECT_TRUE((*agg)[1].over_training_seeds);
  EXPECT_EQ((*agg)[1].seeds, 2);
  EXPECT_NEAR((*agg)[1].mean[1], 0.75, 1e-12);
  EXPECT_NEAR((*agg)[1].std[1], std::sqrt(0.005), 1e-12);
  // A learned row whose runs agree still reports its training-seed spread (0).
  EvalResult acg = Result("acg", {0.5, 0.7}, {0.0, 0.0}, 1);
  acg.learned = true;
  absl::StatusOr<std::vector<EvalResult>> same = AggregateOverRuns({{acg}, {acg}, {acg}});
  ASSERT_TRUE(same.ok()) << same.status();
  EXPECT_TRUE((*same)[0].over_training_seeds);
  EXPECT_EQ((*same)[0].seeds, 3);
  EXPECT_NE(ResultsMarkdown(*same).find("| acg | 3 train |"), std::string::npos);
  const std::string md = StepsToAccuracyMarkdown(*agg, {0.55, 0.65, 0.9});
  EXPECT_NE(md.find("| random | 0.600 (1) | 1 | - | - |"), std::string::npos) << md;
  EXPECT_NE(md.find("| gnfq | 0.750 (1) | 1 | 1 | - |"), std::string::npos) << md;
}

}  // namespace
}  // namespace rubi::aor::learn
