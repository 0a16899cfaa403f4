// The guided policy-learning baselines of chapter 6 (section 6.5.2-6.5.3):
// guided neural fitted Q-learning (GNFQ) and guided actor-critic (ACG).
//
// Both learn from rollouts drawn by a behaviour policy pi' - the BTS-driven
// softmax(Q_BTS / T) of RunBts (learners.h), which is the guidance the
// dissertation describes - and weight every update by the importance of its
// rollout under the policy being learned, eq. 6.12:
//   w(tau) = prod_j pi_theta(a_j | s_j) / pi'(a_j | s_j).
// The product is taken in log space once per epoch, divided by the median
// rollout's, clipped at `max_weight` (a plain product over 5 steps spans
// orders of magnitude) and normalised over each minibatch (self-normalised
// importance sampling).
//
// Targets are n-step (eq. 6.11 applied along the rollout): with n at least
// the rollout length (the thesis uses 10-step rollouts; the rollouts here end
// with the episode budget) the target of step k is the discounted return
// G_k = sum_{j >= k} gamma^(j - k) r_j of the rest of the rollout.
//   GNFQ: Q_theta(s_k, a_k) regressed on G_k; pi_theta = softmax(Q / tau)
//         over the allowed actions.
//   ACG:  actor pi_theta = softmax over the allowed actions of an MLP's
//         logits, updated by eq. 6.13 with the advantage G_k - V_psi(s_k);
//         critic V_psi by eq. 6.14.
// Inputs are the rollouts' features; for the context inputs
// (kPosteriorContext, kRankedContext) the allowed-action mask is their tail.
// Both results are QNetworkWeights on that input, so rubid serves them as
// Q-network policies (argmax over the allowed actions; for ACG the actor's
// logits, i.e. its most probable action).
//
// With `guided = false` the same code runs with every weight 1 (the plain
// n-step NFQ / actor-critic updates on the same rollouts), for ablations.
#ifndef RUBI_MODELS_AOR_LEARN_GUIDED_H_
#define RUBI_MODELS_AOR_LEARN_GUIDED_H_

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "models/aor/object_model.h"
#include "models/aor/tracks.h"
#include "models/aor_learn/learners.h"

namespace rubi::aor::learn {

struct GuidedOptions {
  int hidden = 64;  // two ReLU layers
  int epochs = 30;
  int batch = 256;     // rollout steps per update
  double gamma = 0.7;  // the BTS discount
  double lr = 1e-3;    // Adam
  double tau = 2.0;    // GNFQ's pi_theta = softmax(Q / tau) (Q in reward units)
  double max_weight = 10.0;
  bool guided = true;
  uint64_t seed = 1;
};

struct GuidedStats {
  std::vector<double> epoch_loss;  // weighted squared TD error (GNFQ) or critic loss (ACG)
  // Effective sample size of the last epoch's normalised importance weights,
  // as a share of the steps (1: uniform weights).
  double ess_share = 1;
};

// Errors: no rollouts, rollouts without rewards / behaviour probabilities
// (not from RunBts or RandomRollouts), inconsistent feature sizes.
absl::StatusOr<QNetworkWeights> TrainGnfq(const std::vector<Rollout>& rollouts, int num_actions,
                                          PolicyInput input, const GuidedOptions& o,
                                          const Progress& progress = {},
                                          GuidedStats* stats = nullptr);
absl::StatusOr<QNetworkWeights> TrainGuidedActorCritic(const std::vector<Rollout>& rollouts,
                                                       int num_actions, PolicyInput input,
                                                       const GuidedOptions& o,
                                                       const Progress& progress = {},
                                                       GuidedStats* stats = nullptr);

// Rollouts of the uniform random policy over allowed actions (behaviour
// probability 1 / allowed), `per_frame` from every training frame, each
// `length` actions long at most: the unguided data of tests and ablations.
std::vector<Rollout> RandomRollouts(const ObjectModel& m, const std::vector<BeliefTrack>& train,
                                    PolicyInput input, int per_frame, int length, double reward,
                                    uint64_t seed);

}  // namespace rubi::aor::learn

#endif  // RUBI_MODELS_AOR_LEARN_GUIDED_H_
