// Statistics for the ratings comparison: Pearson's r with a two-tailed p from
// Student's t, and the regularised incomplete beta function the p needs (no
// Boost on the allowed package list, so it is implemented here).
//
// Contract:
// - RegularizedIncompleteBeta(a, b, x) = I_x(a, b) for a, b > 0 and x in
//   [0, 1], accurate to ~1e-12 (continued fraction, modified Lentz);
//   INVALID_ARGUMENT outside the domain.
// - StudentTTwoTailedP(t, df) = P(|T| >= |t|) = I_{df/(df+t^2)}(df/2, 1/2);
//   df must be > 0. Infinite t gives 0.
// - Pearson(x, y): same length n >= 3 (else INVALID_ARGUMENT), finite values
//   (else INVALID_ARGUMENT). df = n - 2. When x or y has zero variance r is
//   undefined: defined = false, r = 0, p = 1 (not an error - the caller
//   decides). |r| = 1 gives p = 0.
// - AverageRanks: fractional ranks 1..n ascending, ties get the mean of the
//   positions they span ({10, 20, 20, 30} -> {1, 2.5, 2.5, 4}).
#ifndef RUBI_MODELS_ANALYTICS_STATS_H_
#define RUBI_MODELS_ANALYTICS_STATS_H_

#include <span>
#include <vector>

#include "absl/status/statusor.h"

namespace rubi::analytics {

absl::StatusOr<double> RegularizedIncompleteBeta(double a, double b, double x);

absl::StatusOr<double> StudentTTwoTailedP(double t, double df);

struct Correlation {
  double r = 0.0;
  double p_two_tailed = 1.0;
  int n = 0;
  int degrees_of_freedom = 0;
  bool defined = false;
};

absl::StatusOr<Correlation> Pearson(std::span<const double> x, std::span<const double> y);

std::vector<double> AverageRanks(std::span<const double> values);

}  // namespace rubi::analytics

#endif  // RUBI_MODELS_ANALYTICS_STATS_H_
