// Learning-side maths: logistic regression, temperature, MLP and LSTM
// gradients, Belief Tree Search on a hand-computed toy, DQL on a toy.
#include <cmath>
#include <numbers>
#include <random>

#include "gtest/gtest.h"
#include "models/aor/episode.h"
#include "models/aor/nn.h"
#include "models/aor_learn/learners.h"
#include "models/aor_learn/nets.h"
#include "models/aor_learn/observation.h"
#include "tests/unit/aor_learn_test_util.h"

namespace rubi::aor::learn {
namespace {

constexpr double kPi = std::numbers::pi;

using test_util::RandomMatrix;

TEST(LogRegTest, GradientMatchesFiniteDifferences) {
  const Eigen::MatrixXf z = RandomMatrix(12, 4, 1);
  std::vector<int> y = {0, 1, 2, 0, 1, 2, 0, 1, 2, 0, 1, 2};
  std::vector<float> w = {1, 2, 0.5f, 1, 1, 1, 3, 1, 1, 0.2f, 1, 1};
  LogReg m;
  m.weight = RandomMatrix(3, 4, 2) * 0.3f;
  m.bias = RandomMatrix(3, 1, 3).col(0);
  LogReg g;
  LogRegLoss(m, z, y, w, 0.1, &g);
  const float eps = 1e-2f;
  for (int i = 0; i < m.weight.size(); ++i) {
    LogReg p = m, q = m;
    p.weight.data()[i] += eps;
    q.weight.data()[i] -= eps;
    const double num =
        (LogRegLoss(p, z, y, w, 0.1, nullptr) - LogRegLoss(q, z, y, w, 0.1, nullptr)) / (2 * eps);
    EXPECT_NEAR(g.weight.data()[i], num, 2e-3) << "weight " << i;
  }
  for (int i = 0; i < 3; ++i) {
    LogReg p = m, q = m;
    p.bias[i] += eps;
    q.bias[i] -= eps;
    const double num =
        (LogRegLoss(p, z, y, w, 0.1, nullptr) - LogRegLoss(q, z, y, w, 0.1, nullptr)) / (2 * eps);
    EXPECT_NEAR(g.bias[i], num, 2e-3) << "bias " << i;
  }
}

TEST(LogRegTest, LearnsSeparableClusters) {
  // Three well-separated clusters in 2-D.
  Eigen::MatrixXf z(60, 2);
  std::vector<int> y;
  const Eigen::MatrixXf noise = RandomMatrix(60, 2, 4) * 0.3f;
  const float centres[3][2] = {{3, 0}, {-3, 0}, {0, 3}};
  for (int i = 0; i < 60; ++i) {
    y.push_back(i % 3);
    z(i, 0) = centres[i % 3][0] + noise(i, 0);
    z(i, 1) = centres[i % 3][1] + noise(i, 1);
  }
  const LogReg m = TrainLogReg(z, y, 3, {}, LogRegOptions{1e-4, 200, 0.5});
  const Eigen::MatrixXf p = Softmax(m.Logits(z), 1.0);
  int correct = 0;
  for (int i = 0; i < 60; ++i) {
    Eigen::Index arg;
    p.row(i).maxCoeff(&arg);
    correct += arg == y[i];
  }
  EXPECT_EQ(correct, 60);
  EXPECT_LT(LogRegLoss(m, z, y, {}, 0.0, nullptr), 0.05);
}

TEST(TemperatureTest, FitReducesNllOfOverconfidentLogits) {
  // Logits whose argmax is right 70% of the time, scaled to be overconfident.
  Eigen::MatrixXf logits = Eigen::MatrixXf::Zero(100, 3);
  std::vector<int> y;
  for (int i = 0; i < 100; ++i) {
    y.push_back(i % 3);
    logits(i, i % 10 < 7 ? i % 3 : (i + 1) % 3) = 8.0f;
  }
  const double t = FitTemperature(logits, y);
  EXPECT_GT(t, 1.5);
  EXPECT_LT(MeanNll(logits, y, t), MeanNll(logits, y, 1.0) - 0.5);
  // The argmax, hence single-view accuracy, is unchanged by any temperature.
  const Eigen::MatrixXf a = Softmax(logits, 1.0), b = Softmax(logits, t);
  for (int i = 0; i < 100; ++i) {
    Eigen::Index ia, ib;
    a.row(i).maxCoeff(&ia);
    b.row(i).maxCoeff(&ib);
    EXPECT_EQ(ia, ib);
  }
}

TEST(ClassNormalisedTest, DividesColumnsByMassAndRenormalises) {
  Eigen::MatrixXf p(2, 2);
  p << 0.5f, 0.5f, 0.2f, 0.8f;
  Eigen::VectorXf mass(2);
  mass << 1.0f, 4.0f;  // class 1 is predicted 4x as much overall
  const Eigen::MatrixXf l = ClassNormalised(p, mass);
  EXPECT_NEAR(l(0, 0), 0.5 / (0.5 + 0.125), 1e-6);  // 0.8
  EXPECT_NEAR(l(1, 0), 0.2 / (0.2 + 0.2), 1e-6);    // 0.5
}

TEST(MlpTest, GradientMatchesFiniteDifferences) {
  Mlp net({3, 5, 4, 2}, 7);
  const Eigen::MatrixXf x = RandomMatrix(3, 4, 8);
  const Eigen::MatrixXf r = RandomMatrix(2, 4, 9);  // loss = sum(out .* r)
  net.Forward(x);
  const std::vector<Eigen::MatrixXf> g = net.Backward(r);
  const float eps = 1e-2f;
  for (size_t t = 0; t < net.params().tensors.size(); ++t) {
    Eigen::MatrixXf& p = *net.params().tensors[t];
    for (int i = 0; i < p.size(); ++i) {
      const float keep = p.data()[i];
      p.data()[i] = keep + eps;
      const double lp = net.Forward(x).cwiseProduct(r).sum();
      p.data()[i] = keep - eps;
      const double lm = net.Forward(x).cwiseProduct(r).sum();
      p.data()[i] = keep;
      EXPECT_NEAR(g[t].data()[i], (lp - lm) / (2 * eps), 5e-3) << "tensor " << t << " entry " << i;
    }
  }
}

TEST(LstmTest, GradientMatchesFiniteDifferences) {
  Lstm net(3, 4, 2, 3, 11);
  std::vector<Eigen::MatrixXf> x = {RandomMatrix(3, 2, 12), RandomMatrix(3, 2, 13),
                                    RandomMatrix(3, 2, 14)};
  std::vector<std::vector<int>> y = {{0, 2}, {1, -1}, {2, 0}};
  std::vector<Eigen::MatrixXf> g;
  net.Loss(x, y, &g);
  const float eps = 5e-3f;
  int checked = 0;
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
      ++checked;
    }
  }
  EXPECT_EQ(checked, (16 * 3 + 16 * 4 + 16) + (16 * 4 + 16 * 4 + 16) + 3 * 4 + 3);
}

