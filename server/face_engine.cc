#include "server/face_engine.h"

#include <algorithm>
#include <chrono>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/synchronization/notification.h"
#include "server/image_decode.h"
#include "server/lifecycle_engine.h"
#include "server/limits.h"
#include "server/request_limits.h"
#include "spdlog/spdlog.h"

namespace rubi::server {
namespace {

// server/limits.h has the limits and their contract.
constexpr size_t kMaxIdLength = kMaxIdBytes;
constexpr size_t kMaxNameLength = kMaxNameBytes;
constexpr int kThumbnailSide = 64;

double MsSince(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count();
}

absl::Status CheckId(const std::string& value, const char* field, bool required) {
  if (required && value.empty()) {
    return absl::InvalidArgumentError(absl::StrFormat("%s is required", field));
  }
  if (value.size() > kMaxIdLength) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s is %d bytes long; the limit is %d", field, value.size(), kMaxIdLength));
  }
  return absl::OkStatus();
}

// A small JPEG of the face box, only when privacy.store_thumbnails is on.
std::string Thumbnail(const cv::Mat& bgr, const cv::Rect2f& box) {
  cv::Rect r = cv::Rect(box) & cv::Rect(0, 0, bgr.cols, bgr.rows);
  if (r.area() <= 0) return "";
  cv::Mat small;
  const double scale = static_cast<double>(kThumbnailSide) / std::max(r.width, r.height);
  cv::resize(bgr(r), small, cv::Size(), std::min(1.0, scale), std::min(1.0, scale), cv::INTER_AREA);
  std::vector<uchar> jpeg;
  cv::imencode(".jpg", small, jpeg, {cv::IMWRITE_JPEG_QUALITY, 80});
  return std::string(jpeg.begin(), jpeg.end());
}

}  // namespace

namespace engine_internal {

absl::StatusOr<std::string> RoleName(v1::Role role) {
  switch (role) {
    case v1::ROLE_TODDLER:
      return std::string("toddler");
    case v1::ROLE_ADULT:
      return std::string("adult");
    case v1::ROLE_TEACHER:
      return std::string("teacher");
    default:
      return absl::InvalidArgumentError(absl::StrFormat(
          "role %d is not one of ROLE_TODDLER, ROLE_ADULT, ROLE_TEACHER", static_cast<int>(role)));
  }
}

v1::Role RoleFromName(const std::string& name) {
  if (name == "toddler") return v1::ROLE_TODDLER;
  if (name == "adult") return v1::ROLE_ADULT;
  if (name == "teacher") return v1::ROLE_TEACHER;
  return v1::ROLE_UNSPECIFIED;
}

void ToProto(const PersonRecord& p, v1::Person* out) {
  out->set_person_id(PersonIdString(p.id));
  out->set_classroom_id(p.classroom);
  out->set_name(p.name);
  out->set_role(RoleFromName(p.role));
  out->set_num_images(static_cast<uint32_t>(p.num_features));
  const int64_t micros = absl::ToUnixMicros(p.enrolled_at);
  out->mutable_enrolled_at()->set_seconds(micros / 1000000);
  out->mutable_enrolled_at()->set_nanos(static_cast<int32_t>(micros % 1000000) * 1000);
}

}  // namespace engine_internal

using engine_internal::RoleName;
using engine_internal::ToProto;

FaceEngine::FaceEngine(std::unique_ptr<faces::FacePipeline> pipeline,
                       std::string unavailable_reason, Store* store, Metrics* metrics,
                       const Clock* clock, FaceEngineOptions options)
    : pipeline_(std::move(pipeline)),
      unavailable_reason_(std::move(unavailable_reason)),
      store_(store),
      metrics_(metrics),
      clock_(clock),
      options_(options) {
  UpdatePeopleGauge();
  // Switching faces.cluster_unknown off deletes what it kept: without the feature nothing may
  // hold those templates.
  store_->SetUnknownFaceRetention(options_.cluster_unknown ? options_.unknown_retention
                                                           : absl::ZeroDuration());
  auto purged = store_->PurgeUnknownFaces(options_.cluster_unknown
                                              ? clock_->Now() - options_.unknown_retention
                                              : absl::InfiniteFuture());
  if (!purged.ok()) {
    spdlog::error("cannot purge unknown-face descriptors: {}",
                  std::string(purged.status().message()));
  } else if (*purged > 0) {
    spdlog::info("purged {} unknown-face descriptor(s) ({})", *purged,
                 options_.cluster_unknown ? "older than faces.unknown_retention_days"
                                          : "faces.cluster_unknown is off");
  }
}

