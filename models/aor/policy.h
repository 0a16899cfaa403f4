// Wrist-action policies. A Policy instance belongs to one episode and may keep
// memory between steps (an LSTM's hidden state, a random generator, the
// sequential sweep's direction).
//
// Built in: "random" (uniform over allowed actions), "sequential" (keep
// turning one way by the smallest step; reverse at the end of the range; for
// absolute actions visit positions in order), "infogain" (greedy expected
// information gain under the model's per-angle observation model:
// IG(a) = H(b) - sum_p P(p | a, b) H(b'_p), P(p | a, b) = sum_c b(c) P(p | c,
// bin(target(a)))). Learned, from the model file: Q-network ("dql" by
// convention; argmax Q) and LSTM ("lstm*"; argmax of its softmax).
//
// Every policy chooses among the actions the episode allows (non-repeated
// visits masks the others); at least one is allowed when it is called.
#ifndef RUBI_MODELS_AOR_POLICY_H_
#define RUBI_MODELS_AOR_POLICY_H_

#include <cstdint>
#include <memory>
#include <span>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "models/aor/belief.h"
#include "models/aor/object_model.h"

namespace rubi::aor {

struct PolicyContext {
  const ObjectModel* model = nullptr;
  Arm arm = Arm::kRight;
  double current_angle = 0.0;
  std::span<const double> posterior;  // fused posterior over labels
  BeliefState* belief = nullptr;      // for learned policies' features
  std::span<const bool> allowed;      // one per action, at least one true
  int step = 0;                       // observations so far (0 before the first)
};

class Policy {
 public:
  virtual ~Policy() = default;
  virtual int SelectAction(const PolicyContext& ctx) = 0;
  // True when the policy can choose before any observation (from the prior).
  virtual bool ActsOnPrior() const = 0;
  virtual size_t MemoryBytes() const = 0;
};

// InvalidArgument (listing the valid names) for a name the model does not
// offer; FailedPrecondition for "infogain" on an arm without an observation
// model.
absl::StatusOr<std::unique_ptr<Policy>> MakePolicy(const ObjectModel& model, Arm arm,
                                                   std::string_view name, uint64_t seed);

// Features for PolicyInput::kPosteriorContext, C + 1 + A floats: per label
// 1 + log(max(p, 1e-4)) / log(1e4) (1e-4 -> 0, 1 -> 1: a peaked posterior
// still shows its runner-up labels, which the raw posterior rounds to 0), the
// wrist angle scaled to [0, 1] over the arm's range, and 1 / 0 per allowed /
// masked action. `ranked`: the log-scaled posterior sorted in decreasing
// order (PolicyInput::kRankedContext). The trainer (models/aor_learn) calls
// this same function.
void PosteriorContextFeatures(const PolicyContext& ctx, bool ranked, std::vector<float>* out);

// Shannon entropy in nats.
double Entropy(std::span<const double> p);
// Expected information gain of each action (for tests and diagnostics).
std::vector<double> InformationGains(const ObjectModel& model, Arm arm, double current_angle,
                                     std::span<const double> posterior);

// SplitMix64: 8 bytes of state per episode, which matters at 10^4 episodes
// (std::mt19937_64 would be 2.5 KB each).
class SplitMix64 {
 public:
  explicit SplitMix64(uint64_t seed) : state_(seed) {}
  uint64_t Next();
  // Uniform in [0, n).
  uint64_t Below(uint64_t n);

 private:
  uint64_t state_;
};

}  // namespace rubi::aor

#endif  // RUBI_MODELS_AOR_POLICY_H_