TEST(LstmTest, ExportedWeightsRunTheSameInTheCore) {
  // The core's LstmStep must reproduce the trainer's forward pass: the loss of
  // one labelled step equals -log of the core's softmax output.
  Lstm net(3, 4, 3, 2, 21);
  const LstmWeights w = net.ToWeights(PolicyInput::kPosterior);
  std::vector<Eigen::MatrixXf> x = {RandomMatrix(3, 1, 22), RandomMatrix(3, 1, 23)};
  std::vector<std::vector<int>> y = {{-1}, {1}};
  const double loss = net.Loss(x, y, nullptr);
  LstmState s = LstmInitialState(w);
  std::vector<float> x0(x[0].data(), x[0].data() + 3), x1(x[1].data(), x[1].data() + 3);
  LstmStep(w, x0, &s);
  const Eigen::VectorXf p = LstmStep(w, x1, &s);
  EXPECT_NEAR(loss, -std::log(p[1]), 1e-5);
}

// Two objects; track of object 0 with frames at 0, pi/2, pi (see the BTS test).
ObjectModel ToyModel(std::vector<double> positions) {
  ObjectModel m;
  m.name = "toy";
  m.labels = {"a", "b"};
  m.actions.kind = ActionKind::kAbsolute;
  m.actions.values = std::move(positions);
  m.angle_tolerance = 0.1;
  return m;
}

BeliefTrack Track(int label, std::vector<std::pair<double, std::vector<float>>> frames) {
  BeliefTrack t;
  t.id = "t" + std::to_string(label);
  t.label = label;
  for (auto& [a, b] : frames) t.frames.push_back({a, b});
  return t;
}

// The BTS tests' training track of object 0: frames at 0, pi/2 (wrong belief), pi.
BeliefTrack ToyTrack() {
  return Track(0, {{0.0, {0.4f, 0.6f}}, {kPi / 2, {0.45f, 0.55f}}, {kPi, {0.9f, 0.1f}}});
}

// A second track of object 0 whose frame at pi looks like ToyTrack's at pi/2.
BeliefTrack LookAlikeTrack() { return Track(0, {{0.0, {0.9f, 0.1f}}, {kPi, {0.45f, 0.55f}}}); }

