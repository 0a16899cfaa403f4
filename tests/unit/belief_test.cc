#include "models/aor/belief.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "models/common/special_functions.h"
#include "tests/unit/test_models.h"

namespace rubi::aor {
namespace {

using ::testing::HasSubstr;

std::string Msg(const absl::Status& s) { return std::string(s.message()); }

TEST(ValidateViewBelief, RejectsBadInputWithActionableMessages) {
  std::vector<float> out;
  const float nan = std::nanf("");
  const float inf = INFINITY;
  auto check = [&](std::vector<float> raw, int n, const std::string& want) {
    absl::Status s = ValidateViewBelief(raw, n, &out);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << want;
    EXPECT_THAT(Msg(s), HasSubstr(want));
  };
  check({0.2f, 0.3f, 0.5f}, 5, "belief has 3 entries but model has 5 labels");
  check({0.2f, 0.3f, nan}, 3, "belief[2] is NaN");
  check({0.2f, -0.5f, 0.3f}, 3, "belief[1] = -0.5 is negative; probabilities must be >= 0");
  check({0.0f, 0.0f, 0.0f}, 3, "belief sums to 0; at least one entry must be positive");
  check({inf, 0.0f, 0.0f}, 3, "belief[0] is +Inf");
  check({0.1f, -inf, 0.0f}, 3, "belief[1] is -Inf");
}

TEST(ValidateViewBelief, NormalisesAnyPositiveScale) {
  std::vector<float> out;
  ASSERT_TRUE(ValidateViewBelief(std::vector<float>{2, 1, 1}, 3, &out).ok());
  EXPECT_THAT(out, ::testing::ElementsAre(0.5f, 0.25f, 0.25f));
}

TEST(NaiveBayes, HandComputedThreeLabelUpdate) {
  auto b = MakeNaiveBayesBelief(3);
  for (double p : b->Posterior()) EXPECT_DOUBLE_EQ(p, 1.0 / 3);
  b->Update(std::vector<float>{0.5f, 0.3f, 0.2f}, 0);
  b->Update(std::vector<float>{0.2f, 0.5f, 0.3f}, 2);
  // 0.5*0.2 = 0.1, 0.3*0.5 = 0.15, 0.2*0.3 = 0.06; total 0.31.
  const auto post = b->Posterior();
  EXPECT_NEAR(post[0], 0.10 / 0.31, 1e-6);
  EXPECT_NEAR(post[1], 0.15 / 0.31, 1e-6);
  EXPECT_NEAR(post[2], 0.06 / 0.31, 1e-6);
  const auto f = b->PolicyFeatures(PolicyInput::kPosterior);
  ASSERT_EQ(f.size(), 3u);
  EXPECT_NEAR(f[1], 0.15 / 0.31, 1e-6);
}

TEST(NaiveBayes, FloorKeepsZeroedLabelsAlive) {
  auto b = MakeNaiveBayesBelief(3, 1e-4);
  b->Update(std::vector<float>{1.0f, 0.0f, 0.0f}, 0);
  // [1, 1e-4, 1e-4] normalised. Logs and exps run in float: 1e-6 relative.
  EXPECT_NEAR(b->Posterior()[1], 1e-4 / (1 + 2e-4), 1e-4 * 1e-6);
  b->Update(std::vector<float>{0.0f, 1.0f, 0.0f}, 1);
  // [1e-4, 1e-4, 1e-8]: labels 0 and 1 tie; without a floor both would be 0.
  EXPECT_NEAR(b->Posterior()[0], 1e-4 / (2e-4 + 1e-8), 1e-9);
  EXPECT_NEAR(b->Posterior()[1], 1e-4 / (2e-4 + 1e-8), 1e-9);
  EXPECT_NEAR(b->Posterior()[2], 1e-8 / (2e-4 + 1e-8), 5e-5 * 1e-6);
}

TEST(NaiveBayes, LogRatioFloorKeepsOutvotedLabelsRecoverable) {
  auto b = MakeNaiveBayesBelief(2, 1e-4);
  // 20 views at the floor put label 1 at 20 * log(1e-4) = -184 nats; the
  // ratio floor holds it at -80. Each view for it moves the ratio by
  // 9.21 nats, so 9 views (82.9 nats) bring it back on top; without the
  // ratio floor it would take 20.
  for (int i = 0; i < 20; ++i) b->Update(std::vector<float>{1.0f, 0.0f}, 0);
  EXPECT_NEAR(b->Posterior()[1], std::exp(kNaiveBayesLogRatioFloor), 1e-40);
  for (int i = 0; i < 9; ++i) b->Update(std::vector<float>{0.0f, 1.0f}, 0);
  EXPECT_GT(b->Posterior()[1], 0.9);
}

TEST(NaiveBayes, ManyPeakedUpdatesStayFinite) {
  auto b = MakeNaiveBayesBelief(3);
  for (int i = 0; i < 10000; ++i) b->Update(std::vector<float>{0.9f, 0.05f, 0.05f}, 0);
  EXPECT_NEAR(b->Posterior()[0], 1.0, 1e-12);
  EXPECT_TRUE(std::isfinite(b->Posterior()[1]));
}

TEST(NaiveBayes, SmallMemoryAt136Labels) {
  auto b = MakeNaiveBayesBelief(136);
  EXPECT_LT(b->MemoryBytes(), 3000u);
  // At least the log posterior and the posterior (two doubles per label):
  // the accounting must not hide the state.
  EXPECT_GE(b->MemoryBytes(), 136u * 2 * sizeof(double));
}

TEST(Digamma, KnownValues) {
  EXPECT_NEAR(Digamma(1.0), -0.5772156649015329, 1e-12);
  EXPECT_NEAR(Digamma(0.5), -1.9635100260214235, 1e-12);
  EXPECT_NEAR(Digamma(2.0), 0.4227843350984671, 1e-12);
  EXPECT_NEAR(Digamma(10.0), 2.251752589066721, 1e-12);
  EXPECT_NEAR(Digamma(0.1), -10.423754940411076, 1e-11);
  EXPECT_NEAR(Digamma(100.5), std::log(100.5) - 1 / 201.0 - 1 / (12 * 100.5 * 100.5), 1e-9);
  EXPECT_NEAR(Digamma(3.7) - Digamma(2.7), 1 / 2.7, 1e-12);
  EXPECT_TRUE(std::isnan(Digamma(0.0)));
}

TEST(Dirichlet, LogDensityMatchesDirectLgamma) {
  const std::vector<double> alpha = {2.0, 3.0, 0.5};
  const double log_norm = std::lgamma(5.5) - std::lgamma(2.0) - std::lgamma(3.0) - std::lgamma(0.5);
  const std::vector<float> b = {0.2f, 0.5f, 0.3f};
  const double want = log_norm + 1.0 * std::log(0.2f) + 2.0 * std::log(0.5f) - 0.5 * std::log(0.3f);
  EXPECT_NEAR(DirichletLogDensity(alpha, log_norm, b), want, 1e-6);
  // Floor: [0, 0.5, 0.5] becomes [0.01, 0.5, 0.5] / 1.01.
  const std::vector<float> z = {0.0f, 0.5f, 0.5f};
  const double want_z =
      log_norm + std::log(0.01 / 1.01) + 2.0 * std::log(0.5 / 1.01) - 0.5 * std::log(0.5 / 1.01);
  EXPECT_NEAR(DirichletLogDensity(alpha, log_norm, z, 0.01), want_z, 1e-6);
}

TEST(Dirichlet, NormaliserMatchesLgamma) {
  DirichletParams d;
  d.num_slots = 1;
  d.num_labels = 2;
  d.alpha = {2.0, 3.0, 1.0, 1.0};
  d.ComputeNormalisers();
  ASSERT_EQ(d.log_norm.size(), 2u);
  EXPECT_NEAR(d.log_norm[0], std::log(12.0), 1e-12);  // 4! / (1! 2!)
  EXPECT_NEAR(d.log_norm[1], 0.0, 1e-12);             // Dir(1, 1) is uniform
}

TEST(Dirichlet, StateAccumulatesPerSlot) {
  // 2 labels, 2 actions -> 3 slots; alpha chosen so slots differ.
  DirichletParams d;
  d.num_slots = 3;
  d.num_labels = 2;
  d.alpha = {4, 1, 1, 4,   // slot 0: object 0, object 1
             2, 2, 2, 2,   // slot 1
             6, 1, 1, 2};  // slot 2
  d.ComputeNormalisers();
  auto belief = MakeDirichletBelief(d);
  EXPECT_DOUBLE_EQ(belief->Posterior()[0], 0.5);
  const std::vector<float> v1 = {0.7f, 0.3f}, v2 = {0.6f, 0.4f}, v3 = {0.2f, 0.8f};
  belief->Update(v1, 0);
  belief->Update(v2, 2);
  belief->Update(v3, 2);
  auto ld = [&](int s, int o, const std::vector<float>& v) {
    return DirichletLogDensity(std::span<const double>(d.Alpha(s, o), 2), d.log_norm[s * 2 + o], v);
  };
  // L[o][s]; slot 1 never used stays 0.
  const double L[2][3] = {{ld(0, 0, v1), 0.0, ld(2, 0, v2) + ld(2, 0, v3)},
                          {ld(0, 1, v1), 0.0, ld(2, 1, v2) + ld(2, 1, v3)}};
  const double t0 = L[0][0] + L[0][2], t1 = L[1][0] + L[1][2];
  EXPECT_NEAR(belief->Posterior()[0], std::exp(t0) / (std::exp(t0) + std::exp(t1)), 1e-9);
  EXPECT_NEAR(belief->Posterior()[1], std::exp(t1) / (std::exp(t0) + std::exp(t1)), 1e-9);

  const auto f = belief->PolicyFeatures(PolicyInput::kDirichletState);
  ASSERT_EQ(f.size(), 2u * 3 + 2);
  double z = 0;
  for (auto& row : L)
    for (double v : row) z += std::exp(v);
  for (int o = 0; o < 2; ++o) {
    for (int s = 0; s < 3; ++s) EXPECT_NEAR(f[o * 3 + s], std::exp(L[o][s]) / z, 1e-6);
  }
  EXPECT_FLOAT_EQ(f[6], 0.2f);  // latest view belief
  EXPECT_FLOAT_EQ(f[7], 0.8f);
  const auto fp = belief->PolicyFeatures(PolicyInput::kPosterior);
  ASSERT_EQ(fp.size(), 2u);
  EXPECT_NEAR(fp[0], belief->Posterior()[0], 1e-6);
}

TEST(Dirichlet, FitRecoversKnownAlpha) {
  const std::vector<double> truth = {2.0, 5.0, 1.0};
  std::mt19937_64 rng(12345);
  std::vector<std::vector<float>> samples;
  for (int i = 0; i < 5000; ++i) {
    std::vector<double> g(3);
    double sum = 0;
    for (int k = 0; k < 3; ++k) {
      g[k] = std::gamma_distribution<double>(truth[k], 1.0)(rng);
      sum += g[k];
    }
    std::vector<float> b(3);
    for (int k = 0; k < 3; ++k) b[k] = static_cast<float>(g[k] / sum);
    samples.push_back(b);
  }
  const std::vector<double> fit = FitDirichlet(samples, {1.0, 1.0, 1.0}, 200, 1e-9);
  ASSERT_EQ(fit.size(), 3u);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(fit[k], truth[k], 0.1 * truth[k]) << k;
}

}  // namespace
}  // namespace rubi::aor
