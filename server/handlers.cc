#include "server/handlers.h"

#include <sys/random.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <optional>
#include <span>
#include <vector>

#include "absl/container/inlined_vector.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "server/image_decode.h"
#include "server/limits.h"
#include "server/request_limits.h"

namespace rubi::server {
namespace {

uint64_t RandomSeed() {
  uint64_t seed = 0;
  // A short read only costs seed quality, never correctness.
  if (getrandom(&seed, sizeof(seed), 0) != sizeof(seed)) seed ^= absl::ToUnixNanos(absl::Now());
  return seed;
}

absl::StatusOr<aor::Arm> ArmFromProto(v1::Arm arm) {
  switch (arm) {
    case v1::ARM_LEFT:
      return aor::Arm::kLeft;
    case v1::ARM_RIGHT:
      return aor::Arm::kRight;
    default:
      break;
  }
  std::string got = v1::Arm_IsValid(arm) ? v1::Arm_Name(arm) : absl::StrCat(static_cast<int>(arm));
  return absl::InvalidArgumentError(
      absl::StrFormat("arm must be ARM_LEFT or ARM_RIGHT (got %s)", got));
}

v1::Arm ArmToProto(aor::Arm arm) { return arm == aor::Arm::kLeft ? v1::ARM_LEFT : v1::ARM_RIGHT; }

absl::StatusOr<aor::BeliefUpdateKind> BeliefUpdateFromProto(v1::BeliefUpdate update) {
  switch (update) {
    case v1::BELIEF_UPDATE_UNSPECIFIED:
    case v1::BELIEF_UPDATE_NAIVE_BAYES:
      return aor::BeliefUpdateKind::kNaiveBayes;
    case v1::BELIEF_UPDATE_DIRICHLET:
      return aor::BeliefUpdateKind::kDirichlet;
    default:
      break;
  }
  return absl::InvalidArgumentError(absl::StrFormat(
      "belief_update %d is not one of BELIEF_UPDATE_NAIVE_BAYES, BELIEF_UPDATE_DIRICHLET",
      static_cast<int>(update)));
}

v1::BeliefUpdate BeliefUpdateToProto(aor::BeliefUpdateKind kind) {
  return kind == aor::BeliefUpdateKind::kDirichlet ? v1::BELIEF_UPDATE_DIRICHLET
                                                   : v1::BELIEF_UPDATE_NAIVE_BAYES;
}

v1::DoneReason DoneReasonToProto(aor::DoneReason reason) {
  switch (reason) {
    case aor::DoneReason::kBudget:
      return v1::DONE_REASON_BUDGET;
    case aor::DoneReason::kConfident:
      return v1::DONE_REASON_CONFIDENT;
    case aor::DoneReason::kExhausted:
      return v1::DONE_REASON_EXHAUSTED;
    case aor::DoneReason::kNotDone:
      break;
  }
  return v1::DONE_REASON_UNSPECIFIED;
}

void ActionToProto(const aor::ActionChoice& a, v1::Action* out) {
  out->set_index(static_cast<uint32_t>(a.index));
  out->set_offset(a.offset);
  out->set_target_angle(a.target_angle);
}

// The object box in whole pixels: it must lie inside the image (a box that
// only partly overlaps it is a client bug, not something to crop silently).
absl::StatusOr<std::optional<cv::Rect>> BoxFromProto(const v1::ImageObservation& obs,
                                                     const cv::Mat& image) {
  if (!obs.has_bbox()) return std::optional<cv::Rect>();
  const v1::Box& b = obs.bbox();
  if (!std::isfinite(b.x()) || !std::isfinite(b.y()) || !std::isfinite(b.width()) ||
      !std::isfinite(b.height())) {
    return absl::InvalidArgumentError(
        absl::StrFormat("image.bbox (x=%g, y=%g, width=%g, height=%g) must be finite", b.x(), b.y(),
                        b.width(), b.height()));
  }
  if (b.width() < 4 || b.height() < 4) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "image.bbox is %gx%g pixels; width and height must be >= 4", b.width(), b.height()));
  }
  if (b.x() < 0 || b.y() < 0 || b.x() + b.width() > image.cols || b.y() + b.height() > image.rows) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "image.bbox (x=%g, y=%g, width=%g, height=%g) is not inside the %dx%d image", b.x(), b.y(),
        b.width(), b.height(), image.cols, image.rows));
  }
  const int x0 = static_cast<int>(std::floor(b.x()));
  const int y0 = static_cast<int>(std::floor(b.y()));
  const int x1 = static_cast<int>(std::ceil(b.x() + b.width()));
  const int y1 = static_cast<int>(std::ceil(b.y() + b.height()));
  return std::optional<cv::Rect>(cv::Rect(x0, y0, x1 - x0, y1 - y0));
}

}  // namespace

Handlers::Handlers(const ModelRegistry* models, EpisodeStore* store, Metrics* metrics,
                   const Clock* clock, int default_max_steps, int64_t max_image_pixels)
    : models_(models),
      store_(store),
      metrics_(metrics),
      clock_(clock),
      default_max_steps_(default_max_steps),
      max_image_pixels_(max_image_pixels) {}

