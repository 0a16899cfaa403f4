// Episode: one active-recognition inspection of one object, with no knowledge
// of gRPC. Holds the fused belief, the visited angles and actions, and the
// policy's memory. The server's episode store owns episodes and serialises
// calls on each one; an Episode itself is not thread-safe.
//
// Step semantics: step = number of observations applied. The episode is done
// after max_steps observations, when the top posterior reaches
// confidence_stop, or when non-repeated visits leaves no allowed action.
// Observe after done is FailedPrecondition.
#ifndef RUBI_MODELS_AOR_EPISODE_H_
#define RUBI_MODELS_AOR_EPISODE_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "models/aor/belief.h"
#include "models/aor/object_model.h"
#include "models/aor/policy.h"

namespace rubi::aor {

inline constexpr int kMaxStepsLimit = 1000;
inline constexpr int kDefaultMaxSteps = 6;

struct EpisodeOptions {
  Arm arm = Arm::kRight;
  std::string policy;  // empty: the model's default
  BeliefUpdateKind belief_update = BeliefUpdateKind::kNaiveBayes;
  int max_steps = kDefaultMaxSteps;  // 1..kMaxStepsLimit
  double confidence_stop = 0.0;      // 0 disables; else in (0, 1]
  uint64_t seed = 0;
  bool non_repeated_visits = true;
  std::optional<double> initial_angle;
};

struct ActionChoice {
  int index = 0;
  double offset = 0.0;        // target - current
  double target_angle = 0.0;  // within the arm's range
};

enum class DoneReason { kNotDone, kBudget, kConfident, kExhausted };

struct StepResult {
  int step = 0;
  int predicted_label = 0;
  double confidence = 0.0;
  std::optional<ActionChoice> next_action;
  bool done = false;
  DoneReason done_reason = DoneReason::kNotDone;
};

struct EpisodeSummary {
  int steps = 0;
  std::vector<double> visited_angles;
  std::vector<int> actions;  // the slot-0-less action per view after the first
  int final_label = 0;
  double final_confidence = 0.0;
  bool done = false;
  DoneReason done_reason = DoneReason::kNotDone;
};

class Episode {
 public:
  // InvalidArgument for out-of-bounds options (message names the option);
  // FailedPrecondition for a Dirichlet update on a model without Dirichlet
  // parameters; policy errors as MakePolicy.
  static absl::StatusOr<std::unique_ptr<Episode>> Create(std::shared_ptr<const ObjectModel> model,
                                                         const EpisodeOptions& options);

  // Action to take before the first observation (policies that act on the
  // prior, when the initial angle is known).
  const std::optional<ActionChoice>& first_action() const { return first_action_; }

  // Validates and applies one view belief taken at `wrist_angle`.
  // `expected_step` 0 skips the order check; otherwise it must be step() + 1
  // (else Aborted). Nothing changes when an error is returned.
  absl::StatusOr<StepResult> Observe(double wrist_angle, std::span<const float> view_belief,
                                     int expected_step = 0);

  std::span<const double> posterior() const { return belief_->Posterior(); }
  int step() const { return step_; }
  bool done() const { return done_reason_ != DoneReason::kNotDone; }
  const ObjectModel& model() const { return *model_; }
  const EpisodeOptions& options() const { return options_; }
  const std::string& policy_name() const { return policy_name_; }
  EpisodeSummary Summary() const;
  // Heap bytes held by this episode (not the shared model).
  size_t MemoryBytes() const;

 private:
  Episode() = default;
  std::optional<ActionChoice> ChooseAction(double current_angle, bool* exhausted);

  std::shared_ptr<const ObjectModel> model_;
  EpisodeOptions options_;
  std::string policy_name_;
  std::unique_ptr<BeliefState> belief_;
  std::unique_ptr<Policy> policy_;
  std::vector<double> visited_;
  std::vector<int> actions_;
  std::optional<ActionChoice> first_action_;
  std::optional<double> last_angle_;
  std::vector<float> scratch_;  // normalised view belief
  int step_ = 0;
  DoneReason done_reason_ = DoneReason::kNotDone;
};

const char* DoneReasonName(DoneReason reason);

}  // namespace rubi::aor

#endif  // RUBI_MODELS_AOR_EPISODE_H_
