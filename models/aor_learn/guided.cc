// Guided NFQ and guided actor-critic (chapter 6.5.2-6.5.3) on rollouts.
#include "models/aor_learn/guided.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>
#include <random>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "models/aor_learn/nets.h"

namespace rubi::aor::learn {
namespace {

// The rollouts flattened into steps.
struct Steps {
  int in = 0, A = 0;
  Eigen::MatrixXf x;                 // [in, N]
  std::vector<int> action, rollout;  // per step
  std::vector<float> ret;            // G_k
  std::vector<float> log_behaviour;
  Eigen::MatrixXf mask;  // [A, N], 1 = allowed
  int num_rollouts = 0;
};

absl::StatusOr<Steps> Flatten(const std::vector<Rollout>& rollouts, int A, PolicyInput input,
                              double gamma) {
  if (rollouts.empty()) return absl::InvalidArgumentError("guided learner: no rollouts");
  if (A <= 0) return absl::InvalidArgumentError("guided learner: no actions");
  Steps s;
  s.A = A;
  s.in = static_cast<int>(rollouts[0].inputs.empty() ? 0 : rollouts[0].inputs[0].size());
  size_t n = 0;
  for (size_t r = 0; r < rollouts.size(); ++r) {
    const Rollout& ro = rollouts[r];
    if (ro.rewards.size() != ro.actions.size() || ro.behaviour.size() != ro.actions.size() ||
        ro.inputs.size() != ro.actions.size()) {
      return absl::InvalidArgumentError(
          absl::StrCat("guided learner: rollout ", r, " has ", ro.actions.size(), " actions but ",
                       ro.rewards.size(), " rewards and ", ro.behaviour.size(),
                       " behaviour probabilities (use RunBts or RandomRollouts)"));
    }
    for (size_t k = 0; k < ro.actions.size(); ++k) {
      if (static_cast<int>(ro.inputs[k].size()) != s.in || ro.actions[k] < 0 ||
          ro.actions[k] >= A || !(ro.behaviour[k] > 0)) {
        return absl::InvalidArgumentError(
            absl::StrCat("guided learner: rollout ", r, " step ", k, ": ", ro.inputs[k].size(),
                         " features (want ", s.in, "), action ", ro.actions[k], " of ", A,
                         ", behaviour probability ", ro.behaviour[k]));
      }
    }
    n += ro.actions.size();
  }
  const bool context =
      input == PolicyInput::kPosteriorContext || input == PolicyInput::kRankedContext;
  if (context && s.in < A) {
    return absl::InvalidArgumentError(absl::StrCat(
        "guided learner: ", s.in, " context features cannot hold a ", A, "-action mask"));
  }
  s.x.resize(s.in, static_cast<Eigen::Index>(n));
  s.mask = Eigen::MatrixXf::Ones(A, static_cast<Eigen::Index>(n));
  s.num_rollouts = static_cast<int>(rollouts.size());
  Eigen::Index col = 0;
  for (size_t r = 0; r < rollouts.size(); ++r) {
    const Rollout& ro = rollouts[r];
    const size_t L = ro.actions.size();
    std::vector<float> g(L, 0.0f);
    double acc = 0;
    for (size_t k = L; k-- > 0;) {
      acc = ro.rewards[k] + gamma * acc;
      g[k] = static_cast<float>(acc);
    }
    for (size_t k = 0; k < L; ++k, ++col) {
      s.x.col(col) = Eigen::Map<const Eigen::VectorXf>(ro.inputs[k].data(), s.in);
      if (context) s.mask.col(col) = s.x.col(col).tail(A);
      s.action.push_back(ro.actions[k]);
      s.rollout.push_back(static_cast<int>(r));
      s.ret.push_back(g[k]);
      s.log_behaviour.push_back(std::log(ro.behaviour[k]));
    }
  }
  return s;
}

// log pi(a | s) of the masked softmax of `scores / tau`, per column.
Eigen::MatrixXf MaskedSoftmax(const Eigen::MatrixXf& scores, const Eigen::MatrixXf& mask,
                              double tau) {
  Eigen::MatrixXf p = Eigen::MatrixXf::Zero(scores.rows(), scores.cols());
  for (Eigen::Index b = 0; b < scores.cols(); ++b) {
    float mx = -INFINITY;
    for (Eigen::Index a = 0; a < scores.rows(); ++a)
      if (mask(a, b) > 0.5f) mx = std::max(mx, scores(a, b));
    double sum = 0;
    for (Eigen::Index a = 0; a < scores.rows(); ++a) {
      if (mask(a, b) > 0.5f)
        sum += p(a, b) = static_cast<float>(std::exp((scores(a, b) - mx) / tau));
    }
    if (sum > 0) p.col(b) /= static_cast<float>(sum);
  }
  return p;
}

// Per-step importance weight of its rollout (eq. 6.12) under the policy whose
// probabilities over every step are `pi` ([A, N]); relative to the median
// rollout and clipped at max_weight. All 1 when unguided.
std::vector<float> ImportanceWeights(const Steps& s, const Eigen::MatrixXf& pi,
                                     const GuidedOptions& o, double* ess_share) {
  std::vector<float> w(s.action.size(), 1.0f);
  if (!o.guided) {
    *ess_share = 1;
    return w;
  }
  std::vector<double> logw(s.num_rollouts, 0.0);
  for (size_t i = 0; i < s.action.size(); ++i) {
    logw[s.rollout[i]] +=
        std::log(std::max(1e-12f, pi(s.action[i], static_cast<Eigen::Index>(i)))) -
        s.log_behaviour[i];
  }
  std::vector<double> sorted = logw;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  const double med = sorted[sorted.size() / 2];
  double sw = 0, sw2 = 0;
  for (size_t i = 0; i < w.size(); ++i) {
    w[i] = static_cast<float>(std::min(o.max_weight, std::exp(logw[s.rollout[i]] - med)));
    sw += w[i], sw2 += static_cast<double>(w[i]) * w[i];
  }
  *ess_share = sw2 > 0 ? sw * sw / (sw2 * w.size()) : 0;
  return w;
}

struct Batch {
  Eigen::MatrixXf x, mask;
  std::vector<int> idx;
  double wsum = 0;
};

Batch MakeBatch(const Steps& s, const std::vector<int>& order, size_t from, size_t to,
                const std::vector<float>& w) {
  Batch b;
  const Eigen::Index B = static_cast<Eigen::Index>(to - from);
  b.x.resize(s.in, B);
  b.mask.resize(s.A, B);
  for (Eigen::Index j = 0; j < B; ++j) {
    const int i = order[from + j];
    b.idx.push_back(i);
    b.x.col(j) = s.x.col(i);
    b.mask.col(j) = s.mask.col(i);
    b.wsum += w[i];
  }
  return b;
}

std::string Eta(std::chrono::steady_clock::time_point start, double done) {
  const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return absl::StrFormat("%.0f%% elapsed %.1fs", 100 * done, el);
}

}  // namespace

absl::StatusOr<QNetworkWeights> TrainGnfq(const std::vector<Rollout>& rollouts, int num_actions,
                                          PolicyInput input, const GuidedOptions& o,
                                          const Progress& progress, GuidedStats* stats) {
  absl::StatusOr<Steps> st = Flatten(rollouts, num_actions, input, o.gamma);
  if (!st.ok()) return st.status();
  const Steps& s = *st;
  Mlp q({s.in, o.hidden, o.hidden, s.A}, o.seed + 3);
  std::mt19937_64 rng(o.seed + 31);
  std::vector<int> order(s.action.size());
  std::iota(order.begin(), order.end(), 0);
  const auto start = std::chrono::steady_clock::now();
  GuidedStats local;
  for (int e = 0; e < o.epochs; ++e) {
    const Eigen::MatrixXf pi = MaskedSoftmax(q.Forward(s.x), s.mask, o.tau);
    const std::vector<float> w = ImportanceWeights(s, pi, o, &local.ess_share);
    std::shuffle(order.begin(), order.end(), rng);
    double loss = 0, wtot = 0;
    for (size_t from = 0; from < order.size(); from += o.batch) {
      const size_t to = std::min(order.size(), from + o.batch);
      Batch b = MakeBatch(s, order, from, to, w);
      if (b.wsum <= 0) continue;
      const Eigen::MatrixXf out = q.Forward(b.x);
      Eigen::MatrixXf d = Eigen::MatrixXf::Zero(s.A, out.cols());
      for (Eigen::Index j = 0; j < out.cols(); ++j) {
        const int i = b.idx[j];
        const float err = out(s.action[i], j) - s.ret[i];
        d(s.action[i], j) = static_cast<float>(w[i] * err / b.wsum);
        loss += w[i] * err * err, wtot += w[i];
      }
      q.params().AdamStep(q.Backward(d), static_cast<float>(o.lr));
    }
    local.epoch_loss.push_back(wtot > 0 ? loss / wtot : 0);
    if (progress && (e + 1) % 10 == 0) {
      progress(absl::StrFormat("gnfq: epoch %d/%d, weighted TD error %.3f, ESS %.2f, %s", e + 1,
                               o.epochs, local.epoch_loss.back(), local.ess_share,
                               Eta(start, (e + 1.0) / o.epochs)));
    }
  }
  if (stats != nullptr) *stats = local;
  return q.ToWeights(input);
}

absl::StatusOr<QNetworkWeights> TrainGuidedActorCritic(const std::vector<Rollout>& rollouts,
                                                       int num_actions, PolicyInput input,
                                                       const GuidedOptions& o,
                                                       const Progress& progress,
                                                       GuidedStats* stats) {
  absl::StatusOr<Steps> st = Flatten(rollouts, num_actions, input, o.gamma);
  if (!st.ok()) return st.status();
  const Steps& s = *st;
  Mlp actor({s.in, o.hidden, o.hidden, s.A}, o.seed + 5);
  Mlp critic({s.in, o.hidden, o.hidden, 1}, o.seed + 7);
  std::mt19937_64 rng(o.seed + 37);
  std::vector<int> order(s.action.size());
  std::iota(order.begin(), order.end(), 0);
  const auto start = std::chrono::steady_clock::now();
  GuidedStats local;
  for (int e = 0; e < o.epochs; ++e) {
    const Eigen::MatrixXf pi = MaskedSoftmax(actor.Forward(s.x), s.mask, 1.0);
    const std::vector<float> w = ImportanceWeights(s, pi, o, &local.ess_share);
    std::shuffle(order.begin(), order.end(), rng);
    double loss = 0, wtot = 0;
    for (size_t from = 0; from < order.size(); from += o.batch) {
      const size_t to = std::min(order.size(), from + o.batch);
      Batch b = MakeBatch(s, order, from, to, w);
      if (b.wsum <= 0) continue;
      const Eigen::MatrixXf v = critic.Forward(b.x);
      const Eigen::MatrixXf p = MaskedSoftmax(actor.Forward(b.x), b.mask, 1.0);
      Eigen::MatrixXf dv(1, v.cols());
      Eigen::MatrixXf dz = Eigen::MatrixXf::Zero(s.A, v.cols());
      for (Eigen::Index j = 0; j < v.cols(); ++j) {
        const int i = b.idx[j];
        const float err = v(0, j) - s.ret[i];  // eq. 6.14
        dv(0, j) = static_cast<float>(w[i] * err / b.wsum);
        loss += w[i] * err * err, wtot += w[i];
        // eq. 6.13: ascend log pi(a | s) (G - V); d log pi / dz = onehot - p.
        const float adv = -err;
        for (int a = 0; a < s.A; ++a) {
          if (b.mask(a, j) < 0.5f) continue;
          const float g = (a == s.action[i] ? 1.0f : 0.0f) - p(a, j);
          dz(a, j) = static_cast<float>(-w[i] * adv * g / b.wsum);
        }
      }
      critic.params().AdamStep(critic.Backward(dv), static_cast<float>(o.lr));
      actor.Forward(b.x);  // Backward uses the activations of the last Forward
      actor.params().AdamStep(actor.Backward(dz), static_cast<float>(o.lr));
    }
    local.epoch_loss.push_back(wtot > 0 ? loss / wtot : 0);
    if (progress && (e + 1) % 10 == 0) {
      progress(absl::StrFormat("acg: epoch %d/%d, critic error %.3f, ESS %.2f, %s", e + 1, o.epochs,
                               local.epoch_loss.back(), local.ess_share,
                               Eta(start, (e + 1.0) / o.epochs)));
    }
  }
  if (stats != nullptr) *stats = local;
  return actor.ToWeights(input);
}

std::vector<Rollout> RandomRollouts(const ObjectModel& m, const std::vector<BeliefTrack>& train,
                                    PolicyInput input, int per_frame, int length, double reward,
                                    uint64_t seed) {
  std::mt19937_64 rng(seed + 71);
  std::vector<Rollout> out;
  for (size_t t = 0; t < train.size(); ++t) {
    for (size_t f = 0; f < train[t].frames.size(); ++f) {
      for (int k = 0; k < per_frame; ++k) {
        SimState s;
        s.Start(&train[t], f);
        Rollout ro;
        ro.root_track = t;
        for (int step = 0; step < length; ++step) {
          const std::vector<bool> allowed = AllowedActions(m, s);
          std::vector<int> idx;
          for (size_t a = 0; a < allowed.size(); ++a)
            if (allowed[a]) idx.push_back(static_cast<int>(a));
          if (idx.empty()) break;
          const int a = idx[rng() % idx.size()];
          ro.inputs.push_back(StateFeatures(m, s, input));
          ro.actions.push_back(a);
          ro.targets.emplace_back();
          ro.behaviour.push_back(1.0f / static_cast<float>(idx.size()));
          s.Observe(ActionFrame(m, s, a));
          ro.rewards.push_back(static_cast<float>(s.Correct() ? reward : -reward));
        }
        if (!ro.actions.empty()) out.push_back(std::move(ro));
      }
    }
  }
  return out;
}

}  // namespace rubi::aor::learn