absl::Status FaceEngine::Available() const {
  if (pipeline_) return absl::OkStatus();
  return absl::FailedPreconditionError(unavailable_reason_);
}

std::string FaceEngine::PipelineName() const {
  return faces::IdentityPipelineName(pipeline_->config().identity);
}

void FaceEngine::UpdatePeopleGauge() {
  auto n = store_->CountPeople();
  if (n.ok()) metrics_->SetPeopleEnrolled(*n);
}

faces::FaceTracker* StreamTracks::ForCamera(const std::string& camera_id,
                                            absl::Time /*capture_time*/) {
  auto it = cameras_.find(camera_id);
  if (it == cameras_.end()) {
    if (static_cast<int>(cameras_.size()) >= kMaxTrackedCameras) {
      auto oldest = cameras_.begin();
      for (auto c = cameras_.begin(); c != cameras_.end(); ++c) {
        if (c->second.used < oldest->second.used) oldest = c;
      }
      cameras_.erase(oldest);
    }
    it = cameras_.emplace(camera_id, Camera{std::make_unique<faces::FaceTracker>(options_), 0})
             .first;
  }
  it->second.used = ++uses_;
  return it->second.tracker.get();
}

void FaceEngine::PinTrack(int64_t track_id, std::optional<int64_t> person) {
  absl::MutexLock lock(&mu_);
  if (pinned_tracks_.insert_or_assign(track_id, person).second) {
    pinned_order_.push_back(track_id);
    if (pinned_order_.size() > kMaxPinnedTracks) {
      pinned_tracks_.erase(pinned_order_.front());
      pinned_order_.pop_front();
    }
  }
}

std::optional<std::optional<int64_t>> FaceEngine::PinnedTrack(int64_t track_id) {
  absl::MutexLock lock(&mu_);
  auto it = pinned_tracks_.find(track_id);
  if (it == pinned_tracks_.end()) return std::nullopt;
  return it->second;
}

void FaceEngine::AnalyzeFrameAsync(const v1::Frame& frame, v1::FrameAnalysis* out, FrameDone done,
                                   FrameCall call, StreamTracks* tracks) {
  const auto start = std::chrono::steady_clock::now();
  out->set_sequence(frame.sequence());
  out->set_camera_id(frame.camera_id());
  Metrics* metrics = metrics_;
  auto finish = [metrics, start, out](absl::Status s) {
    const double total_ms = MsSince(start);
    out->mutable_timings()->set_total_ms(total_ms);
    metrics->FrameDone(FrameOutcomeOf(s.code()));
    if (s.ok()) metrics->Stage(FrameStage::kTotal, total_ms / 1000.0);
    return s;
  };
  if (absl::Status s = call.StillWanted(absl::Now(), "the frame was not analysed"); !s.ok()) {
    std::move(done)(finish(std::move(s)));
    return;
  }
  std::vector<SightingRecord> sightings;
  if (absl::Status s = DoAnalyze(frame, out, &sightings, tracks); !s.ok()) {
    std::move(done)(finish(std::move(s)));
    return;
  }
  if (absl::Status s = call.StillWanted(absl::Now() + kAnswerMargin,
                                        "the frame was analysed but its sightings were not stored");
      !s.ok()) {
    std::move(done)(finish(std::move(s)));
    return;
  }
  const auto stored = std::chrono::steady_clock::now();
  SightingWriter::Admit admit = nullptr;
  if (call.cancelled || call.deadline != absl::InfiniteFuture()) {
    admit = [call](absl::Time answer_by) {
      return call.StillWanted(answer_by + kAnswerMargin,
                              "the frame was analysed but its sightings were not stored");
    };
  }
  store_->AddSightingsAsync(
      std::move(sightings),
      [metrics, out, stored, finish,
       done = std::move(done)](absl::StatusOr<std::vector<int64_t>> ids) mutable {
        if (!ids.ok()) {
          std::move(done)(finish(ids.status()));
          return;
        }
        metrics->Stage(FrameStage::kStore, MsSince(stored) / 1000.0);
        for (size_t i = 0; i < ids->size(); ++i) {
          out->mutable_faces(static_cast<int>(i))->set_sighting_id(SightingIdString((*ids)[i]));
        }
        metrics->Faces(out->faces_size());
        std::move(done)(finish(absl::OkStatus()));
      },
      std::move(admit));
}

