// Trainable networks for the policy learners, in Eigen: a ReLU MLP (the DQL
// Q-network) and a stacked LSTM with a softmax read-out (chapter 6), both with
// analytic gradients (checked against finite differences in
// tests/unit/aor_learn_nets_test.cc) and Adam. They convert to the inference
// structs of models/aor/object_model.h, so what is trained is exactly what
// rubid runs (gate order i, f, g, o; bias folded).
#ifndef RUBI_MODELS_AOR_LEARN_NETS_H_
#define RUBI_MODELS_AOR_LEARN_NETS_H_

#include <cstdint>
#include <vector>

#include "Eigen/Core"
#include "models/aor/object_model.h"

namespace rubi::aor::learn {

// A flat list of parameter matrices with Adam state.
struct Params {
  std::vector<Eigen::MatrixXf*> tensors;
  std::vector<Eigen::MatrixXf> m, v;
  int step = 0;
  void AdamStep(const std::vector<Eigen::MatrixXf>& grads, float lr);
};

class Mlp {
 public:
  // sizes = {in, hidden..., out}; ReLU on hidden layers, linear output.
  Mlp(const std::vector<int>& sizes, uint64_t seed);
  // x: [in, B] -> [out, B]; keeps activations for Backward.
  Eigen::MatrixXf Forward(const Eigen::MatrixXf& x);
  // dout: dLoss/doutput [out, B]; returns gradients in Params order.
  std::vector<Eigen::MatrixXf> Backward(const Eigen::MatrixXf& dout);
  Params& params() { return params_; }
  QNetworkWeights ToWeights(PolicyInput input) const;

 private:
  std::vector<Eigen::MatrixXf> w_, b_;  // b_ as [out, 1]
  std::vector<Eigen::MatrixXf> acts_;   // inputs of every layer + output
  Params params_;
};

class Lstm {
 public:
  Lstm(int input, int hidden, int layers, int outputs, uint64_t seed);
  // x[t]: [input, B]; targets[t]: [outputs, B], one target distribution per
  // column (an all-zero column: no loss at that step). Returns the mean cross
  // entropy -sum_a y_a log p_a over labelled steps and fills gradients (Params
  // order) when grads != nullptr.
  double Loss(const std::vector<Eigen::MatrixXf>& x, const std::vector<Eigen::MatrixXf>& targets,
              std::vector<Eigen::MatrixXf>* grads);
  // Hard labels: labels[t][b] in 0..outputs-1 (one-hot target) or -1 (no loss).
  double Loss(const std::vector<Eigen::MatrixXf>& x, const std::vector<std::vector<int>>& labels,
              std::vector<Eigen::MatrixXf>* grads);
  Params& params() { return params_; }
  LstmWeights ToWeights(PolicyInput input) const;

 private:
  int in_, hid_, layers_, out_;
  std::vector<Eigen::MatrixXf> wih_, whh_, b_;
  Eigen::MatrixXf wo_, bo_;
  Params params_;
};

}  // namespace rubi::aor::learn

#endif  // RUBI_MODELS_AOR_LEARN_NETS_H_
