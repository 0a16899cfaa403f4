// Belief state: how an episode fuses the per-view beliefs it observes.
//
// NaiveBayesBelief (eq. 4.1 / 5.4): log b_t = sum_i log max(B_i, floor),
// normalised (log ratios to the top label floored at kNaiveBayesLogRatioFloor).
// Repeated views count again; the non-repeated-visits option of
// the episode is the remedy the dissertation uses.
//
// DirichletBelief (eq. 5.5-5.9): for every (object o, slot s) pair it keeps
// L[o][s] = sum over views i taken in slot s of log Dir(B_i; alpha_{o,s})
// (eq. 5.8). The label posterior is P(o) ~ exp(sum_s L[o][s]): every view's
// evidence counted once under the Dirichlet of the action that produced it.
// Policy features (eq. 5.9) are the normalised posterior over all (o, s)
// pairs followed by the latest view belief.
//
// View beliefs passed in must already be validated: length C, finite,
// non-negative, summing to 1 (see ValidateViewBelief). Not thread-safe; an
// episode owns one and serialises access.
#ifndef RUBI_MODELS_AOR_BELIEF_H_
#define RUBI_MODELS_AOR_BELIEF_H_

#include <memory>
#include <span>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "models/aor/object_model.h"

namespace rubi::aor {

enum class BeliefUpdateKind { kNaiveBayes, kDirichlet };
const char* BeliefUpdateName(BeliefUpdateKind kind);  // "naive_bayes" / "dirichlet"

// Per-view probabilities below this are raised to it before taking logs, so
// one confident wrong view cannot zero a label for the rest of the episode.
inline constexpr double kDefaultProbabilityFloor = 1e-4;

// Naive Bayes keeps every label's log posterior within this many nats of the
// top label's: no label is ruled out for good (a mislabelled early view can be
// outvoted), and exp() stays in float's normal range (no denormal slow path).
inline constexpr double kNaiveBayesLogRatioFloor = -80.0;

// Checks a raw view belief from the network and writes its normalised copy to
// `out`. Rejects (InvalidArgument, naming the entry) a wrong length, NaN,
// +-Inf, negative entries and an all-zero vector; any positive scale is
// accepted and normalised.
absl::Status ValidateViewBelief(std::span<const float> raw, int num_labels,
                                std::vector<float>* out);

class BeliefState {
 public:
  virtual ~BeliefState() = default;
  // Fuses a validated view belief taken in action slot `slot` (0 = first
  // view, a + 1 = after action a).
  virtual void Update(std::span<const float> view_belief, int slot) = 0;
  // Posterior over labels, sums to 1. Uniform before the first update.
  virtual std::span<const double> Posterior() const = 0;
  // Input for learned policies whose PolicyInput is kDirichletState; for naive
  // Bayes this is the posterior (as float).
  virtual std::span<const float> PolicyFeatures(PolicyInput input) = 0;
  virtual size_t MemoryBytes() const = 0;
};

std::unique_ptr<BeliefState> MakeNaiveBayesBelief(int num_labels,
                                                  double floor = kDefaultProbabilityFloor);
// `params` must outlive the belief (it lives in the shared ObjectModel).
std::unique_ptr<BeliefState> MakeDirichletBelief(const DirichletParams& params,
                                                 double floor = kDefaultProbabilityFloor);

// log Dir(b; alpha) with b floored at `floor` and renormalised. Exposed for
// tests and for the trainer.
double DirichletLogDensity(std::span<const double> alpha, double log_norm,
                           std::span<const float> belief, double floor = kDefaultProbabilityFloor);

// Maximum-likelihood Dirichlet fit of `beliefs` (each of length C), by
// gradient ascent on log alpha (eq. 5.11; optimising log alpha keeps alpha
// positive). `init` seeds the optimisation (e.g. 1.0 everywhere).
std::vector<double> FitDirichlet(const std::vector<std::vector<float>>& beliefs,
                                 std::vector<double> init, int iterations = 200,
                                 double floor = kDefaultProbabilityFloor);

}  // namespace rubi::aor

#endif  // RUBI_MODELS_AOR_BELIEF_H_