absl::Status FaceEngine::AnalyzeFrame(const v1::Frame& frame, v1::FrameAnalysis* out) {
  absl::Status result;
  absl::Notification finished;
  AnalyzeFrameAsync(frame, out, [&](absl::Status s) {
    result = std::move(s);
    finished.Notify();
  });
  finished.WaitForNotification();
  return result;
}

absl::Status CheckFrameScope(const Caller& caller, const v1::Frame& frame) {
  if (absl::Status s = caller.CheckClassroom(frame.classroom_id()); !s.ok()) return s;
  return caller.CheckRobot(frame.robot_id());
}

absl::Status FaceEngine::DoAnalyze(const v1::Frame& frame, v1::FrameAnalysis* out,
                                   std::vector<SightingRecord>* sightings_out,
                                   StreamTracks* tracks) {
  if (absl::Status s = CheckRequestLimits(frame); !s.ok()) return s;
  if (absl::Status s = Available(); !s.ok()) return s;
  if (absl::Status s = CheckId(frame.classroom_id(), "frame.classroom_id", true); !s.ok()) return s;
  for (auto [value, field] : {std::pair{&frame.camera_id(), "frame.camera_id"},
                              std::pair{&frame.robot_id(), "frame.robot_id"},
                              std::pair{&frame.activity_id(), "frame.activity_id"}}) {
    if (absl::Status s = CheckId(*value, field, false); !s.ok()) return s;
  }
  if (!frame.activity_id().empty()) {
    // A frame may name only an activity of its own classroom.
    auto id = ParseActivityId(frame.activity_id(), "frame.activity_id");
    if (!id.ok()) return id.status();
    auto activity = store_->GetActivity(*id);
    if (!activity.ok()) return activity.status();
    if (activity->classroom != frame.classroom_id()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("frame.activity_id %s is not an activity of classroom %s",
                          frame.activity_id(), frame.classroom_id()));
    }
  }
  const absl::Time now = clock_->Now();
  absl::Time capture = now;
  if (frame.has_capture_time()) {
    capture = absl::FromUnixSeconds(frame.capture_time().seconds()) +
              absl::Nanoseconds(frame.capture_time().nanos());
    const absl::Duration skew = capture - now;
    if (absl::AbsDuration(skew) > options_.max_clock_skew) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "frame.capture_time %s is %.0f s %s the daemon's clock (%s); the limit is "
          "faces.max_clock_skew_seconds = %.0f; check the robot's clock (NTP)",
          absl::FormatTime(absl::RFC3339_sec, capture, absl::UTCTimeZone()),
          absl::ToDoubleSeconds(absl::AbsDuration(skew)),
          skew > absl::ZeroDuration() ? "ahead of" : "behind",
          absl::FormatTime(absl::RFC3339_sec, now, absl::UTCTimeZone()),
          absl::ToDoubleSeconds(options_.max_clock_skew)));
    }
  }

  auto t = std::chrono::steady_clock::now();
  uint32_t orientation = 1;
  auto bgr = DecodeImage(frame.image(), options_.max_pixels, "frame.image", &orientation);
  if (!bgr.ok()) return bgr.status();
  out->set_exif_orientation(orientation);
  const double decode_ms = MsSince(t);
  metrics_->Stage(FrameStage::kDecode, decode_ms / 1000.0);
  out->set_width(static_cast<uint32_t>(bgr->cols));
  out->set_height(static_cast<uint32_t>(bgr->rows));

  std::shared_ptr<const faces::IdentityClassifier> classifier = Classifier(frame.classroom_id());
  // Tracks: associate after the landmarks, skip the descriptor of confident tracks, then decide
  // each face's identity from its track's evidence (models/faces/tracker.h).
  faces::FaceTracker* tracker = tracks ? tracks->ForCamera(frame.camera_id(), capture) : nullptr;
  std::vector<faces::FaceTracker::Assignment> assignments;
  faces::AnalyzeOptions analyze;
  if (tracker) {
    analyze.skip_identity = [&](const std::vector<faces::AnalyzedFace>& found) {
      assignments = tracker->Associate(capture, found);
      std::vector<bool> skip;
      skip.reserve(assignments.size());
      for (const auto& a : assignments) {
        if (a.track_id != 0 && !a.new_track) {
          if (auto pin = PinnedTrack(static_cast<int64_t>(a.track_id)); pin) {
            tracker->Pin(a.track_id, *pin ? PersonIdString(**pin) : std::string());
          }
        }
        skip.push_back(a.skip_identity);
      }
      return skip;
    };
  }
  auto result = pipeline_->Analyze(*bgr, classifier.get(), analyze);
  if (!result.ok()) return result.status();
  std::vector<faces::FaceTracker::Decision> decisions;
  if (tracker) decisions = tracker->Observe(assignments, result->faces);

  v1::StageTimings* timings = out->mutable_timings();
  timings->set_decode_ms(decode_ms);
  timings->set_detect_ms(result->times.detect_ms);
  timings->set_landmarks_ms(result->times.landmarks_ms);
  timings->set_identity_ms(result->times.identity_ms);
  timings->set_expression_ms(result->times.expression_ms);
  timings->set_age_gender_ms(result->times.age_gender_ms);
  metrics_->Stage(FrameStage::kDetect, result->times.detect_ms / 1000.0);
  metrics_->Stage(FrameStage::kLandmarks, result->times.landmarks_ms / 1000.0);
  metrics_->Stage(FrameStage::kIdentity, result->times.identity_ms / 1000.0);
  metrics_->Stage(FrameStage::kExpression, result->times.expression_ms / 1000.0);

  std::vector<SightingRecord> sightings;
  sightings.reserve(result->faces.size());
  const std::string pipeline = PipelineName();
  std::vector<std::pair<int64_t, std::optional<int64_t>>> relabel_tracks;
  for (size_t i = 0; i < result->faces.size(); ++i) {
    const faces::AnalyzedFace& f = result->faces[i];
    const faces::FaceTracker::Decision* decision =
        i < decisions.size() && decisions[i].track_id != 0 ? &decisions[i] : nullptr;
    const std::optional<faces::IdentityResult>& identity =
        decision ? decision->identity : f.identity;
    v1::FaceAnalysis* fa = out->add_faces();
    const cv::Rect2f& b = f.detection.box;
    fa->mutable_box()->set_x(b.x);
    fa->mutable_box()->set_y(b.y);
    fa->mutable_box()->set_width(b.width);
    fa->mutable_box()->set_height(b.height);
    fa->set_detection_score(f.detection.score);
    for (const cv::Point2f& p : f.landmarks) {
      v1::Point* pt = fa->add_landmarks();
      pt->set_x(p.x);
      pt->set_y(p.y);
    }
    SightingRecord rec;
    v1::Identity* id = fa->mutable_identity();
    if (identity) {
      id->set_known(identity->known);
      id->set_person_id(identity->known ? identity->person_id : "");
      id->set_confidence(identity->confidence);
      id->set_distance(identity->distance);
      id->set_threshold(identity->threshold);
      if (identity->known) {
        auto pid = ParsePersonId(identity->person_id, "classifier label");
        if (pid.ok()) rec.person_id = *pid;
      }
    } else {
      // Nobody is enrolled in this classroom: certainly nobody enrolled.
      id->set_known(false);
      id->set_confidence(1.0f);
    }
    const faces::Expressions& e = f.expressions;
    v1::Expressions* ex = fa->mutable_expressions();
    ex->set_anger(e.anger);
    ex->set_disgust(e.disgust);
    ex->set_fear(e.fear);
    ex->set_joy(e.joy);
    ex->set_sadness(e.sadness);
    ex->set_surprise(e.surprise);
    ex->set_neutral(e.neutral);
    if (f.age_gender) {
      v1::AgeGenderEstimate* ag = fa->mutable_age_gender();
      ag->set_age_years(f.age_gender->age_years);
      ag->set_gender(f.age_gender->male() ? v1::GENDER_MALE : v1::GENDER_FEMALE);
      ag->set_gender_probability(f.age_gender->gender_probability());
      if (!rec.person_id) rec.age_years = f.age_gender->age_years;
    }

    rec.classroom = frame.classroom_id();
    rec.robot = frame.robot_id();
    rec.camera = frame.camera_id();
    rec.activity_id = frame.activity_id();
    rec.capture_time = capture;
    rec.box = {b.x, b.y, b.width, b.height};
    rec.identity_confidence = id->confidence();
    rec.expressions = {e.anger, e.disgust, e.fear, e.joy, e.sadness, e.surprise, e.neutral};
    rec.pipeline = pipeline;
    rec.feature = f.feature;
    if (options_.store_thumbnails) rec.thumbnail = Thumbnail(*bgr, b);
    rec.keep_unknown_descriptor = options_.cluster_unknown;
    if (decision) {
      const auto track = static_cast<int64_t>(decision->track_id);
      fa->set_track_id(TrackIdString(track));
      fa->set_track_confident(decision->confident);
      rec.track_id = track;
      // The track's earlier frames are stored (a stream's frames are answered, so committed, one
      // by one): they take the settled label now.
      if (decision->relabel_track && decision->frames > 1) {
        relabel_tracks.emplace_back(track, rec.person_id);
      }
    }
    sightings.push_back(std::move(rec));
  }
  for (const auto& [track, person] : relabel_tracks) {
    auto changed = store_->RelabelTrack(track, person, nullptr);
    if (!changed.ok() && !absl::IsNotFound(changed.status())) {
      // The frame's own sightings still carry the decision; the next change retries.
      spdlog::warn("cannot relabel the earlier sightings of track {}: {}", TrackIdString(track),
                   std::string(changed.status().message()));
    } else if (changed.ok() && *changed > 0) {
      spdlog::debug("track {}: {} earlier sighting(s) relabelled to {}", TrackIdString(track),
                    *changed, person ? PersonIdString(*person) : "unknown");
    }
  }
  *sightings_out = std::move(sightings);
  return absl::OkStatus();
}

