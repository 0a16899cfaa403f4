#include "models/aor/nn.h"

#include <gtest/gtest.h>

#include <cmath>

namespace rubi::aor {
namespace {

Eigen::VectorXf Vec(std::initializer_list<float> v) {
  Eigen::VectorXf out(static_cast<Eigen::Index>(v.size()));
  Eigen::Index i = 0;
  for (float x : v) out(i++) = x;
  return out;
}

DenseLayer Layer(Activation act) {
  DenseLayer l;
  l.weight.resize(3, 2);
  l.weight << 1, 2,  //
      -1, 0,         //
      0.5, 0.5;
  l.bias = Vec({0.5f, 0.0f, -1.0f});
  l.activation = act;
  return l;
}

TEST(DenseForward, LinearReluSoftmax) {
  const Eigen::VectorXf x = Vec({1.0f, 2.0f});
  // W x + b = [1 + 4 + 0.5, -1, 1.5 - 1] = [5.5, -1, 0.5].
  Eigen::VectorXf lin = DenseForward(Layer(Activation::kLinear), x);
  EXPECT_FLOAT_EQ(lin(0), 5.5f);
  EXPECT_FLOAT_EQ(lin(1), -1.0f);
  EXPECT_FLOAT_EQ(lin(2), 0.5f);
  Eigen::VectorXf relu = DenseForward(Layer(Activation::kRelu), x);
  EXPECT_FLOAT_EQ(relu(1), 0.0f);
  EXPECT_FLOAT_EQ(relu(2), 0.5f);
  Eigen::VectorXf sm = DenseForward(Layer(Activation::kSoftmax), x);
  const double z = std::exp(5.5) + std::exp(-1.0) + std::exp(0.5);
  EXPECT_NEAR(sm(0), std::exp(5.5) / z, 1e-6);
  EXPECT_NEAR(sm(1), std::exp(-1.0) / z, 1e-6);
  EXPECT_NEAR(sm.sum(), 1.0, 1e-6);
}

TEST(DenseForward, SoftmaxIsStableForLargeLogits) {
  DenseLayer l;
  l.weight = Eigen::MatrixXf::Identity(2, 2);
  l.bias = Vec({1000.0f, 999.0f});
  l.activation = Activation::kSoftmax;
  Eigen::VectorXf y = DenseForward(l, Eigen::VectorXf::Zero(2));
  EXPECT_NEAR(y(0), 1.0 / (1.0 + std::exp(-1.0)), 1e-6);
  EXPECT_TRUE(std::isfinite(y(1)));
}

TEST(LstmInitialState, ZerosPerLayer) {
  LstmWeights net;
  net.hidden = 3;
  net.layers.resize(2);
  LstmState s = LstmInitialState(net);
  ASSERT_EQ(s.h.size(), 2u);
  ASSERT_EQ(s.c.size(), 2u);
  EXPECT_EQ(s.h[1].size(), 3);
  EXPECT_EQ(s.c[0].squaredNorm(), 0.0f);
}

}  // namespace
}  // namespace rubi::aor
