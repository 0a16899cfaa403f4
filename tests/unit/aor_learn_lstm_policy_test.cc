// The LSTM policy's learning inputs and targets: soft-target cross entropy
// (gradient check, equality with hard labels), the context features the core
// and the trainer share, their round trip through a model directory and an
// episode, imitation accuracy and the validation splits.
#include <cmath>
#include <filesystem>
#include <numbers>
#include <random>

#include "gtest/gtest.h"
#include "models/aor/episode.h"
#include "models/aor/nn.h"
#include "models/aor/policy.h"
#include "models/aor_learn/learners.h"
#include "models/aor_learn/nets.h"
#include "models/aor_learn/validation.h"
#include "tests/unit/aor_learn_test_util.h"

namespace rubi::aor::learn {
namespace {

constexpr double kPi = std::numbers::pi;

using test_util::RandomMatrix;

TEST(LstmSoftTargetTest, GradientMatchesFiniteDifferences) {
  Lstm net(3, 4, 2, 3, 31);
  const std::vector<Eigen::MatrixXf> x = {RandomMatrix(3, 2, 32), RandomMatrix(3, 2, 33)};
  Eigen::MatrixXf y0(3, 2), y1(3, 2);
  y0 << 0.5f, 0.0f, 0.5f, 0.2f, 0.0f, 0.8f;
  y1 << 0.0f, 1.0f, 0.0f, 0.0f, 0.0f, 0.0f;  // second column: no target
  const std::vector<Eigen::MatrixXf> y = {y0, y1};
  std::vector<Eigen::MatrixXf> g;
  net.Loss(x, y, &g);
  const float eps = 5e-3f;
  for (size_t t = 0; t < net.params().tensors.size(); ++t) {
    Eigen::MatrixXf& p = *net.params().tensors[t];
    for (int i = 0; i < p.size(); ++i) {
      const float keep = p.data()[i];
      p.data()[i] = keep + eps;
      const double lp = net.Loss(x, y, nullptr);
      p.data()[i] = keep - eps;
      const double lm = net.Loss(x, y, nullptr);
      p.data()[i] = keep;
      EXPECT_NEAR(g[t].data()[i], (lp - lm) / (2 * eps), 2e-3) << "tensor " << t << " entry " << i;
    }
  }
}

TEST(LstmSoftTargetTest, SoftLossIsTheMixtureOfHardLosses) {
  // -sum_a y_a log p_a is linear in y: a 0.25 / 0.75 target gives
  // 0.25 * loss(label 0) + 0.75 * loss(label 2) at one labelled step.
  Lstm net(2, 3, 1, 3, 41);
  const std::vector<Eigen::MatrixXf> x = {RandomMatrix(2, 1, 42)};
  Eigen::MatrixXf y(3, 1);
  y << 0.25f, 0.0f, 0.75f;
  const double soft = net.Loss(x, std::vector<Eigen::MatrixXf>{y}, nullptr);
  const double h0 = net.Loss(x, std::vector<std::vector<int>>{{0}}, nullptr);
  const double h2 = net.Loss(x, std::vector<std::vector<int>>{{2}}, nullptr);
  EXPECT_NEAR(soft, 0.25 * h0 + 0.75 * h2, 1e-5);
}

ObjectModel ThreeLabelModel() {
  ObjectModel m;
  m.name = "ctx";
  m.labels = {"a", "b", "c"};
  m.actions.kind = ActionKind::kAbsolute;
  m.actions.values = {0.0, kPi / 2, kPi};
  m.angle_tolerance = 0.1;
  return m;
}

TEST(ContextFeaturesTest, HandComputedValues) {
  const ObjectModel m = ThreeLabelModel();
  const std::vector<double> post = {1e-2, 0.99, 1e-6};
  const bool allowed[3] = {true, false, true};
  PolicyContext ctx;
  ctx.model = &m;
  ctx.arm = Arm::kLeft;
  ctx.current_angle = kPi / 4;
  ctx.posterior = post;
  ctx.allowed = std::span<const bool>(allowed, 3);
  std::vector<float> f;
  PosteriorContextFeatures(ctx, false, &f);
  // 1 + ln(p) / ln(1e4): 1e-2 -> 0.5; 0.99 -> 1 - 0.01005 / 9.2103; 1e-6 floored -> 0.
  ASSERT_EQ(f.size(), 3u + 1u + 3u);
  EXPECT_NEAR(f[0], 0.5, 1e-6);
  EXPECT_NEAR(f[1], 1.0 + std::log(0.99) / std::log(1e4), 1e-6);
  EXPECT_NEAR(f[2], 0.0, 1e-6);
  EXPECT_NEAR(f[3], 0.25, 1e-6);  // pi/4 of [0, pi]
  EXPECT_EQ(f[4], 1.0f);
  EXPECT_EQ(f[5], 0.0f);
  EXPECT_EQ(f[6], 1.0f);
  PosteriorContextFeatures(ctx, true, &f);
  EXPECT_NEAR(f[0], 1.0 + std::log(0.99) / std::log(1e4), 1e-6);
  EXPECT_NEAR(f[1], 0.5, 1e-6);
  EXPECT_NEAR(f[2], 0.0, 1e-6);
  EXPECT_NEAR(f[3], 0.25, 1e-6);
}

BeliefTrack Track(int label, Arm arm, std::vector<std::pair<double, std::vector<float>>> frames) {
  BeliefTrack t;
  t.id = "t" + std::to_string(label);
  t.label = label;
  t.arm = arm;
  for (auto& [a, b] : frames) t.frames.push_back({a, b});
  return t;
}

TEST(ContextFeaturesTest, TrainerFeaturesMatchWhatTheEpisodeFeedsTheLstm) {
  // A ranked-context LSTM saved in a model directory, loaded and run by an
  // Episode, must see exactly StateFeatures: its softmax after two
  // observations equals the trainer's LstmStep on StateFeatures.
  ObjectModel m = ThreeLabelModel();
  const BeliefTrack t =
      Track(1, Arm::kRight,
            {{0.0, {0.2f, 0.5f, 0.3f}}, {kPi / 2, {0.1f, 0.7f, 0.2f}}, {kPi, {0.6f, 0.3f, 0.1f}}});
  Lstm net(3 + 1 + 3, 5, 2, 3, 51);
  auto w = std::make_shared<LstmWeights>(net.ToWeights(PolicyInput::kRankedContext));
  LearnedPolicy lp;
  lp.kind = LearnedPolicy::Kind::kLstm;
  lp.lstm = w;
  m.learned_policies["lstm"] = lp;
  const auto dir = std::filesystem::temp_directory_path() / "rubi_lstm_ctx_test";
  ASSERT_TRUE(SaveObjectModel(m, dir, "test").ok());
  auto loaded = LoadObjectModel(dir);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  ASSERT_EQ((*loaded)->learned_policies.at("lstm").lstm->input, PolicyInput::kRankedContext);
  EpisodeOptions eo;
  eo.arm = Arm::kRight;
  eo.policy = "lstm";
  eo.max_steps = 3;
  auto ep = Episode::Create(*loaded, eo);
  ASSERT_TRUE(ep.ok()) << ep.status();
  SimState s;
  s.Start(&t, 1);
  LstmState st = LstmInitialState(*w);
  auto r = (*ep)->Observe(t.frames[1].angle, t.frames[1].belief);
  ASSERT_TRUE(r.ok() && r->next_action.has_value());
  Eigen::VectorXf p = LstmStep(*w, StateFeatures(m, s, PolicyInput::kRankedContext), &st);
  // Position pi/2 is visited: the choice is the better of actions 0 and 2.
  EXPECT_EQ(r->next_action->index, p[0] >= p[2] ? 0 : 2);
  std::filesystem::remove_all(dir);
}

TEST(ImitationAccuracyTest, CountsTiesAndSkipsUnlabelledSteps) {
  // A network with zero weights outputs uniform probabilities; its masked
  // argmax is the first allowed action. Step 1: target best {0, 2} and 0 is
  // allowed -> hit. Step 2: action 0 masked, best target is action 2, argmax
  // is action 1 -> miss. Step 3: no target.
  Lstm net(3 + 1 + 3, 4, 1, 3, 61);
  for (auto* p : net.params().tensors) p->setZero();
  const LstmWeights w = net.ToWeights(PolicyInput::kPosteriorContext);
  Rollout r;
  r.inputs = {{1, 0, 0, 0.5f, 1, 1, 1}, {1, 0, 0, 0.5f, 0, 1, 1}, {1, 0, 0, 0.5f, 1, 1, 1}};
  r.actions = {0, 2, 1};
  r.targets = {{0.5f, 0.0f, 0.5f}, {0.0f, 0.1f, 0.9f}, {}};
  EXPECT_DOUBLE_EQ(ImitationAccuracy(w, {r}), 0.5);
}

TEST(ValidationSplitTest, GraspsHoldOutTheLastTrackOfEachLabelAndArm) {
  std::vector<BeliefTrack> train;
  for (int label : {0, 0, 1, 1, 0}) train.push_back(Track(label, Arm::kLeft, {{0.0, {1, 0}}}));
  train.push_back(Track(0, Arm::kRight, {{0.0, {1, 0}}}));
  const std::vector<bool> v = ValidationSplit(train, 2, ValidationKind::kGrasps, 1);
  EXPECT_EQ(v, (std::vector<bool>{false, false, false, true, true, true}));
  // Objects: 40% of 5 labels = 2 labels, every track of them.
  std::vector<BeliefTrack> five;
  for (int label = 0; label < 5; ++label)
    for (int k = 0; k < 2; ++k) five.push_back(Track(label, Arm::kLeft, {{0.0, {1, 0}}}));
  const std::vector<bool> o = ValidationSplit(five, 5, ValidationKind::kObjects, 1);
  int held = 0;
  for (size_t i = 0; i < o.size(); i += 2) {
    EXPECT_EQ(o[i], o[i + 1]) << "label " << i / 2;
    held += o[i];
  }
  EXPECT_EQ(held, 2);
}

TEST(ValidationSplitTest, AngleBlockRemovesEachObjectsThirdOfTheRange) {
  // Range [0, 3]: label 0 loses [0, 1), label 1 [1, 2), label 2 [2, 3]
  // (the top block includes the end). Validation tracks are dropped; the
  // split holds out the same tracks as kGrasps.
  const std::vector<std::pair<double, std::vector<float>>> frames = {
      {0.0, {1, 0}}, {0.5, {1, 0}}, {1.0, {1, 0}}, {1.5, {1, 0}}, {2.0, {1, 0}}, {3.0, {1, 0}}};
  std::vector<BeliefTrack> train;
  for (int label : {0, 1, 2, 0}) train.push_back(Track(label, Arm::kLeft, frames));
  const std::vector<bool> val = ValidationSplit(train, 3, ValidationKind::kAngleBlock, 1);
  EXPECT_EQ(val, ValidationSplit(train, 3, ValidationKind::kGrasps, 1));
  EXPECT_EQ(val, (std::vector<bool>{false, true, true, true}));
  const std::vector<BeliefTrack> blocked =
      AngleBlockTracks(train, {false, false, false, true}, 0.0, 3.0);
  ASSERT_EQ(blocked.size(), 3u);
  auto angles = [](const BeliefTrack& t) {
    std::vector<double> a;
    for (const auto& f : t.frames) a.push_back(f.angle);
    return a;
  };
  EXPECT_EQ(angles(blocked[0]), (std::vector<double>{1.0, 1.5, 2.0, 3.0}));
  EXPECT_EQ(angles(blocked[1]), (std::vector<double>{0.0, 0.5, 2.0, 3.0}));
  EXPECT_EQ(angles(blocked[2]), (std::vector<double>{0.0, 0.5, 1.0, 1.5}));
}

}  // namespace
}  // namespace rubi::aor::learn
