// Episode: validation first, mutation last, so a rejected observation leaves
// the episode exactly as it was.
#include "models/aor/episode.h"

#include <algorithm>
#include <cmath>

#include "absl/container/inlined_vector.h"
#include "absl/strings/str_cat.h"

namespace rubi::aor {
namespace {

int Argmax(std::span<const double> p) {
  return static_cast<int>(std::max_element(p.begin(), p.end()) - p.begin());
}

}  // namespace

const char* DoneReasonName(DoneReason reason) {
  switch (reason) {
    case DoneReason::kBudget:
      return "budget";
    case DoneReason::kConfident:
      return "confident";
    case DoneReason::kExhausted:
      return "exhausted";
    default:
      return "not_done";
  }
}

absl::StatusOr<std::unique_ptr<Episode>> Episode::Create(std::shared_ptr<const ObjectModel> model,
                                                         const EpisodeOptions& options) {
  if (model == nullptr) return absl::InvalidArgumentError("no object model given");
  const int arm = static_cast<int>(options.arm);
  if (arm < 0 || arm >= kNumArms) {
    return absl::InvalidArgumentError(absl::StrCat("arm ", arm, " is not left (0) or right (1)"));
  }
  if (options.max_steps < 1 || options.max_steps > kMaxStepsLimit) {
    return absl::InvalidArgumentError(absl::StrCat(
        "max_steps = ", options.max_steps, " is out of range; must be 1..", kMaxStepsLimit));
  }
  if (!(options.confidence_stop >= 0.0 && options.confidence_stop <= 1.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("confidence_stop = ", options.confidence_stop,
                     " must be in [0, 1] (0 disables the confidence stop)"));
  }
  const AngleRange& range = model->arm_range[arm];
  if (options.initial_angle.has_value() &&
      !range.Contains(*options.initial_angle, model->angle_tolerance)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "initial_angle = ", *options.initial_angle, " is outside the ", ArmName(options.arm),
        " arm's range [", range.min_angle, ", ", range.max_angle, "]"));
  }
  if (options.belief_update == BeliefUpdateKind::kDirichlet && !model->dirichlet.has_value()) {
    return absl::FailedPreconditionError(
        absl::StrCat("model '", model->name,
                     "' has no Dirichlet parameters; use naive_bayes or load a model trained with "
                     "them"));
  }
  const std::string policy_name = options.policy.empty() ? model->default_policy : options.policy;
  absl::StatusOr<std::unique_ptr<Policy>> policy =
      MakePolicy(*model, options.arm, policy_name, options.seed);
  if (!policy.ok()) return policy.status();
  if (auto it = model->learned_policies.find(policy_name); it != model->learned_policies.end()) {
    const LearnedPolicy& lp = it->second;
    const PolicyInput input =
        lp.kind == LearnedPolicy::Kind::kQNetwork ? lp.qnet->input : lp.lstm->input;
    if (input == PolicyInput::kDirichletState &&
        options.belief_update != BeliefUpdateKind::kDirichlet) {
      return absl::InvalidArgumentError(
          absl::StrCat("policy '", policy_name,
                       "' reads the Dirichlet belief state; use belief_update "
                       "dirichlet with it"));
    }
  }

  std::unique_ptr<Episode> ep(new Episode());
  ep->model_ = std::move(model);
  ep->options_ = options;
  ep->policy_name_ = policy_name;
  ep->policy_ = *std::move(policy);
  ep->belief_ = options.belief_update == BeliefUpdateKind::kDirichlet
                    ? MakeDirichletBelief(*ep->model_->dirichlet)
                    : MakeNaiveBayesBelief(ep->model_->num_labels());
  if (options.initial_angle.has_value() && ep->policy_->ActsOnPrior()) {
    bool exhausted = false;
    ep->first_action_ = ep->ChooseAction(range.Clamp(*options.initial_angle), &exhausted);
  }
  return ep;
}