absl::Status Handlers::StartEpisode(const v1::StartEpisodeRequest& req, Access binding,
                                    v1::StartEpisodeResponse* resp, std::string_view owner) {
  if (absl::Status s = CheckRequestLimits(req); !s.ok()) return s;
  auto arm = ArmFromProto(req.arm());
  if (!arm.ok()) return arm.status();
  if (models_->models().empty()) return ModelRegistry::NoModels();
  if (req.model().empty()) {
    return absl::InvalidArgumentError(
        absl::StrFormat("model is required; available models: %s", models_->NameList()));
  }
  auto model = models_->Find(req.model());
  if (!model.ok()) return model.status();
  auto belief_update = BeliefUpdateFromProto(req.belief_update());
  if (!belief_update.ok()) return belief_update.status();
  if (req.max_steps() > static_cast<uint32_t>(aor::kMaxStepsLimit)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("max_steps %d is out of range 1..%d (0 takes the default, %d)",
                        req.max_steps(), aor::kMaxStepsLimit, default_max_steps_));
  }

  // Value checks (ranges, angles, policy names) belong to aor::Episode; this
  // layer checks what only the wire can get wrong (enums, presence, ids).
  aor::EpisodeOptions options;
  options.arm = *arm;
  options.policy = req.policy();
  options.belief_update = *belief_update;
  options.max_steps = req.max_steps() == 0 ? default_max_steps_ : static_cast<int>(req.max_steps());
  options.confidence_stop = req.confidence_stop();
  options.seed = req.has_seed() ? req.seed() : RandomSeed();
  options.non_repeated_visits = req.has_non_repeated_visits() ? req.non_repeated_visits() : true;
  if (req.has_initial_wrist_angle()) options.initial_angle = req.initial_wrist_angle();

  auto episode = aor::Episode::Create(*model, options);
  if (!episode.ok()) return episode.status();
  const aor::Episode& ep = **episode;
  std::string policy = ep.policy_name();
  std::optional<aor::ActionChoice> first_action = ep.first_action();

  auto id = store_->Insert(*std::move(episode), binding, owner);
  if (!id.ok()) return id.status();

  const aor::AngleRange& range = (*model)->arm_range[static_cast<int>(*arm)];
  resp->set_episode_id(*id);
  resp->set_num_labels(static_cast<uint32_t>((*model)->num_labels()));
  if (first_action) ActionToProto(*first_action, resp->mutable_first_action());
  resp->set_policy(policy);
  resp->set_belief_update(BeliefUpdateToProto(options.belief_update));
  resp->set_max_steps(static_cast<uint32_t>(options.max_steps));
  resp->set_min_angle(range.min_angle);
  resp->set_max_angle(range.max_angle);
  // Unary: idle time between requests; a stream-bound episode ends with its
  // stream, which ends after the same time without a message
  // (server/episode_stream.h).
  resp->set_idle_timeout_seconds(absl::ToDoubleSeconds(store_->idle_timeout()));
  return absl::OkStatus();
}

absl::Status Handlers::Observe(const v1::ObserveRequest& req, std::string_view episode_id,
                               Access access, v1::ObserveResponse* resp) {
  if (absl::Status s = CheckRequestLimits(req); !s.ok()) return s;
  if (absl::Status s = CheckId(episode_id, "episode_id"); !s.ok()) return s;
  auto lease = store_->Acquire(episode_id, access);
  if (!lease.ok()) return lease.status();
  aor::Episode& episode = lease->episode();
  const aor::ObjectModel& model = episode.model();

  std::vector<float> image_belief;
  std::span<const float> belief;
  switch (req.observation_case()) {
    case v1::ObserveRequest::kBelief:
      belief = std::span<const float>(req.belief().probabilities().data(),
                                      req.belief().probabilities().size());
      break;
    case v1::ObserveRequest::kImage: {
      const aor::learn::ObservationModelRuntime* classifier = models_->ImageModel(model.name);
      if (classifier == nullptr) {
        return absl::FailedPreconditionError(absl::StrFormat(
            "model %s has no image classifier; send belief observations", model.name));
      }
      const v1::ImageObservation& obs = req.image();
      auto image = DecodeImage(obs.image(), max_image_pixels_, "image.image");
      if (!image.ok()) return image.status();
      auto box = BoxFromProto(obs, *image);
      if (!box.ok()) return box.status();
      auto b = classifier->BeliefFromImage(*image, *box);
      if (!b.ok()) {
        return absl::Status(b.status().code(), absl::StrCat("image: ", b.status().message()));
      }
      image_belief = *std::move(b);
      belief = image_belief;
      break;
    }
    default:
      return absl::InvalidArgumentError(absl::StrFormat(
          "observation is required: set belief.probabilities (%d entries, one per label) or "
          "image (an ImageObservation; GetModelInfo's accepts_images says which models take it)",
          model.num_labels()));
  }
  auto result = episode.Observe(req.wrist_angle(), belief, static_cast<int>(req.step()));
  if (!result.ok()) return result.status();
  metrics_->Observation(episode.options().belief_update);

  std::span<const double> posterior = episode.posterior();
  const size_t n = posterior.size();
  size_t k = req.top_k() == 0 ? kDefaultTopK : req.top_k();
  k = std::min(k, n);
  // Top k by insertion into a k-long list: k is small (default 5), so this is
  // a single pass with no allocation; ties go to the lower index, matching the
  // predicted label.
  absl::InlinedVector<uint32_t, kDefaultTopK> top;
  for (uint32_t c = 0; c < n; ++c) {
    if (top.size() == k && posterior[c] <= posterior[top.back()]) continue;
    if (top.size() < k) top.push_back(c);
    size_t i = top.size() - 1;
    for (; i > 0 && posterior[top[i - 1]] < posterior[c]; --i) top[i] = top[i - 1];
    top[i] = c;
  }
  for (uint32_t c : top) {
    v1::LabelProbability* entry = resp->add_top();
    entry->set_label_index(c);
    entry->set_label(model.labels[c]);
    entry->set_probability(posterior[c]);
  }
  resp->set_step(static_cast<uint32_t>(result->step));
  resp->set_predicted_label_index(static_cast<uint32_t>(result->predicted_label));
  resp->set_predicted_label(model.labels[result->predicted_label]);
  resp->set_confidence(result->confidence);
  if (result->next_action && !result->done) {
    ActionToProto(*result->next_action, resp->mutable_next_action());
  }
  resp->set_done(result->done);
  resp->set_done_reason(DoneReasonToProto(result->done_reason));
  if (req.include_posterior()) {
    resp->mutable_posterior()->Reserve(static_cast<int>(n));
    for (double p : posterior) resp->add_posterior(static_cast<float>(p));
  }
  return absl::OkStatus();
}