absl::StatusOr<std::vector<std::vector<float>>> FaceEngine::EnrollmentFeatures(
    const google::protobuf::RepeatedPtrField<v1::EnrollmentImage>& images,
    std::vector<uint32_t>* orientations) {
  if (images.empty()) {
    return absl::InvalidArgumentError("images is empty: send at least one image of the person");
  }
  if (images.size() > kMaxEnrollImages) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "images has %d entries; the limit is %d per request (use AddImages for more)",
        images.size(), kMaxEnrollImages));
  }
  std::vector<std::vector<float>> features;
  features.reserve(images.size());
  for (int i = 0; i < images.size(); ++i) {
    const std::string field = absl::StrFormat("images[%d].image", i);
    uint32_t orientation = 1;
    auto bgr = DecodeImage(images[i].image(), options_.max_pixels, field, &orientation);
    if (!bgr.ok()) return bgr.status();
    orientations->push_back(orientation);
    auto f = pipeline_->EnrollmentFeature(*bgr, images[i].is_face_crop());
    if (!f.ok()) {
      return absl::Status(f.status().code(),
                          absl::StrFormat("images[%d]: %s%s", i, f.status().message(),
                                          absl::IsInvalidArgument(f.status())
                                              ? " (each enrolment image must show exactly one "
                                                "face; mark tight crops is_face_crop)"
                                              : ""));
    }
    features.push_back(*std::move(f));
  }
  return features;
}

