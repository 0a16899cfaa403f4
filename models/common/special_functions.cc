// Digamma by the recurrence psi(x) = psi(x + 1) - 1/x up to x >= 6, then the
// asymptotic series ln x - 1/(2x) - sum B_2k / (2k x^2k), whose first terms
// already reach double precision there.
#include "models/common/special_functions.h"

#include <cmath>
#include <limits>

namespace rubi {

double Digamma(double x) {
  if (!(x > 0.0)) return std::numeric_limits<double>::quiet_NaN();
  double result = 0.0;
  while (x < 6.0) {
    result -= 1.0 / x;
    x += 1.0;
  }
  const double inv = 1.0 / x;
  const double inv2 = inv * inv;
  // Bernoulli-number coefficients B_2k / (2k): 1/12, 1/120, 1/252, 1/240, 1/132, 691/32760.
  const double series =
      inv2 *
      (1.0 / 12 - inv2 * (1.0 / 120 -
                          inv2 * (1.0 / 252 -
                                  inv2 * (1.0 / 240 - inv2 * (1.0 / 132 - inv2 * 691.0 / 32760)))));
  return result + std::log(x) - 0.5 * inv - series;
}

}  // namespace rubi
