#include "models/aor/policy.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <set>

#include "models/aor/nn.h"
#include "tests/unit/test_models.h"

namespace rubi::aor {
namespace {

using ::testing::HasSubstr;
using testing::MakeTestModel;
using testing::TestModelSpec;
constexpr double kPi = std::numbers::pi;

struct Ctx {
  explicit Ctx(const ObjectModel& m) : model(m), belief(MakeNaiveBayesBelief(m.num_labels())) {
    allowed.assign(m.actions.size(), true);
  }
  PolicyContext Get(double angle) {
    PolicyContext c;
    c.model = &model;
    c.arm = Arm::kRight;
    c.current_angle = angle;
    c.posterior = belief->Posterior();
    c.belief = belief.get();
    c.allowed = std::span<const bool>(allowed.get(), model.actions.size());
    return c;
  }
  void Allow(std::vector<bool> a) {
    for (size_t i = 0; i < a.size(); ++i) allowed[i] = a[i];
  }
  const ObjectModel& model;
  std::unique_ptr<BeliefState> belief;
  struct Bools {
    void assign(size_t n, bool v) {
      data.reset(new bool[n]);
      std::fill(data.get(), data.get() + n, v);
    }
    bool* get() { return data.get(); }
    bool& operator[](size_t i) { return data[i]; }
    std::unique_ptr<bool[]> data;
  } allowed;
};

TEST(SplitMix64, KnownSequenceAndBounds) {
  SplitMix64 r(0);
  EXPECT_EQ(r.Next(), 0xe220a8397b1dcdafULL);  // the reference generator's first output
  SplitMix64 a(7), b(7);
  for (int i = 0; i < 100; ++i) {
    const uint64_t x = a.Below(10);
    EXPECT_LT(x, 10u);
    EXPECT_EQ(x, b.Below(10));
  }
  EXPECT_EQ(a.Below(1), 0u);
}

TEST(Entropy, Nats) {
  EXPECT_NEAR(Entropy(std::vector<double>{0.5, 0.5}), std::log(2.0), 1e-12);
  EXPECT_EQ(Entropy(std::vector<double>{1.0, 0.0}), 0.0);
}

TEST(RandomPolicy, OnlyAllowedAndDeterministicUnderSeed) {
  const ObjectModel m = MakeTestModel();
  Ctx ctx(m);
  ctx.Allow({true, false, true, false});
  auto p1 = MakePolicy(m, Arm::kRight, "random", 42);
  auto p2 = MakePolicy(m, Arm::kRight, "random", 42);
  auto p3 = MakePolicy(m, Arm::kRight, "random", 43);
  ASSERT_TRUE(p1.ok() && p2.ok() && p3.ok());
  EXPECT_TRUE((*p1)->ActsOnPrior());
  std::set<int> seen;
  bool differs = false;
  for (int i = 0; i < 200; ++i) {
    const int a = (*p1)->SelectAction(ctx.Get(1.0));
    EXPECT_TRUE(a == 0 || a == 2) << a;
    EXPECT_EQ(a, (*p2)->SelectAction(ctx.Get(1.0)));
    differs |= a != (*p3)->SelectAction(ctx.Get(1.0));
    seen.insert(a);
  }
  EXPECT_EQ(seen.size(), 2u);
  EXPECT_TRUE(differs);
}

TEST(SequentialPolicy, RelativeSweepReversesAtRangeEnd) {
  // Actions: 0:-pi/4 1:-pi/8 2:+pi/8 3:+pi/4 over [0, pi].
  const ObjectModel m = MakeTestModel();
  Ctx ctx(m);
  auto p = MakePolicy(m, Arm::kRight, "sequential", 0);
  ASSERT_TRUE(p.ok());
  EXPECT_EQ((*p)->SelectAction(ctx.Get(0.0)), 2);  // smallest positive
  EXPECT_EQ((*p)->SelectAction(ctx.Get(kPi / 8)), 2);
  // +pi/8 not allowed (visited): keep turning the same way with +pi/4.
  ctx.Allow({true, true, false, true});
  EXPECT_EQ((*p)->SelectAction(ctx.Get(kPi / 2)), 3);
  // At the end positive offsets would not move: reverse to the smallest negative.
  ctx.Allow({true, true, true, true});
  EXPECT_EQ((*p)->SelectAction(ctx.Get(kPi)), 1);
  // And it stays reversed mid-range.
  EXPECT_EQ((*p)->SelectAction(ctx.Get(kPi / 2)), 1);
  // Negative side blocked: reverse again.
  ctx.Allow({false, false, true, true});
  EXPECT_EQ((*p)->SelectAction(ctx.Get(kPi / 2)), 2);
}

TEST(SequentialPolicy, OffsetWithinTheAngleToleranceIsNoMove) {
  // With tolerance 0.5 rad, +pi/8 reaches the same pose: the sweep takes +pi/4
  // (with revisits allowed, +pi/8 would keep the wrist in place for ever).
  ObjectModel m = MakeTestModel();
  m.angle_tolerance = 0.5;
  Ctx ctx(m);
  auto p = MakePolicy(m, Arm::kRight, "sequential", 0);
  ASSERT_TRUE(p.ok());
  EXPECT_EQ((*p)->SelectAction(ctx.Get(kPi / 2)), 3);
  // Near the end +pi/4 is clamped to within the tolerance: reverse to -pi/4.
  EXPECT_EQ((*p)->SelectAction(ctx.Get(kPi - 0.3)), 0);
}

TEST(SequentialPolicy, AbsoluteVisitsPositionsInOrder) {
  TestModelSpec spec;
  spec.kind = ActionKind::kAbsolute;
  spec.actions = {0.0, kPi / 2, kPi};
  const ObjectModel m = MakeTestModel(spec);
  Ctx ctx(m);
  auto p = MakePolicy(m, Arm::kRight, "sequential", 0);
  ASSERT_TRUE(p.ok());
  EXPECT_EQ((*p)->SelectAction(ctx.Get(0.0)), 1);  // position 0 is where we are
  EXPECT_EQ((*p)->SelectAction(ctx.Get(kPi / 2)), 2);
  EXPECT_EQ((*p)->SelectAction(ctx.Get(kPi)), 0);  // wraps around
  ctx.Allow({false, true, false});
  EXPECT_EQ((*p)->SelectAction(ctx.Get(0.0)), 1);
}

// 2 labels, absolute positions {0, pi}, 2 bins: bin 0 (where position 0
// lands) is uninformative, bin 1 (position pi) is informative.
ObjectModel InfoGainModel() {
  TestModelSpec spec;
  spec.num_labels = 2;
  spec.kind = ActionKind::kAbsolute;
  spec.actions = {0.0, kPi};
  ObjectModel m = MakeTestModel(spec);
  ObservationModel ob;
  ob.num_bins = 2;
  ob.num_labels = 2;
  ob.probs = {0.5f, 0.5f, 0.5f, 0.5f,   // bin 0: [true][pred]
              0.9f, 0.1f, 0.2f, 0.8f};  // bin 1
  m.observation[static_cast<int>(Arm::kRight)] = ob;
  return m;
}

TEST(InfoGain, HandComputedGainsAndChoice) {
  const ObjectModel m = InfoGainModel();
  ASSERT_TRUE(m.Validate().ok()) << m.Validate();
  const std::vector<double> b = {0.5, 0.5};
  const std::vector<double> ig = InformationGains(m, Arm::kRight, 0.0, b);
  ASSERT_EQ(ig.size(), 2u);
  EXPECT_NEAR(ig[0], 0.0, 1e-7);
  // P(p=0) = 0.5*0.9 + 0.5*0.2 = 0.55, P(p=1) = 0.45;
  // b'_0 = [0.45, 0.10] / 0.55, b'_1 = [0.05, 0.40] / 0.45.
  auto h2 = [](double x, double y) { return -x * std::log(x) - y * std::log(y); };
  const double want =
      std::log(2.0) - 0.55 * h2(0.45 / 0.55, 0.10 / 0.55) - 0.45 * h2(0.05 / 0.45, 0.40 / 0.45);
  EXPECT_NEAR(ig[1], want, 1e-6);
  EXPECT_NEAR(want, 0.2754, 1e-3);  // sanity of the hand formula itself

  Ctx ctx(m);
  auto p = MakePolicy(m, Arm::kRight, "infogain", 0);
  ASSERT_TRUE(p.ok()) << p.status();
  EXPECT_EQ((*p)->SelectAction(ctx.Get(0.0)), 1);
  ctx.Allow({true, false});
  EXPECT_EQ((*p)->SelectAction(ctx.Get(0.0)), 0);
  // Left arm has no observation model: no gains.
  EXPECT_TRUE(InformationGains(m, Arm::kLeft, 0.0, b).empty());
}

TEST(MakePolicy, Errors) {
  const ObjectModel plain = MakeTestModel();
  auto unknown = MakePolicy(plain, Arm::kRight, "bogus", 0);
  EXPECT_EQ(unknown.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(unknown.status().message()), HasSubstr("random, sequential"));
  // infogain is not offered at all without any observation model.
  EXPECT_EQ(MakePolicy(plain, Arm::kRight, "infogain", 0).status().code(),
            absl::StatusCode::kInvalidArgument);
  const ObjectModel right_only = InfoGainModel();
  auto left = MakePolicy(right_only, Arm::kLeft, "infogain", 0);
  EXPECT_EQ(left.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(left.status().message()), HasSubstr("left"));
}

DenseLayer Dense(int out, int in, std::vector<float> w, std::vector<float> b, Activation act) {
  DenseLayer l;
  l.weight.resize(out, in);
  for (int r = 0; r < out; ++r) {
    for (int c = 0; c < in; ++c) l.weight(r, c) = w[r * in + c];
  }
  l.bias = Eigen::Map<Eigen::VectorXf>(b.data(), out);
  l.activation = act;
  return l;
}

TEST(QNetworkPolicy, HandWeights) {
  TestModelSpec spec;
  spec.num_labels = 2;
  spec.actions = {-kPi / 8, kPi / 8};
  ObjectModel m = MakeTestModel(spec);
  auto net = std::make_shared<QNetworkWeights>();
  net->layers.push_back(Dense(2, 2, {1, -1, 0.5, 0.5}, {0, 0.1f}, Activation::kRelu));
  net->layers.push_back(Dense(2, 2, {2, 0, 0, 1}, {0, 0}, Activation::kLinear));
  m.learned_policies["dql"] = LearnedPolicy{LearnedPolicy::Kind::kQNetwork, "", net, nullptr};
  ASSERT_TRUE(m.Validate().ok()) << m.Validate();
  EXPECT_EQ(m.PolicyNames().back(), "dql");
  auto p = MakePolicy(m, Arm::kRight, "dql", 0);
  ASSERT_TRUE(p.ok());
  EXPECT_FALSE((*p)->ActsOnPrior());

  // [0.8, 0.2]: hidden relu([0.6, 0.6]) = [0.6, 0.6]; Q = [1.2, 0.6].
  Eigen::VectorXf q = QNetworkForward(*net, std::vector<float>{0.8f, 0.2f});
  EXPECT_NEAR(q(0), 1.2f, 1e-6);
  EXPECT_NEAR(q(1), 0.6f, 1e-6);
  Ctx ctx(m);
  ctx.belief->Update(std::vector<float>{0.8f, 0.2f}, 0);
  EXPECT_EQ((*p)->SelectAction(ctx.Get(1.0)), 0);
  ctx.Allow({false, true});
  EXPECT_EQ((*p)->SelectAction(ctx.Get(1.0)), 1);
  // [0.2, 0.8]: hidden relu([-0.6, 0.6]) = [0, 0.6]; Q = [0, 0.6] -> action 1.
  Ctx ctx2(m);
  ctx2.belief->Update(std::vector<float>{0.2f, 0.8f}, 0);
  EXPECT_EQ((*p)->SelectAction(ctx2.Get(1.0)), 1);
}

TEST(LstmPolicy, HandWeightsAndMemoryAcrossSteps) {
  TestModelSpec spec;
  spec.num_labels = 2;
  spec.actions = {-kPi / 8, kPi / 8};
  ObjectModel m = MakeTestModel(spec);
  auto net = std::make_shared<LstmWeights>();
  net->hidden = 1;
  LstmWeights::Layer layer;
  layer.w_ih.resize(4, 2);
  layer.w_ih << 1, 0,  // input gate
      0, 0,            // forget
      1, 0,            // cell
      0, 0;            // output
  layer.w_hh = Eigen::MatrixXf::Constant(4, 1, 0.5f);
  layer.bias = Eigen::VectorXf::Zero(4);
  net->layers.push_back(layer);
  net->readout = Dense(2, 1, {1, -1}, {-0.6f, 0}, Activation::kSoftmax);
  m.learned_policies["lstm"] = LearnedPolicy{LearnedPolicy::Kind::kLstm, "", nullptr, net};
  ASSERT_TRUE(m.Validate().ok()) << m.Validate();

  auto sig = [](double v) { return 1 / (1 + std::exp(-v)); };
  // Input x = [1, 0] (posterior after a certain view, floored).
  // Step 1 from h = c = 0: gates [1, 0, 1, 0].
  const double c1 = sig(0) * 0 + sig(1) * std::tanh(1.0);
  const double h1 = sig(0) * std::tanh(c1);
  // Step 2: gates [1 + h1/2, h1/2, 1 + h1/2, h1/2].
  const double c2 = sig(h1 / 2) * c1 + sig(1 + h1 / 2) * std::tanh(1 + h1 / 2);
  const double h2 = sig(h1 / 2) * std::tanh(c2);
  auto softmax0 = [](double h) {
    const double a = h - 0.6, b = -h;
    return std::exp(a) / (std::exp(a) + std::exp(b));
  };
  LstmState s = LstmInitialState(*net);
  const std::vector<float> x = {1.0f, 0.0f};
  Eigen::VectorXf y1 = LstmStep(*net, x, &s);
  EXPECT_NEAR(s.h[0](0), h1, 1e-6);
  EXPECT_NEAR(s.c[0](0), c1, 1e-6);
  EXPECT_NEAR(y1(0), softmax0(h1), 1e-6);
  EXPECT_NEAR(y1(0) + y1(1), 1.0, 1e-6);
  Eigen::VectorXf y2 = LstmStep(*net, x, &s);
  EXPECT_NEAR(s.h[0](0), h2, 1e-6);
  EXPECT_NEAR(y2(0), softmax0(h2), 1e-6);
  ASSERT_LT(softmax0(h1), 0.5);  // step 1 prefers action 1 ...
  ASSERT_GT(softmax0(h2), 0.5);  // ... step 2, with memory, action 0

  auto p = MakePolicy(m, Arm::kRight, "lstm", 0);
  ASSERT_TRUE(p.ok());
  Ctx ctx(m);
  ctx.belief = MakeNaiveBayesBelief(2, 0.0);
  ctx.belief->Update(x, 0);
  EXPECT_EQ((*p)->SelectAction(ctx.Get(1.0)), 1);
  EXPECT_EQ((*p)->SelectAction(ctx.Get(1.0)), 0);
  EXPECT_GT((*p)->MemoryBytes(), 2 * sizeof(float));
}

}  // namespace
}  // namespace rubi::aor