absl::Status Handlers::EndEpisode(std::string_view episode_id, Access access, EndReason reason,
                                  v1::EndEpisodeResponse* resp) {
  if (absl::Status s = CheckId(episode_id, "episode_id"); !s.ok()) return s;
  auto lease = store_->Acquire(episode_id, access);
  if (!lease.ok()) return lease.status();
  absl::Time started = lease->started();
  std::unique_ptr<aor::Episode> episode = store_->Close(*std::move(lease), reason);
  if (resp == nullptr) return absl::OkStatus();

  aor::EpisodeSummary s = episode->Summary();
  v1::EpisodeSummary* out = resp->mutable_summary();
  out->set_steps(static_cast<uint32_t>(s.steps));
  for (double a : s.visited_angles) out->add_visited_angles(a);
  for (int a : s.actions) out->add_actions(static_cast<uint32_t>(a));
  out->set_final_label_index(static_cast<uint32_t>(s.final_label));
  if (s.final_label >= 0 && s.final_label < episode->model().num_labels()) {
    out->set_final_label(episode->model().labels[s.final_label]);
  }
  out->set_final_confidence(s.final_confidence);
  out->set_done(s.done);
  out->set_done_reason(DoneReasonToProto(s.done_reason));
  out->set_duration_seconds(absl::ToDoubleSeconds(clock_->Now() - started));
  return absl::OkStatus();
}

absl::Status Handlers::GetModelInfo(const v1::GetModelInfoRequest& req,
                                    v1::GetModelInfoResponse* resp) {
  if (absl::Status s = CheckRequestLimits(req); !s.ok()) return s;
  std::vector<std::shared_ptr<const aor::ObjectModel>> selected;
  if (req.model().empty()) {
    selected = models_->models();
  } else {
    auto model = models_->Find(req.model());
    if (!model.ok()) return model.status();
    selected.push_back(*model);
  }
  for (const auto& m : selected) {
    v1::ModelInfo* info = resp->add_models();
    info->set_name(m->name);
    info->set_description(m->description);
    info->set_num_labels(static_cast<uint32_t>(m->num_labels()));
    for (const auto& label : m->labels) info->add_labels(label);
    info->set_action_kind(m->actions.kind == aor::ActionKind::kRelative ? "relative" : "absolute");
    for (double v : m->actions.values) info->add_action_values(v);
    bool has_observation_model = false;
    for (aor::Arm arm : {aor::Arm::kLeft, aor::Arm::kRight}) {
      v1::ArmRange* r = info->add_arms();
      r->set_arm(ArmToProto(arm));
      r->set_min_angle(m->arm_range[static_cast<int>(arm)].min_angle);
      r->set_max_angle(m->arm_range[static_cast<int>(arm)].max_angle);
      has_observation_model |= m->observation[static_cast<int>(arm)].has_value();
    }
    for (const auto& p : m->PolicyNames()) info->add_policies(p);
    info->set_default_policy(m->default_policy);
    info->set_has_dirichlet(m->dirichlet.has_value());
    info->set_has_observation_model(has_observation_model);
    info->set_angle_tolerance(m->angle_tolerance);
    info->set_provenance(m->provenance);
    info->set_accepts_images(models_->ImageModel(m->name) != nullptr);
  }
  return absl::OkStatus();
}

}  // namespace rubi::server