absl::Status FaceEngine::EnrollPerson(const Caller& caller, const v1::EnrollPersonRequest& req,
                                      v1::Person* out) {
  if (absl::Status s = CheckRequestLimits(req); !s.ok()) return s;
  if (absl::Status s = Available(); !s.ok()) return s;
  if (absl::Status s = CheckId(req.classroom_id(), "classroom_id", true); !s.ok()) return s;
  if (absl::Status s = caller.CheckClassroom(req.classroom_id()); !s.ok()) return s;
  if (req.name().empty()) return absl::InvalidArgumentError("name is required");
  if (req.name().size() > kMaxNameLength) {
    return absl::InvalidArgumentError(absl::StrFormat("name is %d bytes long; the limit is %d",
                                                      req.name().size(), kMaxNameLength));
  }
  auto role = RoleName(req.role());
  if (!role.ok()) return role.status();
  // Fail fast before the expensive feature extraction; the UNIQUE constraint
  // still decides a race.
  auto existing = store_->FindPerson(req.classroom_id(), req.name());
  if (!existing.ok()) return existing.status();
  if (existing->has_value()) {
    return absl::AlreadyExistsError(absl::StrFormat(
        "a person with that name is already enrolled in classroom \"%s\" as %s; use AddImages "
        "to add images, or choose another name",
        req.classroom_id(), PersonIdString((**existing).id)));
  }
  std::vector<uint32_t> orientations;
  auto features = EnrollmentFeatures(req.images(), &orientations);
  if (!features.ok()) return features.status();
  auto person = store_->AddPerson(req.classroom_id(), req.name(), *role, PipelineName(), *features,
                                  clock_->Now());
  if (!person.ok()) return person.status();
  spdlog::info("enrolled {} in classroom {} from {} image(s)", PersonIdString(person->id),
               LogSafe(req.classroom_id()), features->size());
  Rebuild(req.classroom_id());
  UpdatePeopleGauge();
  ToProto(*person, out);
  for (uint32_t o : orientations) out->add_exif_orientations(o);
  return absl::OkStatus();
}

