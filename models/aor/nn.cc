// Forward passes of the learned policies. Matrices are small (at most a few
// hundred rows), so plain Eigen matrix-vector products are enough.
#include "models/aor/nn.h"

#include <cmath>

namespace rubi::aor {
namespace {

Eigen::VectorXf Sigmoid(const Eigen::VectorXf& x) {
  return x.unaryExpr([](float v) { return 1.0f / (1.0f + std::exp(-v)); });
}

Eigen::VectorXf Tanh(const Eigen::VectorXf& x) {
  return x.unaryExpr([](float v) { return std::tanh(v); });
}

}  // namespace

Eigen::VectorXf DenseForward(const DenseLayer& layer, const Eigen::VectorXf& x) {
  Eigen::VectorXf y = layer.weight * x + layer.bias;
  switch (layer.activation) {
    case Activation::kRelu:
      y = y.cwiseMax(0.0f);
      break;
    case Activation::kSoftmax: {
      y = (y.array() - y.maxCoeff()).exp();
      y /= y.sum();
      break;
    }
    case Activation::kLinear:
      break;
  }
  return y;
}

Eigen::VectorXf QNetworkForward(const QNetworkWeights& net, std::span<const float> features) {
  Eigen::VectorXf x = Eigen::Map<const Eigen::VectorXf>(features.data(), features.size());
  for (const DenseLayer& layer : net.layers) x = DenseForward(layer, x);
  return x;
}

LstmState LstmInitialState(const LstmWeights& net) {
  LstmState s;
  s.h.assign(net.layers.size(), Eigen::VectorXf::Zero(net.hidden));
  s.c.assign(net.layers.size(), Eigen::VectorXf::Zero(net.hidden));
  return s;
}

Eigen::VectorXf LstmStep(const LstmWeights& net, std::span<const float> features,
                         LstmState* state) {
  const int H = net.hidden;
  Eigen::VectorXf x = Eigen::Map<const Eigen::VectorXf>(features.data(), features.size());
  for (size_t l = 0; l < net.layers.size(); ++l) {
    const auto& layer = net.layers[l];
    const Eigen::VectorXf gates = layer.w_ih * x + layer.w_hh * state->h[l] + layer.bias;
    const Eigen::VectorXf i = Sigmoid(gates.segment(0, H));
    const Eigen::VectorXf f = Sigmoid(gates.segment(H, H));
    const Eigen::VectorXf g = Tanh(gates.segment(2 * H, H));
    const Eigen::VectorXf o = Sigmoid(gates.segment(3 * H, H));
    state->c[l] = f.cwiseProduct(state->c[l]) + i.cwiseProduct(g);
    state->h[l] = o.cwiseProduct(Tanh(state->c[l]));
    x = state->h[l];
  }
  return DenseForward(net.readout, x);
}

}  // namespace rubi::aor
