// Inference for the small learned policy networks, on Eigen. The trainer
// (rubi-train) owns the learning side; here only forward passes.
#ifndef RUBI_MODELS_AOR_NN_H_
#define RUBI_MODELS_AOR_NN_H_

#include <span>
#include <vector>

#include "Eigen/Core"
#include "models/aor/object_model.h"

namespace rubi::aor {

Eigen::VectorXf DenseForward(const DenseLayer& layer, const Eigen::VectorXf& x);
Eigen::VectorXf QNetworkForward(const QNetworkWeights& net, std::span<const float> features);

// Hidden and cell state of every LSTM layer; one per episode.
struct LstmState {
  std::vector<Eigen::VectorXf> h;
  std::vector<Eigen::VectorXf> c;
};
LstmState LstmInitialState(const LstmWeights& net);
// One time step; returns the read-out (softmax probabilities over actions
// when the read-out's activation is kSoftmax).
Eigen::VectorXf LstmStep(const LstmWeights& net, std::span<const float> features, LstmState* state);

}  // namespace rubi::aor

#endif  // RUBI_MODELS_AOR_NN_H_
