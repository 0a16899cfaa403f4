// Shared helpers of the aor_learn unit tests.
#ifndef RUBI_TESTS_UNIT_AOR_LEARN_TEST_UTIL_H_
#define RUBI_TESTS_UNIT_AOR_LEARN_TEST_UTIL_H_

#include <Eigen/Dense>
#include <cstdint>
#include <random>

namespace rubi::aor::learn::test_util {

// r x c standard-normal values from a seeded generator (the same matrix for the same seed).
inline Eigen::MatrixXf RandomMatrix(int r, int c, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> n(0, 1);
  Eigen::MatrixXf m(r, c);
  for (int i = 0; i < m.size(); ++i) m.data()[i] = n(rng);
  return m;
}

}  // namespace rubi::aor::learn::test_util

#endif  // RUBI_TESTS_UNIT_AOR_LEARN_TEST_UTIL_H_