std::optional<ActionChoice> Episode::ChooseAction(double current_angle, bool* exhausted) {
  const ObjectModel& m = *model_;
  const AngleRange& range = m.arm_range[static_cast<int>(options_.arm)];
  const size_t A = m.actions.size();
  // Action sets are small; keep the mask off the heap on the request path.
  absl::InlinedVector<bool, 16> allowed(A);
  size_t n_allowed = 0;
  for (size_t a = 0; a < A; ++a) {
    bool ok = true;
    if (options_.non_repeated_visits) {
      const double target = m.actions.TargetAngle(a, current_angle, range);
      for (double v : visited_) {
        if (std::abs(target - v) <= m.angle_tolerance) {
          ok = false;
          break;
        }
      }
    }
    allowed[a] = ok;
    n_allowed += ok;
  }
  *exhausted = n_allowed == 0;
  if (*exhausted) return std::nullopt;
  PolicyContext ctx;
  ctx.model = &m;
  ctx.arm = options_.arm;
  ctx.current_angle = current_angle;
  ctx.posterior = belief_->Posterior();
  ctx.belief = belief_.get();
  ctx.allowed = std::span<const bool>(allowed.data(), A);
  ctx.step = step_;
  const int a = policy_->SelectAction(ctx);
  ActionChoice choice;
  choice.index = a;
  choice.target_angle = m.actions.TargetAngle(a, current_angle, range);
  choice.offset = choice.target_angle - current_angle;
  return choice;
}

absl::StatusOr<StepResult> Episode::Observe(double wrist_angle, std::span<const float> view_belief,
                                            int expected_step) {
  if (done()) {
    return absl::FailedPreconditionError(
        absl::StrCat("episode finished after ", step_, " observations (",
                     DoneReasonName(done_reason_), "); start a new episode"));
  }
  if (expected_step != 0 && expected_step != step_ + 1) {
    return absl::AbortedError(
        absl::StrCat("episode is at step ", step_, "; this observation says step ", expected_step,
                     " but the next must be ", step_ + 1,
                     " (another client may be driving this episode, or a retry arrived late)"));
  }
  const AngleRange& range = model_->arm_range[static_cast<int>(options_.arm)];
  if (!std::isfinite(wrist_angle) || !range.Contains(wrist_angle, model_->angle_tolerance)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "wrist_angle = ", wrist_angle, " is outside the ", ArmName(options_.arm), " arm's range [",
        range.min_angle, ", ", range.max_angle, "] (tolerance ", model_->angle_tolerance, ")"));
  }
  absl::Status st = ValidateViewBelief(view_belief, model_->num_labels(), &scratch_);
  if (!st.ok()) return st;

  // From here on nothing can fail.
  const double angle = range.Clamp(wrist_angle);
  int slot = 0;
  if (last_angle_.has_value()) {
    slot = static_cast<int>(model_->actions.NearestAction(*last_angle_, angle, range)) + 1;
    actions_.push_back(slot - 1);
  }
  belief_->Update(scratch_, slot);
  visited_.push_back(angle);
  last_angle_ = angle;
  ++step_;

  StepResult r;
  r.step = step_;
  const std::span<const double> post = belief_->Posterior();
  r.predicted_label = Argmax(post);
  r.confidence = post[r.predicted_label];
  if (step_ >= options_.max_steps) {
    done_reason_ = DoneReason::kBudget;
  } else if (options_.confidence_stop > 0 && r.confidence >= options_.confidence_stop) {
    done_reason_ = DoneReason::kConfident;
  } else {
    bool exhausted = false;
    r.next_action = ChooseAction(angle, &exhausted);
    if (exhausted) done_reason_ = DoneReason::kExhausted;
  }
  r.done = done();
  r.done_reason = done_reason_;
  return r;
}

EpisodeSummary Episode::Summary() const {
  EpisodeSummary s;
  s.steps = step_;
  s.visited_angles = visited_;
  s.actions = actions_;
  const std::span<const double> post = belief_->Posterior();
  s.final_label = Argmax(post);
  s.final_confidence = post[s.final_label];
  s.done = done();
  s.done_reason = done_reason_;
  return s;
}

size_t Episode::MemoryBytes() const {
  return sizeof(*this) + belief_->MemoryBytes() + policy_->MemoryBytes() +
         visited_.capacity() * sizeof(double) + actions_.capacity() * sizeof(int) +
         scratch_.capacity() * sizeof(float) + policy_name_.capacity() + options_.policy.capacity();
}

}  // namespace rubi::aor
