#include <cmath>
#include <numbers>

#include "gtest/gtest.h"
#include "models/analytics/stats.h"

namespace rubi::analytics {
namespace {

TEST(IncompleteBeta, ClosedForms) {
  // I_x(1, 1) = x; I_x(a, 1) = x^a; I_x(1, b) = 1 - (1 - x)^b.
  EXPECT_NEAR(*RegularizedIncompleteBeta(1, 1, 0.37), 0.37, 1e-12);
  EXPECT_NEAR(*RegularizedIncompleteBeta(3, 1, 0.6), 0.216, 1e-12);
  EXPECT_NEAR(*RegularizedIncompleteBeta(1, 4, 0.2), 1 - std::pow(0.8, 4), 1e-12);
  // Symmetric case: I_0.5(a, a) = 1/2.
  EXPECT_NEAR(*RegularizedIncompleteBeta(7.5, 7.5, 0.5), 0.5, 1e-12);
  // Integer a, b: I_x(2, 3) = P(Binomial(4, x) >= 2) = 0.3483 at x = 0.3.
  EXPECT_NEAR(*RegularizedIncompleteBeta(2, 3, 0.3), 0.3483, 1e-12);
  // Arcsine law: I_x(1/2, 1/2) = (2 / pi) asin(sqrt x); x = 1/4 -> 1/3.
  EXPECT_NEAR(*RegularizedIncompleteBeta(0.5, 0.5, 0.25), 1.0 / 3.0, 1e-12);
  // Both branches of the symmetry switch agree with 1 - I_{1-x}(b, a).
  EXPECT_NEAR(*RegularizedIncompleteBeta(4, 0.5, 0.9) + *RegularizedIncompleteBeta(0.5, 4, 0.1),
              1.0, 1e-12);
  EXPECT_EQ(*RegularizedIncompleteBeta(2, 2, 0.0), 0.0);
  EXPECT_EQ(*RegularizedIncompleteBeta(2, 2, 1.0), 1.0);
}

TEST(IncompleteBeta, RejectsOutsideDomain) {
  EXPECT_EQ(RegularizedIncompleteBeta(0, 1, 0.5).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(RegularizedIncompleteBeta(1, -2, 0.5).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(RegularizedIncompleteBeta(1, 1, 1.5).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(RegularizedIncompleteBeta(1, 1, std::nan("")).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// Critical values from a standard t table (two-tailed).
TEST(StudentT, MatchesTabulatedCriticalValues) {
  EXPECT_NEAR(*StudentTTwoTailedP(2.306, 8), 0.05, 2e-4);
  EXPECT_NEAR(*StudentTTwoTailedP(3.355, 8), 0.01, 2e-4);
  EXPECT_NEAR(*StudentTTwoTailedP(-2.306, 8), 0.05, 2e-4);
  EXPECT_NEAR(*StudentTTwoTailedP(2.262, 9), 0.05, 2e-4);
  EXPECT_NEAR(*StudentTTwoTailedP(12.706, 1), 0.05, 2e-4);
  EXPECT_NEAR(*StudentTTwoTailedP(1.812, 10), 0.10, 2e-4);
  EXPECT_NEAR(*StudentTTwoTailedP(2.042, 30), 0.05, 2e-4);
  EXPECT_NEAR(*StudentTTwoTailedP(0.0, 8), 1.0, 1e-12);
  EXPECT_EQ(*StudentTTwoTailedP(INFINITY, 8), 0.0);
  // df = 1 is Cauchy: p = 1 - (2 / pi) atan(|t|); t = 1 -> 0.5.
  EXPECT_NEAR(*StudentTTwoTailedP(1.0, 1), 0.5, 1e-12);
  EXPECT_EQ(StudentTTwoTailedP(1.0, 0).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(Pearson, HandComputedExample) {
  // mean x = 3, mean y = 4; Sxy = 6, Sxx = 10, Syy = 6 -> r = 6 / sqrt(60).
  const std::vector<double> x = {1, 2, 3, 4, 5};
  const std::vector<double> y = {2, 4, 5, 4, 5};
  absl::StatusOr<Correlation> c = Pearson(x, y);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_TRUE(c->defined);
  EXPECT_EQ(c->n, 5);
  EXPECT_EQ(c->degrees_of_freedom, 3);
  EXPECT_NEAR(c->r, 6.0 / std::sqrt(60.0), 1e-12);
  // t = r sqrt(3 / (1 - r^2)) = sqrt(4.5); p lies between the 0.20 (1.638)
  // and 0.10 (2.353) critical values for 3 df.
  EXPECT_GT(c->p_two_tailed, 0.10);
  EXPECT_LT(c->p_two_tailed, 0.20);
  EXPECT_NEAR(c->p_two_tailed, *StudentTTwoTailedP(std::sqrt(4.5), 3), 1e-12);
}

TEST(Pearson, FourPointsHaveTwoDfAndPEqualsOneMinusAbsR) {
  // With df = 2, P(|T| > t) = 1 - t / sqrt(2 + t^2) = 1 - |r|.
  const std::vector<double> x = {1, 2, 3, 6};
  const std::vector<double> y = {1, 2, 3, 4};
  absl::StatusOr<Correlation> c = Pearson(x, y);
  ASSERT_TRUE(c.ok());
  EXPECT_NEAR(c->r, 8.0 / std::sqrt(70.0), 1e-12);
  EXPECT_NEAR(c->p_two_tailed, 1.0 - 8.0 / std::sqrt(70.0), 1e-10);
}

TEST(Pearson, PerfectAndNegativeAndUndefined) {
  const std::vector<double> x = {1, 2, 3};
  const std::vector<double> up = {2, 4, 6};
  const std::vector<double> down = {3, 2, 1};
  const std::vector<double> flat = {5, 5, 5};
  EXPECT_NEAR(Pearson(x, up)->r, 1.0, 1e-12);
  EXPECT_EQ(Pearson(x, up)->p_two_tailed, 0.0);
  EXPECT_NEAR(Pearson(x, down)->r, -1.0, 1e-12);
  absl::StatusOr<Correlation> c = Pearson(x, flat);
  ASSERT_TRUE(c.ok());
  EXPECT_FALSE(c->defined);
  EXPECT_EQ(c->r, 0.0);
  EXPECT_EQ(c->p_two_tailed, 1.0);
}

TEST(Pearson, RejectsBadInput) {
  const std::vector<double> two = {1, 2};
  const std::vector<double> three = {1, 2, 3};
  const std::vector<double> with_nan = {1, std::nan(""), 3};
  EXPECT_EQ(Pearson(two, two).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(Pearson(two, three).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(Pearson(three, with_nan).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(AverageRanks, TiesShareTheMeanPosition) {
  const std::vector<double> v = {30, 10, 20, 20};
  EXPECT_EQ(AverageRanks(v), (std::vector<double>{4, 1, 2.5, 2.5}));
  const std::vector<double> all = {7, 7, 7};
  EXPECT_EQ(AverageRanks(all), (std::vector<double>{2, 2, 2}));
  EXPECT_TRUE(AverageRanks(std::vector<double>{}).empty());
}

}  // namespace
}  // namespace rubi::analytics