absl::Status FaceEngine::AddImages(const Caller& caller, const v1::AddImagesRequest& req,
                                   v1::Person* out) {
  if (absl::Status s = CheckRequestLimits(req); !s.ok()) return s;
  if (absl::Status s = Available(); !s.ok()) return s;
  auto id = ParsePersonId(req.person_id(), "person_id");
  if (!id.ok()) return id.status();
  auto existing = store_->GetPerson(*id);
  if (!existing.ok()) return existing.status();
  if (absl::Status s = caller.CheckClassroom(existing->classroom); !s.ok()) return s;
  std::vector<uint32_t> orientations;
  auto features = EnrollmentFeatures(req.images(), &orientations);
  if (!features.ok()) return features.status();
  auto person = store_->AddFeatures(*id, PipelineName(), *features, clock_->Now());
  if (!person.ok()) return person.status();
  Rebuild(person->classroom);
  ToProto(*person, out);
  for (uint32_t o : orientations) out->add_exif_orientations(o);
  return absl::OkStatus();
}

absl::Status FaceEngine::ListPeople(const Caller& caller, const v1::ListPeopleRequest& req,
                                    v1::ListPeopleResponse* out) {
  if (absl::Status s = CheckRequestLimits(req); !s.ok()) return s;
  // No classroom: every classroom the caller may read (all, unscoped).
  if (req.classroom_id().empty() && !caller.all_classrooms()) {
    for (const std::string& classroom : caller.classrooms()) {
      auto people = store_->ListPeople(classroom);
      if (!people.ok()) return people.status();
      for (const PersonRecord& p : *people) ToProto(p, out->add_people());
    }
    return absl::OkStatus();
  }
  if (absl::Status s = caller.CheckClassroom(req.classroom_id()); !s.ok()) return s;
  auto people = store_->ListPeople(req.classroom_id());
  if (!people.ok()) return people.status();
  if (absl::Status s = CheckListed(static_cast<int64_t>(people->size()), "people", kMaxListedPeople,
                                   "list one classroom at a time");
      !s.ok()) {
    return s;
  }
  for (const PersonRecord& p : *people) ToProto(p, out->add_people());
  return absl::OkStatus();
}