// gamma 0.5, reward 10, epsilon 12 (Theorem 1: h = 2, delta = 0.15).
BtsOptions ToyBtsOptions() {
  BtsOptions o;
  o.gamma = 0.5;
  o.reward = 10;
  o.epsilon = 12;
  return o;
}

TEST(BtsTest, RootValuesOfTwoObjectTwoActionToy) {
  const ObjectModel m = ToyModel({0.0, kPi});
  const std::vector<BeliefTrack> train = {ToyTrack()};
  BtsOptions o = ToyBtsOptions();  // Theorem 1: h = ceil(log_0.5(0.3)) = 2, delta = 0.15
  ASSERT_EQ(BtsHeight(o), 2);
  EXPECT_DOUBLE_EQ(BtsDelta(o), 0.15);
  // From pi/2 (belief wrong): going to 0 is wrong again (-10), then pi fixes it
  // (+10): -10 + 0.5 * 10 = -5. Going to pi is right (+10) and stays right
  // after 0 (+10): 10 + 0.5 * 10 = 15.
  const std::vector<double> q = BtsRootQ(m, train, 0, 1, o);
  ASSERT_EQ(q.size(), 2u);
  EXPECT_DOUBLE_EQ(q[0], -5.0);
  EXPECT_DOUBLE_EQ(q[1], 15.0);
}

TEST(BtsTest, SameAnglePoolingIgnoresLookAlikeBeliefsAtOtherAngles) {
  // Track 1's frame at pi shows exactly the root's belief (L1 0) and track 0's
  // frame at 0 is 0.1 away: both within delta 0.15 of the root (track 0, pi/2),
  // so Algorithm 3 pools them. Track 1's frame cannot go to pi (it is there),
  // track 0's frame cannot go to 0, so only Q(0) mixes in track 1's value of
  // going to 0 from pi (right at once, +10 ...), which lifts it above -5. With
  // pool_same_angle no other belief sits at pi/2: the root keeps its own
  // (-5, 15) of RootValuesOfTwoObjectTwoActionToy.
  const ObjectModel m = ToyModel({0.0, kPi});
  const std::vector<BeliefTrack> train = {ToyTrack(), LookAlikeTrack()};
  BtsOptions o = ToyBtsOptions();
  o.rollouts_per_root = 0;
  const BtsResult pooled = RunBts(m, train, o);
  ASSERT_EQ(pooled.root_q.size(), 5u);
  EXPECT_GT(pooled.root_q[1][0], -4.0);
  EXPECT_DOUBLE_EQ(pooled.root_q[1][1], 15.0);
  o.pool_same_angle = true;
  const BtsResult same = RunBts(m, train, o);
  EXPECT_DOUBLE_EQ(same.root_q[1][0], -5.0);
  EXPECT_DOUBLE_EQ(same.root_q[1][1], 15.0);
}

TEST(BtsTest, OnlineQPlansWithTheTrainingHypothesisNotTheTestTrack) {
  // The live state is on a test track of the other label whose future frames
  // differ, but its belief at pi/2 equals the training frame's: the Q values
  // are those of the training track's tree, (-5, 15) with two levels left.
  // With one level left only the immediate reward counts: going to 0 fuses
  // (0.45, 0.55) x (0.4, 0.6), still wrong (-10); pi gives (0.405, 0.055),
  // right (+10).
  const ObjectModel m = ToyModel({0.0, kPi});
  const std::vector<BeliefTrack> train = {ToyTrack()};
  const BeliefTrack test =
      Track(1, {{0.0, {0.1f, 0.9f}}, {kPi / 2, {0.45f, 0.55f}}, {kPi, {0.2f, 0.8f}}});
  BtsOptions o = ToyBtsOptions();
  SimState s;
  s.Start(&test, 1);
  const std::vector<double> q2 = OnlineBtsQ(m, train, s, o, 2);
  ASSERT_EQ(q2.size(), 2u);
  EXPECT_DOUBLE_EQ(q2[0], -5.0);
  EXPECT_DOUBLE_EQ(q2[1], 15.0);
  const std::vector<double> q1 = OnlineBtsQ(m, train, s, o, 1);
  EXPECT_DOUBLE_EQ(q1[0], -10.0);
  EXPECT_DOUBLE_EQ(q1[1], 10.0);
  // After moving to pi the position pi is visited: its Q is NaN.
  s.Observe(2);
  const std::vector<double> q = OnlineBtsQ(m, train, s, o, 1);
  EXPECT_FALSE(std::isnan(q[0]));
  EXPECT_TRUE(std::isnan(q[1]));
}

