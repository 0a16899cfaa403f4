// LSTM policy training on BTS rollouts (chapter 6): soft cross entropy against
// the BTS-driven policy's action distribution, BPTT, Adam.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>

#include "absl/strings/str_format.h"
#include "models/aor/nn.h"
#include "models/aor_learn/learners.h"
#include "models/aor_learn/nets.h"

namespace rubi::aor::learn {

LstmWeights TrainLstmPolicy(const std::vector<Rollout>& rollouts, int C, int A, PolicyInput input,
                            const LstmOptions& o, const Progress& progress, LstmTrainStats* stats) {
  const int D = rollouts.empty() || rollouts[0].inputs.empty()
                    ? C + 1 + A
                    : static_cast<int>(rollouts[0].inputs[0].size());
  Lstm net(D, o.hidden, o.layers, A, o.seed);
  std::mt19937_64 rng(o.seed + 7);
  std::vector<size_t> order(rollouts.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  int T = 0;
  for (const auto& r : rollouts) T = std::max(T, static_cast<int>(r.actions.size()));
  const auto start = std::chrono::steady_clock::now();
  const size_t batches = (rollouts.size() + o.batch - 1) / o.batch;
  std::vector<Eigen::MatrixXf> grads;
  if (stats) stats->epoch_loss.clear();
  for (int e = 0; e < o.epochs && batches > 0; ++e) {
    std::shuffle(order.begin(), order.end(), rng);
    double loss_sum = 0;
    const double lr = o.lr * (4 * (e + 1) > 3 * o.epochs && o.epochs > 1 ? 0.3 : 1.0);
    for (size_t bi = 0; bi < batches; ++bi) {
      const size_t lo = bi * o.batch, hi = std::min(rollouts.size(), lo + o.batch);
      const int B = static_cast<int>(hi - lo);
      std::vector<Eigen::MatrixXf> x(T, Eigen::MatrixXf::Zero(D, B));
      std::vector<Eigen::MatrixXf> y(T, Eigen::MatrixXf::Zero(A, B));
      for (int b = 0; b < B; ++b) {
        const Rollout& r = rollouts[order[lo + b]];
        for (size_t t = 0; t < r.actions.size(); ++t) {
          x[t].col(b) = Eigen::Map<const Eigen::VectorXf>(r.inputs[t].data(), D);
          if (!r.targets[t].empty())
            y[t].col(b) = Eigen::Map<const Eigen::VectorXf>(r.targets[t].data(), A);
        }
      }
      loss_sum += net.Loss(x, y, &grads);
      net.params().AdamStep(grads, static_cast<float>(lr));
    }
    if (stats) stats->epoch_loss.push_back(loss_sum / batches);
    if (progress) {
      progress(absl::StrFormat(
          "lstm: epoch %d/%d, loss %.4f, %s", e + 1, o.epochs, loss_sum / batches, [&] {
            const double el =
                std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
            const double done = (e + 1.0) / o.epochs;
            return absl::StrFormat("%.0f%% elapsed %.1fs ETA %.1fs", 100 * done, el,
                                   el * (1 - done) / done);
          }()));
    }
  }
  LstmWeights w = net.ToWeights(input);
  if (stats) stats->imitation = ImitationAccuracy(w, rollouts);
  return w;
}

double ImitationAccuracy(const LstmWeights& w, const std::vector<Rollout>& rollouts) {
  double hit = 0, n = 0;
  for (const Rollout& r : rollouts) {
    LstmState state = LstmInitialState(w);
    for (size_t t = 0; t < r.inputs.size(); ++t) {
      const Eigen::VectorXf p = LstmStep(w, r.inputs[t], &state);
      if (r.targets[t].empty()) continue;
      const int A = static_cast<int>(p.size());
      // Context inputs end with the allowed mask; a posterior-only input has none.
      const bool has_mask =
          w.input == PolicyInput::kPosteriorContext || w.input == PolicyInput::kRankedContext;
      const float* mask = r.inputs[t].data() + r.inputs[t].size() - A;
      int best = -1;
      for (int a = 0; a < A; ++a)
        if ((!has_mask || mask[a] > 0.5f) && (best < 0 || p[a] > p[best])) best = a;
      const float top = *std::max_element(r.targets[t].begin(), r.targets[t].end());
      hit += best >= 0 && r.targets[t][best] >= top - 1e-6f;
      n += 1;
    }
  }
  return n > 0 ? hit / n : 0.0;
}

}  // namespace rubi::aor::learn
