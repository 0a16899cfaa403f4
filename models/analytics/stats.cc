#include "models/analytics/stats.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "absl/strings/str_cat.h"

namespace rubi::analytics {
namespace {

// Continued fraction for I_x(a, b), evaluated by the modified Lentz method;
// converges quickly for x < (a + 1) / (a + b + 2), which the caller ensures.
double BetaContinuedFraction(double a, double b, double x) {
  constexpr double kTiny = 1e-300;
  constexpr double kEps = 1e-15;
  constexpr int kMaxIterations = 1000;
  double f = kTiny;  // f_0 = b_0 = 0 -> tiny
  double c = f;
  double d = 0.0;
  for (int i = 0; i <= 2 * kMaxIterations; ++i) {
    // Term i: numerator d_i (d_0 = 1), denominator 1.
    double num;
    if (i == 0) {
      num = 1.0;
    } else if (i % 2 == 0) {
      const int m = i / 2;
      num = m * (b - m) * x / ((a + 2 * m - 1) * (a + 2 * m));
    } else {
      const int m = (i - 1) / 2;
      num = -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1));
    }
    d = 1.0 + num * d;
    if (std::fabs(d) < kTiny) d = kTiny;
    c = 1.0 + num / c;
    if (std::fabs(c) < kTiny) c = kTiny;
    d = 1.0 / d;
    const double delta = c * d;
    f *= delta;
    if (i > 0 && std::fabs(delta - 1.0) < kEps) break;
  }
  return f;
}

}  // namespace

absl::StatusOr<double> RegularizedIncompleteBeta(double a, double b, double x) {
  if (!(a > 0.0) || !(b > 0.0) || !std::isfinite(a) || !std::isfinite(b)) {
    return absl::InvalidArgumentError(
        absl::StrCat("incomplete beta needs a > 0 and b > 0, got a = ", a, ", b = ", b));
  }
  if (!(x >= 0.0 && x <= 1.0)) {
    return absl::InvalidArgumentError(absl::StrCat("incomplete beta needs x in [0, 1], got ", x));
  }
  if (x == 0.0) return 0.0;
  if (x == 1.0) return 1.0;
  // log of x^a (1-x)^b / B(a, b)
  const double log_front =
      std::lgamma(a + b) - std::lgamma(a) - std::lgamma(b) + a * std::log(x) + b * std::log1p(-x);
  if (x < (a + 1.0) / (a + b + 2.0)) {
    return std::exp(log_front) * BetaContinuedFraction(a, b, x) / a;
  }
  // Symmetry I_x(a, b) = 1 - I_{1-x}(b, a) keeps the fraction convergent.
  return 1.0 - std::exp(log_front) * BetaContinuedFraction(b, a, 1.0 - x) / b;
}

absl::StatusOr<double> StudentTTwoTailedP(double t, double df) {
  if (!(df > 0.0) || !std::isfinite(df)) {
    return absl::InvalidArgumentError(absl::StrCat("degrees of freedom must be > 0, got ", df));
  }
  if (std::isnan(t)) return absl::InvalidArgumentError("t statistic is NaN");
  if (std::isinf(t)) return 0.0;
  return RegularizedIncompleteBeta(df / 2.0, 0.5, df / (df + t * t));
}

absl::StatusOr<Correlation> Pearson(std::span<const double> x, std::span<const double> y) {
  if (x.size() != y.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("correlation needs equal lengths, got ", x.size(), " and ", y.size()));
  }
  const size_t n = x.size();
  if (n < 3) {
    return absl::InvalidArgumentError(
        absl::StrCat("correlation needs at least 3 pairs (n - 2 degrees of freedom), got ", n));
  }
  for (size_t i = 0; i < n; ++i) {
    if (!std::isfinite(x[i]) || !std::isfinite(y[i])) {
      return absl::InvalidArgumentError(absl::StrCat("value ", i, " is not finite"));
    }
  }
  const double mx = std::accumulate(x.begin(), x.end(), 0.0) / n;
  const double my = std::accumulate(y.begin(), y.end(), 0.0) / n;
  double sxy = 0.0, sxx = 0.0, syy = 0.0;
  for (size_t i = 0; i < n; ++i) {
    sxy += (x[i] - mx) * (y[i] - my);
    sxx += (x[i] - mx) * (x[i] - mx);
    syy += (y[i] - my) * (y[i] - my);
  }
  Correlation c;
  c.n = static_cast<int>(n);
  c.degrees_of_freedom = static_cast<int>(n) - 2;
  if (sxx <= 0.0 || syy <= 0.0) return c;
  c.defined = true;
  c.r = std::clamp(sxy / std::sqrt(sxx * syy), -1.0, 1.0);
  const double one_minus_r2 = 1.0 - c.r * c.r;
  if (one_minus_r2 <= 0.0) {
    c.p_two_tailed = 0.0;
    return c;
  }
  const double t = c.r * std::sqrt(c.degrees_of_freedom / one_minus_r2);
  absl::StatusOr<double> p = StudentTTwoTailedP(t, c.degrees_of_freedom);
  if (!p.ok()) return p.status();
  c.p_two_tailed = *p;
  return c;
}

std::vector<double> AverageRanks(std::span<const double> values) {
  const size_t n = values.size();
  std::vector<size_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return values[a] < values[b]; });
  std::vector<double> ranks(n);
  for (size_t i = 0; i < n;) {
    size_t j = i;
    while (j + 1 < n && values[order[j + 1]] == values[order[i]]) ++j;
    const double avg = (static_cast<double>(i + 1) + static_cast<double>(j + 1)) / 2.0;
    for (size_t k = i; k <= j; ++k) ranks[order[k]] = avg;
    i = j + 1;
  }
  return ranks;
}

}  // namespace rubi::analytics
