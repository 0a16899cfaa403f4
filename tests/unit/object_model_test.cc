#include "models/aor/object_model.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <fstream>
#include <numbers>

#include "models/common/npy.h"
#include "tests/unit/test_models.h"

namespace rubi::aor {
namespace {

namespace fs = std::filesystem;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using testing::MakeTestModel;
using testing::TestModelSpec;
constexpr double kPi = std::numbers::pi;

std::string Msg(const absl::Status& s) { return std::string(s.message()); }

// `text` with the first `from` replaced by `to`.
std::string Replace(std::string text, const std::string& from, const std::string& to) {
  const size_t pos = text.find(from);
  EXPECT_NE(pos, std::string::npos) << from;
  if (pos != std::string::npos) text.replace(pos, from.size(), to);
  return text;
}

TEST(AngleRange, ClampAndContains) {
  AngleRange r{0.0, 1.0};
  EXPECT_EQ(r.Clamp(-0.5), 0.0);
  EXPECT_EQ(r.Clamp(1.5), 1.0);
  EXPECT_EQ(r.Clamp(0.25), 0.25);
  EXPECT_TRUE(r.Contains(1.005, 0.01));
  EXPECT_FALSE(r.Contains(1.02, 0.01));
  EXPECT_FALSE(r.Contains(std::nan(""), 0.01));
  EXPECT_STREQ(ArmName(Arm::kLeft), "left");
  EXPECT_STREQ(ArmName(Arm::kRight), "right");
}

TEST(ActionSet, TargetAngleClampsAndNearestAction) {
  const ObjectModel m = MakeTestModel();  // 0:-pi/4 1:-pi/8 2:+pi/8 3:+pi/4
  const AngleRange& r = m.arm_range[1];
  EXPECT_DOUBLE_EQ(m.actions.TargetAngle(3, 1.0, r), 1.0 + kPi / 4);
  EXPECT_DOUBLE_EQ(m.actions.TargetAngle(0, 0.1, r), 0.0);
  EXPECT_DOUBLE_EQ(m.actions.TargetAngle(3, kPi - 0.1, r), kPi);
  EXPECT_EQ(m.actions.NearestAction(1.0, 1.0 + kPi / 8, r), 2u);
  EXPECT_EQ(m.actions.NearestAction(1.0, 1.0 - 0.7, r), 0u);  // nearer -pi/4 = -0.785
  // From 0.1 both negative offsets clamp to 0: the tie goes to the smaller one.
  EXPECT_EQ(m.actions.NearestAction(0.1, 0.0, r), 1u);

  TestModelSpec spec;
  spec.kind = ActionKind::kAbsolute;
  spec.actions = {0.0, kPi / 2, kPi};
  const ObjectModel a = MakeTestModel(spec);
  EXPECT_DOUBLE_EQ(a.actions.TargetAngle(1, 3.0, r), kPi / 2);
  EXPECT_EQ(a.actions.NearestAction(0.0, 1.4, r), 1u);
  EXPECT_EQ(a.actions.NearestAction(0.0, 3.0, r), 2u);
}

TEST(ObservationModel, BinOfSplitsRangeEqually) {
  ObservationModel ob;
  ob.num_bins = 4;
  const AngleRange r{0.0, kPi};
  EXPECT_EQ(ob.BinOf(0.0, r), 0);
  EXPECT_EQ(ob.BinOf(kPi / 4 - 1e-9, r), 0);
  EXPECT_EQ(ob.BinOf(kPi / 4 + 1e-9, r), 1);
  EXPECT_EQ(ob.BinOf(kPi, r), 3);
  EXPECT_EQ(ob.BinOf(-1.0, r), 0);
  EXPECT_EQ(ob.BinOf(10.0, r), 3);
}

TEST(ObjectModel, PolicyNames) {
  EXPECT_THAT(MakeTestModel().PolicyNames(), ElementsAre("random", "sequential"));
  TestModelSpec spec;
  spec.obs_bins = 2;
  spec.obs_arms = {Arm::kLeft};
  EXPECT_THAT(MakeTestModel(spec).PolicyNames(), ElementsAre("random", "sequential", "infogain"));
}

// A model with every optional part, for validation and round trips.
ObjectModel FullModel() {
  TestModelSpec spec;
  spec.obs_bins = 3;
  spec.obs_arms = {Arm::kRight};
  spec.dirichlet = true;
  spec.name = "full";
  ObjectModel m = MakeTestModel(spec);  // C = 3, A = 4
  auto q = std::make_shared<QNetworkWeights>();
  q->input = PolicyInput::kDirichletState;
  DenseLayer l1;
  l1.weight = Eigen::MatrixXf::Random(5, 3 * 5 + 3);
  l1.bias = Eigen::VectorXf::Random(5);
  l1.activation = Activation::kRelu;
  DenseLayer l2;
  l2.weight = Eigen::MatrixXf::Random(4, 5);
  l2.bias = Eigen::VectorXf::Random(4);
  q->layers = {l1, l2};
  m.learned_policies["dql"] = {LearnedPolicy::Kind::kQNetwork, "a Q-network", q, nullptr};
  auto l = std::make_shared<LstmWeights>();
  l->hidden = 2;
  for (int i = 0; i < 2; ++i) {
    LstmWeights::Layer layer;
    layer.w_ih = Eigen::MatrixXf::Random(8, i == 0 ? 3 : 2);
    layer.w_hh = Eigen::MatrixXf::Random(8, 2);
    layer.bias = Eigen::VectorXf::Random(8);
    l->layers.push_back(layer);
  }
  l->readout.weight = Eigen::MatrixXf::Random(4, 2);
  l->readout.bias = Eigen::VectorXf::Random(4);
  l->readout.activation = Activation::kSoftmax;
  m.learned_policies["lstm"] = {LearnedPolicy::Kind::kLstm, "an LSTM", nullptr, l};
  m.default_policy = "lstm";
  return m;
}

TEST(Validate, AcceptsGoodModels) {
  EXPECT_TRUE(MakeTestModel().Validate().ok()) << MakeTestModel().Validate();
  EXPECT_TRUE(FullModel().Validate().ok()) << FullModel().Validate();
  EXPECT_THAT(FullModel().PolicyNames(),
              ElementsAre("random", "sequential", "infogain", "dql", "lstm"));
}

TEST(Validate, RejectsEachKindOfFault) {
  auto expect_bad = [](const ObjectModel& m, const std::string& want) {
    absl::Status s = m.Validate();
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << want;
    EXPECT_THAT(Msg(s), HasSubstr(want));
  };
  ObjectModel m = FullModel();
  m.labels[2] = "obj0";
  expect_bad(m, "labels[2] 'obj0' appears more than once");
  m = FullModel();
  m.labels[1] = "";
  expect_bad(m, "labels[1] is empty");
  m = FullModel();
  m.arm_range[0] = {1.0, 1.0};
  expect_bad(m, "arms.left range [1, 1]");
  m = FullModel();
  m.observation[1]->probs[0] += 0.1f;
  expect_bad(m, "arms.right.observation_model[0][0] sums to 1.1");
  m = FullModel();
  m.observation[1]->probs.pop_back();
  expect_bad(m, "arms.right.observation_model: shape");
  m = FullModel();
  m.dirichlet->alpha[5] = 0.0;
  expect_bad(m, "dirichlet.alpha entry 5 = 0 must be finite and > 0");
  m = FullModel();
  m.dirichlet->alpha[7] = std::nan("");
  expect_bad(m, "dirichlet.alpha entry 7");
  m = FullModel();
  m.actions.values.push_back(0.3);  // now 5 actions: alpha and policies no longer fit
  expect_bad(m, "expected [actions + 1 = 6, 3, 3]");
  m = FullModel();
  m.dirichlet.reset();
  expect_bad(m, "policies.dql: input dirichlet_state needs the model's dirichlet parameters");
  m = FullModel();
  m.default_policy = "nope";
  expect_bad(m, "default_policy 'nope' is not one of: random, sequential, infogain, dql, lstm");
  m = FullModel();
  {
    auto q = std::make_shared<QNetworkWeights>(*m.learned_policies["dql"].qnet);
    q->input = PolicyInput::kPosterior;  // expects 3 inputs now, layer has 18
    m.learned_policies["dql"].qnet = q;
  }
  expect_bad(m, "policies.dql.layers[0]: weight has 18 inputs, expected 3");
  m = FullModel();
  {
    auto q = std::make_shared<QNetworkWeights>(*m.learned_policies["dql"].qnet);
    q->layers.pop_back();
    m.learned_policies["dql"].qnet = q;
  }
  expect_bad(m, "Q-network outputs 5 values; the model has 4 actions");
  m = FullModel();
  {
    auto l = std::make_shared<LstmWeights>(*m.learned_policies["lstm"].lstm);
    l->layers[1].w_hh = Eigen::MatrixXf::Zero(8, 3);
    m.learned_policies["lstm"].lstm = l;
  }
  expect_bad(m, "policies.lstm.layers[1].w_hh is [8, 3], expected [8, 2]");
  m = FullModel();
  m.learned_policies["random"] = m.learned_policies["dql"];
  expect_bad(m, "learned policy name 'random'");
}

class ModelDirTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() /
            ("rubi_model_test_" + std::to_string(getpid()) + "_" +
             ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(root_);
    fs::create_directories(root_);
  }
  void TearDown() override { fs::remove_all(root_); }
  void WriteManifest(const fs::path& dir, const std::string& text) {
    fs::create_directories(dir);
    std::ofstream(dir / "manifest.json") << text;
  }
  fs::path root_;
};

TEST_F(ModelDirTest, SaveLoadRoundTrip) {
  const ObjectModel m = FullModel();
  const fs::path dir = root_ / "germs";
  ASSERT_TRUE(SaveObjectModel(m, dir, "# Full test model\n").ok());
  EXPECT_TRUE(fs::exists(dir / "MODEL_CARD.md"));
  std::ifstream card(dir / "MODEL_CARD.md");
  std::string first;
  std::getline(card, first);
  EXPECT_EQ(first, "# Full test model");
  auto loaded = LoadObjectModel(dir);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  const ObjectModel& l = **loaded;
  EXPECT_EQ(l.name, "full");
  EXPECT_EQ(l.description, m.description);
  EXPECT_EQ(l.provenance, m.provenance);
  EXPECT_EQ(l.labels, m.labels);
  EXPECT_EQ(l.actions.kind, ActionKind::kRelative);
  EXPECT_EQ(l.actions.values, m.actions.values);
  EXPECT_EQ(l.angle_tolerance, m.angle_tolerance);
  EXPECT_EQ(l.arm_range[1].max_angle, kPi);
  EXPECT_FALSE(l.observation[0].has_value());
  ASSERT_TRUE(l.observation[1].has_value());
  EXPECT_EQ(l.observation[1]->probs, m.observation[1]->probs);
  ASSERT_TRUE(l.dirichlet.has_value());
  EXPECT_EQ(l.dirichlet->alpha, m.dirichlet->alpha);  // float64 on disk: exact
  EXPECT_EQ(l.dirichlet->log_norm.size(), m.dirichlet->log_norm.size());
  EXPECT_NEAR(l.dirichlet->log_norm[3], m.dirichlet->log_norm[3], 1e-12);
  EXPECT_EQ(l.default_policy, "lstm");
  const auto& q = *l.learned_policies.at("dql").qnet;
  EXPECT_EQ(q.input, PolicyInput::kDirichletState);
  EXPECT_EQ(l.learned_policies.at("dql").description, "a Q-network");
  ASSERT_EQ(q.layers.size(), 2u);
  EXPECT_TRUE(q.layers[0].weight.isApprox(m.learned_policies.at("dql").qnet->layers[0].weight));
  EXPECT_EQ(q.layers[0].weight(2, 7), m.learned_policies.at("dql").qnet->layers[0].weight(2, 7));
  EXPECT_EQ(q.layers[0].activation, Activation::kRelu);
  EXPECT_EQ(q.layers[1].activation, Activation::kLinear);
  const auto& lstm = *l.learned_policies.at("lstm").lstm;
  EXPECT_EQ(lstm.hidden, 2);
  ASSERT_EQ(lstm.layers.size(), 2u);
  EXPECT_EQ(lstm.layers[1].w_ih(5, 1), m.learned_policies.at("lstm").lstm->layers[1].w_ih(5, 1));
  EXPECT_EQ(lstm.readout.activation, Activation::kSoftmax);
}

TEST_F(ModelDirTest, SaveReplacesExistingDirectoryAndLeavesNoTemporaries) {
  const fs::path dir = root_ / "m";
  ASSERT_TRUE(SaveObjectModel(FullModel(), dir, "v1").ok());
  std::ofstream(dir / "stale.txt") << "old";
  ObjectModel small = MakeTestModel();
  small.name = "second";
  ASSERT_TRUE(SaveObjectModel(small, dir, "v2").ok());
  EXPECT_FALSE(fs::exists(dir / "stale.txt"));
  EXPECT_FALSE(fs::exists(dir / "dirichlet_alpha.npy"));
  auto loaded = LoadObjectModel(dir);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_EQ((*loaded)->name, "second");
  int entries = 0;
  for (const auto& e : fs::directory_iterator(root_)) {
    (void)e;
    ++entries;
  }
  EXPECT_EQ(entries, 1);
}

TEST_F(ModelDirTest, SaveRejectsInvalidModelAndWritesNothing) {
  ObjectModel m = MakeTestModel();
  m.labels.clear();
  EXPECT_EQ(SaveObjectModel(m, root_ / "bad", "").code(), absl::StatusCode::kInvalidArgument);
  EXPECT_FALSE(fs::exists(root_ / "bad"));
}

constexpr char kMinimal[] = R"({
  "format": "rubi.object_model", "format_version": 1,
  "labels": ["a", "b"],
  "actions": {"kind": "absolute", "values": [0.0, 1.5, 3.0]},
  "arms": {"left": {"min_angle": 0, "max_angle": 3.0},
           "right": {"min_angle": 0.5, "max_angle": 3.0}}
})";