absl::Status FaceEngine::DeletePerson(const Caller& caller, const v1::DeletePersonRequest& req,
                                      v1::DeletePersonResponse* out) {
  if (absl::Status s = CheckRequestLimits(req); !s.ok()) return s;
  auto id = ParsePersonId(req.person_id(), "person_id");
  if (!id.ok()) return id.status();
  auto person = store_->GetPerson(*id);
  if (!person.ok()) return person.status();
  if (absl::Status s = caller.CheckClassroom(person->classroom); !s.ok()) return s;
  AuditEntry audit = MakeAudit(*clock_, caller.name(), "DeletePerson", PersonIdString(*id),
                               absl::StrCat("classroom=", absl::CHexEscape(person->classroom)));
  auto counts = store_->DeletePerson(*id, &audit);
  if (!counts.ok()) return counts.status();
  LogAudit(audit);
  out->set_features_deleted(static_cast<uint32_t>(counts->features));
  out->set_sightings_deleted(static_cast<uint32_t>(counts->sightings));
  spdlog::info("deleted {} with {} feature(s) and {} sighting(s)", LogSafe(req.person_id()),
               counts->features, counts->sightings);
  Rebuild(person->classroom);
  UpdatePeopleGauge();
  return absl::OkStatus();
}

absl::Status FaceEngine::RelabelTrack(const Caller& caller, const v1::RelabelRequest& req,
                                      v1::RelabelResponse* out) {
  auto track = ParseTrackId(req.track_id(), "track_id");
  if (!track.ok()) return track.status();
  std::optional<int64_t> person;
  if (!req.person_id().empty()) {
    auto id = ParsePersonId(req.person_id(), "person_id");
    if (!id.ok()) return id.status();
    person = *id;
  }
  auto before = store_->GetTrack(*track);
  if (!before.ok()) return before.status();
  if (absl::Status s = caller.CheckClassroom(before->classroom); !s.ok()) return s;
  AuditEntry audit = MakeAudit(
      *clock_, caller.name(), "RelabelTrack", TrackIdString(*track),
      absl::StrCat("from=", before->majority ? PersonIdString(*before->majority) : "unknown",
                   " to=", person ? PersonIdString(*person) : "unknown"));
  auto changed = store_->RelabelTrack(*track, person, &audit);
  if (!changed.ok()) return changed.status();
  LogAudit(audit);
  // A live track keeps the teacher's label for its later frames.
  PinTrack(*track, person);
  out->set_track_id(TrackIdString(*track));
  out->set_sighting_id(SightingIdString(before->first_sighting));
  out->set_previous_person_id(before->majority ? PersonIdString(*before->majority) : "");
  out->set_person_id(person ? PersonIdString(*person) : "");
  out->set_sightings_relabelled(static_cast<uint32_t>(*changed));
  return absl::OkStatus();
}

absl::Status FaceEngine::Relabel(const Caller& caller, const v1::RelabelRequest& req,
                                 v1::RelabelResponse* out) {
  if (absl::Status s = CheckRequestLimits(req); !s.ok()) return s;
  if (!req.track_id().empty()) {
    if (!req.sighting_id().empty()) {
      return absl::InvalidArgumentError(
          "both sighting_id and track_id are set; set exactly one (a sighting, or every "
          "sighting of a track)");
    }
    return RelabelTrack(caller, req, out);
  }
  if (req.sighting_id().empty()) {
    return absl::InvalidArgumentError(
        "sighting_id is empty: set sighting_id (\"s_<n>\") or track_id (\"t_<n>\")");
  }
  auto sighting = ParseSightingId(req.sighting_id(), "sighting_id");
  if (!sighting.ok()) return sighting.status();
  std::optional<int64_t> person;
  if (!req.person_id().empty()) {
    auto id = ParsePersonId(req.person_id(), "person_id");
    if (!id.ok()) return id.status();
    person = *id;
  }
  {
    auto seen = store_->GetSighting(*sighting);
    if (!seen.ok()) return seen.status();
    if (absl::Status s = caller.CheckClassroom(seen->classroom); !s.ok()) return s;
  }
  // Back to unknown, the descriptor goes (or, under faces.cluster_unknown,
  // joins the unknown faces); the audit entry is in the same transaction.
  Store::RelabelOptions relabel;
  relabel.keep_unknown_descriptor = options_.cluster_unknown;
  AuditEntry audit = MakeAudit(*clock_, caller.name(), "Relabel", SightingIdString(*sighting), "");
  relabel.audit = &audit;
  std::string from = "unknown";
  if (auto before = store_->GetSighting(*sighting); before.ok() && before->person_id) {
    from = PersonIdString(*before->person_id);
  }
  audit.details = absl::StrCat("from=", from, " to=", person ? PersonIdString(*person) : "unknown");
  auto outcome = store_->Relabel(*sighting, person, relabel);
  if (!outcome.ok()) return outcome.status();
  LogAudit(audit);
  out->set_sightings_relabelled(outcome->previous != person ? 1 : 0);
  out->set_sighting_id(req.sighting_id());
  out->set_previous_person_id(outcome->previous ? PersonIdString(*outcome->previous) : "");
  out->set_person_id(person ? PersonIdString(*person) : "");
  return absl::OkStatus();
}