TEST(BtsTest, MaxHeightCapsTheHorizonAtTheLastReward) {
  // rubi-train's relative-action BTS caps Theorem 1's h (2 here); at 1 only
  // the immediate reward counts (OnlineQPlansWithTheTrainingHypothesis... with
  // one level left), and rollouts stop after one action.
  const ObjectModel m = ToyModel({0.0, kPi});
  const std::vector<BeliefTrack> train = {ToyTrack()};
  BtsOptions o = ToyBtsOptions();
  o.max_height = 1;
  const std::vector<double> q = BtsRootQ(m, train, 0, 1, o);
  ASSERT_EQ(q.size(), 2u);
  EXPECT_DOUBLE_EQ(q[0], -10.0);
  EXPECT_DOUBLE_EQ(q[1], 10.0);
  const BtsResult r = RunBts(m, train, o);
  EXPECT_EQ(r.height, 1);
  ASSERT_FALSE(r.rollouts.empty());
  for (const Rollout& ro : r.rollouts) EXPECT_EQ(ro.actions.size(), 1u);
}

TEST(BtsTest, RootStrideExpandsEveryKthRootWithTheSamePools) {
  // The timing probe's subset of roots: every second frame is a root, and
  // each keeps the Q it has in the full run (its pool still draws on every
  // frame, here track 1's look-alike at pi for the root at pi/2).
  const ObjectModel m = ToyModel({0.0, kPi});
  const std::vector<BeliefTrack> train = {ToyTrack(), LookAlikeTrack()};
  BtsOptions o = ToyBtsOptions();
  o.rollouts_per_root = 0;
  const BtsResult full = RunBts(m, train, o);
  ASSERT_EQ(full.roots, 5);
  o.root_stride = 2;
  const BtsResult part = RunBts(m, train, o);
  ASSERT_EQ(part.roots, 3);
  ASSERT_EQ(part.root_q.size(), 3u);
  for (size_t i = 0; i < part.root_q.size(); ++i) {
    for (size_t a = 0; a < 2; ++a) {
      const double x = part.root_q[i][a], y = full.root_q[2 * i][a];
      EXPECT_TRUE((std::isnan(x) && std::isnan(y)) || x == y)
          << "root " << 2 * i << " action " << a;
    }
  }
}

TEST(DqlTest, BeatsRandomOnAToyWhereOnlyOnePoseIsInformative) {
  ObjectModel m = ToyModel({0.0, kPi / 2, kPi});
  std::vector<BeliefTrack> train;
  for (int o = 0; o < 2; ++o) {
    const float lo = 0.45f;  // uninformative poses lean slightly wrong
    std::vector<float> bad =
        o == 0 ? std::vector<float>{lo, 1 - lo} : std::vector<float>{1 - lo, lo};
    std::vector<float> good =
        o == 0 ? std::vector<float>{0.9f, 0.1f} : std::vector<float>{0.1f, 0.9f};
    train.push_back(Track(o, {{0.0, bad}, {kPi / 2, bad}, {kPi, good}}));
  }
  DqlOptions d;
  d.iterations = 1500;
  d.play_length = 2;
  d.batch = 32;
  d.hidden = 16;
  d.lr = 3e-3;
  LearnedPolicy lp;
  lp.kind = LearnedPolicy::Kind::kQNetwork;
  lp.qnet = std::make_shared<QNetworkWeights>(TrainDql(m, train, d));
  m.learned_policies["dql"] = lp;
  auto model = std::make_shared<const ObjectModel>(m);
  auto accuracy = [&](const std::string& policy, int seeds) {
    double ok = 0, n = 0;
    for (int s = 0; s < seeds; ++s) {
      for (const auto& t : train) {
        for (const auto& f : t.frames) {
          EpisodeOptions eo;
          eo.policy = policy;
          eo.max_steps = 2;
          eo.seed = static_cast<uint64_t>(s * 10 + n);
          auto ep = Episode::Create(model, eo);
          EXPECT_TRUE(ep.ok()) << ep.status();
          auto r = (*ep)->Observe(f.angle, f.belief);
          EXPECT_TRUE(r.ok() && r->next_action.has_value());
          r = (*ep)->Observe(t.frames[t.NearestFrame(r->next_action->target_angle)].angle,
                             t.Observe(r->next_action->target_angle).belief);
          ok += r->predicted_label == t.label;
          n += 1;
        }
      }
    }
    return ok / n;
  };
  EXPECT_DOUBLE_EQ(accuracy("dql", 1), 1.0);
  const double random = accuracy("random", 50);
  EXPECT_GT(random, 0.55);
  EXPECT_LT(random, 0.8);  // 2/3 expected
}

}  // namespace
}  // namespace rubi::aor::learn