TEST_F(ModelDirTest, MinimalManifestDefaults) {
  WriteManifest(root_ / "tiny", kMinimal);
  auto m = LoadObjectModel(root_ / "tiny");
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ((*m)->name, "tiny");  // from the directory
  EXPECT_EQ((*m)->default_policy, "random");
  EXPECT_EQ((*m)->actions.kind, ActionKind::kAbsolute);
  EXPECT_EQ((*m)->arm_range[1].min_angle, 0.5);
  EXPECT_DOUBLE_EQ((*m)->angle_tolerance, 0.01);
  EXPECT_FALSE((*m)->dirichlet.has_value());
}

TEST_F(ModelDirTest, LoadErrorsNameTheProblem) {
  EXPECT_EQ(LoadObjectModel(root_ / "absent").status().code(), absl::StatusCode::kNotFound);
  auto load = [&](const std::string& text) {
    fs::remove_all(root_ / "x");
    WriteManifest(root_ / "x", text);
    return LoadObjectModel(root_ / "x").status();
  };
  absl::Status s = load("{ not json");
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(Msg(s), HasSubstr("not valid JSON"));

  s = load(Replace(kMinimal, "\"labels\"", "\"lebals\""));
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(Msg(s), HasSubstr("key 'labels' is missing"));

  s = load(Replace(kMinimal, "\"max_angle\": 3.0", "\"max_angle\": \"3\""));
  EXPECT_THAT(Msg(s), HasSubstr("key 'arms.left.max_angle' must be number, is string"));

  s = load(Replace(kMinimal, "\"format_version\": 1", "\"format_version\": 2"));
  EXPECT_THAT(Msg(s), HasSubstr("format_version"));

  const std::string with_obs = Replace(kMinimal, "\"max_angle\": 3.0}",
                                       "\"max_angle\": 3.0, \"observation_model\": \"obs.npy\"}");
  s = load(with_obs);
  EXPECT_EQ(s.code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(Msg(s), HasSubstr("arms.left.observation_model"));
  // Wrong shape in the array file: 2 bins of 3x3 for a 2-label model.
  ASSERT_TRUE(
      WriteNpy(root_ / "x" / "obs.npy", NpyArray{{2, 3, 3}, std::vector<double>(18, 1.0 / 3)})
          .ok());
  s = LoadObjectModel(root_ / "x").status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(Msg(s), HasSubstr("has shape [2, 3, 3], expected [bins, 2, 2]"));

  s = load(Replace(with_obs, "obs.npy", "../obs.npy"));
  EXPECT_THAT(Msg(s), HasSubstr("must be a file name inside the model directory"));

  std::string bad_policy = kMinimal;
  bad_policy.replace(bad_policy.rfind('}'), 1, R"(, "policies": {"p": {"kind": "tree"}}})");
  s = load(bad_policy);
  EXPECT_THAT(Msg(s), HasSubstr("policies.p.kind' = 'tree' must be qnetwork or lstm"));
}

}  // namespace
}  // namespace rubi::aor
