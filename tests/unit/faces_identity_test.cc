// TrainIdentityClassifier and its parts (models/faces/identity.h) on hand-made data.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "models/faces/identity.h"
#include "models/faces/pipeline.h"

namespace rubi::faces {
namespace {

TEST(CalibrateThreshold, QuantileWithInterpolation) {
  // Sorted {0, 1, 2, 3, 4}; the 0.9 quantile sits at position 3.6 -> 3.6.
  EXPECT_FLOAT_EQ(CalibrateThreshold({4, 0, 3, 1, 2}, 0.9, -1), 3.6f);
  EXPECT_FLOAT_EQ(CalibrateThreshold({4, 0, 3, 1, 2}, 1.0, -1), 4.0f);
  EXPECT_FLOAT_EQ(CalibrateThreshold({7}, 0.95, -1), 7.0f);
  EXPECT_FLOAT_EQ(CalibrateThreshold({}, 0.95, 0.6f), 0.6f);
}

std::vector<LabelledFeature> OneD() {
  // Person a at 0, 1, 2 (mean 1); b at 10, 13 (mean 11.5).
  return {{"a", {0}}, {"a", {1}}, {"a", {2}}, {"b", {10}}, {"b", {13}}};
}

TEST(DeepIdentity, LeaveOneOutDistances) {
  // a: 0 vs mean(1,2) = 1.5; 1 vs mean(0,2) = 0; 2 vs 0.5 -> 1.5. b: 10 vs 13 -> 3; 13 vs 10 -> 3.
  const HeldOutDistances d = HeldOutIdentityDistances(IdentityPipeline::kDeep, OneD());
  ASSERT_EQ(d.genuine.size(), 5u);
  std::vector<float> g = d.genuine;
  std::sort(g.begin(), g.end());
  EXPECT_EQ(g, (std::vector<float>{0, 1.5, 1.5, 3, 3}));
  // Impostor: each to the other class' full mean: 11.5, 10.5, 9.5 (to b); 9, 12 (to a = 1).
  std::vector<float> im = d.impostor;
  std::sort(im.begin(), im.end());
  EXPECT_EQ(im, (std::vector<float>{9, 9.5, 10.5, 11.5, 12}));
}

// The open-set rule g + a (i - g): g = 0.95 quantile of the genuine, i = 0.05 quantile of the
// impostor held-out distances; i <= g leaves g; no impostors leave g.
TEST(CalibrateOpenSetThreshold, MovesTowardTheImpostors) {
  HeldOutDistances d;
  d.genuine = {0, 1.5, 1.5, 3, 3};        // g = 3
  d.impostor = {12, 9, 11.5, 9.5, 10.5};  // i = 9 + 0.2 * 0.5 = 9.1
  OpenSetCalibration c;
  c.toward_impostors = 0.5;
  EXPECT_FLOAT_EQ(CalibrateOpenSetThreshold(d, -1, c), 3 + 0.5f * 6.1f);
  c.toward_impostors = 0;
  EXPECT_FLOAT_EQ(CalibrateOpenSetThreshold(d, -1, c), 3);
  c.toward_impostors = 0.5;
  d.impostor = {2, 2.5};  // below g: g alone
  EXPECT_FLOAT_EQ(CalibrateOpenSetThreshold(d, -1, c), 3);
  d.impostor.clear();
  EXPECT_FLOAT_EQ(CalibrateOpenSetThreshold(d, -1, c), 3);
  d.genuine.clear();
  EXPECT_FLOAT_EQ(CalibrateOpenSetThreshold(d, 0.6f, c), 0.6f);  // the fallback
}

TEST(DeepIdentity, DefaultCalibrationIsTheTunedOne) {
  auto clf = TrainIdentityClassifier(IdentityPipeline::kDeep, OneD());
  ASSERT_TRUE(clf.ok()) << clf.status();
  // g = 3, impostors {9, 9.5, 10.5, 11.5, 12} -> i = 9.1.
  EXPECT_NEAR((*clf)->threshold(), 3 + kDeepTowardImpostors * 6.1, 1e-5);
  EXPECT_GT(kDeepTowardImpostors, 0.0);
}

std::vector<LabelledFeature> Clusters(int per_class, double offset);

// Fused: descriptor (kDeepDims values) + classic part; both must agree for a confident match.
TEST(FusedIdentity, TrainsOnBothPartsAndRejectsAFaceFarFromEveryone) {
  std::vector<LabelledFeature> train;
  const std::vector<LabelledFeature> classic = Clusters(6, 0.0);
  for (const LabelledFeature& c : classic) {
    std::vector<float> f(kDeepDims, 0.0f);
    const int person = c.person_id.back() - '0';
    f[person] = 1.0f;
    f[10] = 0.05f * static_cast<float>(train.size() % 6);  // spread within a person
    f.insert(f.end(), c.feature.begin(), c.feature.end());
    train.push_back({c.person_id, f});
  }
  auto clf = TrainIdentityClassifier(IdentityPipeline::kFused, train);
  ASSERT_TRUE(clf.ok()) << clf.status();
  EXPECT_EQ((*clf)->pipeline(), IdentityPipeline::kFused);
  EXPECT_EQ((*clf)->num_people(), 3);
  const IdentityResult r = (*clf)->Classify(train[7].feature);
  EXPECT_TRUE(r.known);
  EXPECT_EQ(r.person_id, "p1");
  std::vector<float> far(train[0].feature.size(), 0.0f);
  far[20] = 5.0f;
  for (size_t k = kDeepDims; k < far.size(); ++k) far[k] = 1.0f;
  EXPECT_FALSE((*clf)->Classify(far).known);
  // A fused feature must be longer than the descriptor.
  EXPECT_FALSE(TrainIdentityClassifier(IdentityPipeline::kFused, OneD()).ok());
  EXPECT_NEAR(FuseDistances(Eigen::VectorXd::Constant(1, 2.0), Eigen::VectorXd::Constant(1, 0.5),
                            FusionScales{4.0f, 0.25f})[0],
              (0.5 + 2.0) / 2, 1e-12);
}

TEST(DeepIdentity, CalibratedOpenSetDecisions) {
  // The old rule (a = 0) gives round numbers to check the decisions against.
  IdentityTrainOptions old_rule;
  old_rule.calibration = OpenSetCalibration{};
  old_rule.calibration->toward_impostors = 0;
  auto clf = TrainIdentityClassifier(IdentityPipeline::kDeep, OneD(), old_rule);
  ASSERT_TRUE(clf.ok()) << clf.status();
  // 0.95 quantile of {0, 1.5, 1.5, 3, 3} = 3 (position 3.8 between two 3s).
  EXPECT_FLOAT_EQ((*clf)->threshold(), 3.0f);
  EXPECT_EQ((*clf)->num_people(), 2);
  EXPECT_EQ((*clf)->pipeline(), IdentityPipeline::kDeep);
  IdentityResult r = (*clf)->Classify({1});
  EXPECT_TRUE(r.known);
  EXPECT_EQ(r.person_id, "a");
  EXPECT_FLOAT_EQ(r.distance, 0);
  EXPECT_FLOAT_EQ(r.confidence, 1.0f);
  r = (*clf)->Classify({9});  // 2.5 from b
  EXPECT_TRUE(r.known);
  EXPECT_EQ(r.person_id, "b");
  EXPECT_NEAR(r.confidence, 1 - 2.5 / 6, 1e-6);
  r = (*clf)->Classify({5});  // 4 from a: beyond 3
  EXPECT_FALSE(r.known);
  EXPECT_EQ(r.person_id, "");
  EXPECT_FLOAT_EQ(r.distance, 4);
  EXPECT_NEAR(r.confidence, 0.5 + 0.5 * (4 - 3) / 3.0, 1e-6);
  // A feature of another length never matches.
  EXPECT_FALSE((*clf)->Classify({1, 2}).known);
}

TEST(DeepIdentity, OverrideAndOnePerson) {
  IdentityTrainOptions o;
  o.threshold_override = 0.25f;
  auto clf = TrainIdentityClassifier(IdentityPipeline::kDeep, OneD(), o);
  ASSERT_TRUE(clf.ok());
  EXPECT_FLOAT_EQ((*clf)->threshold(), 0.25f);
  EXPECT_FALSE((*clf)->Classify({2}).known);
  auto one = TrainIdentityClassifier(IdentityPipeline::kDeep, {{"solo", {0, 0}}, {"solo", {0, 2}}});
  ASSERT_TRUE(one.ok());
  EXPECT_FLOAT_EQ((*one)->threshold(), 2.0f);  // each LOO distance is 2
  EXPECT_EQ((*one)->Classify({0, 1}).person_id, "solo");
  EXPECT_FALSE((*one)->Classify({0, 5}).known);
  // One image per person: no held-out distance, the documented fallback.
  auto single = TrainIdentityClassifier(IdentityPipeline::kDeep, {{"x", {0}}, {"y", {1}}});
  ASSERT_TRUE(single.ok());
  EXPECT_FLOAT_EQ((*single)->threshold(), kDeepFallbackThreshold);
}

TEST(Identity, RejectsBadTrainingData) {
  auto empty = TrainIdentityClassifier(IdentityPipeline::kDeep, {});
  EXPECT_EQ(empty.status().code(), absl::StatusCode::kInvalidArgument);
  auto ragged = TrainIdentityClassifier(IdentityPipeline::kClassic, {{"a", {1, 2}}, {"b", {1}}});
  EXPECT_EQ(ragged.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(ragged.status().message().find("feature 1"), std::string::npos);
  auto nan = TrainIdentityClassifier(IdentityPipeline::kDeep, {{"a", {NAN}}});
  EXPECT_EQ(nan.status().code(), absl::StatusCode::kInvalidArgument);
  auto anon = TrainIdentityClassifier(IdentityPipeline::kDeep, {{"", {1}}});
  EXPECT_EQ(anon.status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(Pca, FindsTheLineOfCollinearData) {
  // Points on the line (t, 2t, 0): one component along (1, 2, 0)/sqrt(5).
  Eigen::MatrixXd x(4, 3);
  x << 0, 0, 0, 1, 2, 0, 2, 4, 0, 3, 6, 0;
  const Pca p = FitPca(x, 0.95, 3);
  ASSERT_EQ(p.basis.cols(), 1);
  EXPECT_NEAR(std::abs(p.basis(0, 0)), 1 / std::sqrt(5.0), 1e-9);
  EXPECT_NEAR(std::abs(p.basis(1, 0)), 2 / std::sqrt(5.0), 1e-9);
  // Projections have unit variance: t = 0..3 centred at 1.5, times sqrt(5) -> variance 1.
  double var = 0;
  for (int i = 0; i < 4; ++i) var += std::pow(p.Project(x.row(i).transpose())[0], 2) / 4;
  EXPECT_NEAR(var, 1.0, 1e-9);
}

// Three clusters in 8-D around distinct corners; deterministic jitter.
std::vector<LabelledFeature> Clusters(int per_class, double offset) {
  std::vector<LabelledFeature> out;
  for (int c = 0; c < 3; ++c) {
    for (int i = 0; i < per_class; ++i) {
      std::vector<float> f(8);
      for (int k = 0; k < 8; ++k) {
        f[k] =
            static_cast<float>((k == c ? 3.0 : 0.0) + 0.3 * std::sin(17.0 * i + 5.0 * k + offset));
      }
      out.push_back({"p" + std::to_string(c), f});
    }
  }
  return out;
}

TEST(Softmax, LearnsSeparableToyProblem) {
  Eigen::MatrixXd z(6, 2);
  z << -2, 0, -1.5, 0.5, 2, 0, 1.5, -0.5, 0, 2, 0.5, 1.5;
  const SoftmaxModel m = FitSoftmax(z, {0, 0, 1, 1, 2, 2}, 3, 1e-3);
  for (int i = 0; i < 6; ++i) {
    Eigen::Index best;
    const Eigen::VectorXd p = m.Posterior(z.row(i).transpose());
    p.maxCoeff(&best);
    EXPECT_EQ(best, i / 2) << "sample " << i;
    EXPECT_GT(p[best], 0.8) << "sample " << i;
    EXPECT_NEAR(p.sum(), 1.0, 1e-12);
  }
}

TEST(ClassicIdentity, PcaLrClassifiesHeldOutPoints) {
  auto clf = TrainIdentityClassifier(IdentityPipeline::kClassic, Clusters(6, 0.0));
  ASSERT_TRUE(clf.ok()) << clf.status();
  EXPECT_EQ((*clf)->num_people(), 3);
  EXPECT_GT((*clf)->threshold(), 0.0f);
  EXPECT_LT((*clf)->threshold(), 1.0f);
  // Closed set (threshold 1 accepts every posterior): every held-out point gets its cluster.
  IdentityTrainOptions closed;
  closed.threshold_override = 1.0f;
  auto all = TrainIdentityClassifier(IdentityPipeline::kClassic, Clusters(6, 0.0), closed);
  ASSERT_TRUE(all.ok());
  int known = 0;
  for (const LabelledFeature& f : Clusters(3, 1.234)) {
    const IdentityResult r = (*all)->Classify(f.feature);
    EXPECT_TRUE(r.known);
    EXPECT_EQ(r.person_id, f.person_id);
    EXPECT_NEAR(r.confidence, 1.0f - r.distance, 1e-6);  // the top posterior
    const IdentityResult c = (*clf)->Classify(f.feature);
    EXPECT_FLOAT_EQ(c.distance, r.distance);  // same model, only the threshold differs
    known += c.known;
  }
  // The calibrated threshold keeps ~95% of held-out genuine points; these are such points.
  EXPECT_GE(known, 7);
  // A point between all clusters is rejected at the calibrated threshold.
  EXPECT_FALSE((*clf)->Classify(std::vector<float>(8, 1.0f)).known);
}

TEST(ClassicIdentity, OnePersonUsesDistanceInPcaSpace) {
  std::vector<LabelledFeature> solo;
  for (const auto& f : Clusters(6, 0.0)) {
    if (f.person_id == "p0") solo.push_back(f);
  }
  auto clf = TrainIdentityClassifier(IdentityPipeline::kClassic, solo);
  ASSERT_TRUE(clf.ok()) << clf.status();
  EXPECT_EQ((*clf)->num_people(), 1);
  EXPECT_TRUE((*clf)->Classify(solo[0].feature).known);
  // Far from everything enrolled.
  std::vector<float> far(8, 0.0f);
  far[0] = -30;
  EXPECT_FALSE((*clf)->Classify(far).known);
}

}  // namespace
}  // namespace rubi::faces