std::shared_ptr<const faces::IdentityClassifier> FaceEngine::Classifier(
    const std::string& classroom) {
  {
    absl::MutexLock lock(&mu_);
    auto it = classifiers_.find(classroom);
    if (it != classifiers_.end()) return it->second;
  }
  absl::MutexLock rebuild(&rebuild_mu_);
  {
    absl::MutexLock lock(&mu_);
    auto it = classifiers_.find(classroom);
    if (it != classifiers_.end()) return it->second;
  }
  int64_t version = -1;
  auto trained = Train(classroom, &version);
  absl::MutexLock lock(&mu_);
  classifiers_[classroom] = trained;
  if (version >= 0) enrolment_versions_[classroom] = version;
  return trained;
}

int FaceEngine::RefreshChangedClassrooms() {
  auto versions = store_->EnrolmentVersions();
  if (!versions.ok()) {
    spdlog::warn("cannot read enrolment versions (identity caches not refreshed): {}",
                 std::string(versions.status().message()));
    return 0;
  }
  std::vector<std::string> changed;
  {
    absl::MutexLock lock(&mu_);
    for (const auto& [classroom, version] : *versions) {
      int64_t& seen = enrolment_versions_[classroom];
      if (seen == version) continue;
      seen = version;
      if (classifiers_.contains(classroom)) changed.push_back(classroom);
    }
    // A classroom whose version vanished was purged (Admin.PurgeClassroom).
    for (auto& [classroom, seen] : enrolment_versions_) {
      if (seen == 0 || versions->contains(classroom)) continue;
      seen = 0;
      if (classifiers_.contains(classroom)) changed.push_back(classroom);
    }
  }
  for (const std::string& classroom : changed) Rebuild(classroom);
  if (!changed.empty()) UpdatePeopleGauge();
  return static_cast<int>(changed.size());
}

void FaceEngine::Rebuild(const std::string& classroom) {
  if (!pipeline_) return;
  absl::MutexLock rebuild(&rebuild_mu_);
  int64_t version = -1;
  auto trained = Train(classroom, &version);
  absl::MutexLock lock(&mu_);
  classifiers_[classroom] = trained;
  // The refresh need not rebuild what was just trained from this version.
  if (version >= 0) enrolment_versions_[classroom] = version;
}

std::shared_ptr<const faces::IdentityClassifier> FaceEngine::Train(const std::string& classroom,
                                                                   int64_t* version) {
  // The version first: a change landing between the two reads leaves an
  // older version recorded, and the next refresh rebuilds again.
  if (auto versions = store_->EnrolmentVersions(); versions.ok()) {
    auto it = versions->find(classroom);
    *version = it == versions->end() ? 0 : it->second;
  }
  auto stored = store_->ClassroomFeatures(classroom, PipelineName());
  if (!stored.ok()) {
    spdlog::error("cannot load the features of classroom {}: {}", LogSafe(classroom),
                  std::string(stored.status().message()));
    return nullptr;
  }
  if (stored->empty()) return nullptr;
  std::vector<faces::LabelledFeature> enrolled;
  enrolled.reserve(stored->size());
  for (StoredFeature& f : *stored) {
    enrolled.push_back({PersonIdString(f.person_id), std::move(f.feature)});
  }
  auto classifier = faces::TrainIdentityClassifier(pipeline_->config().identity, enrolled);
  if (!classifier.ok()) {
    spdlog::error("cannot train the identity classifier of classroom {}: {}", LogSafe(classroom),
                  std::string(classifier.status().message()));
    return nullptr;
  }
  spdlog::debug("classroom {}: identity classifier over {} feature(s), {} people, threshold {}",
                LogSafe(classroom), enrolled.size(), (*classifier)->num_people(),
                (*classifier)->threshold());
  return *classifier;
}

}  // namespace rubi::server
