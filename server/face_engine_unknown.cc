// FaceEngine's People.ListUnknownClusters and People.LabelCluster
// (docs/faces.md, "Naming unknown faces").
#include <algorithm>
#include <map>
#include <set>

#include "absl/strings/numbers.h"
#include "absl/strings/str_format.h"
#include "models/faces/identity.h"
#include "models/faces/unknown_clusters.h"
#include "server/face_engine.h"
#include "server/lifecycle_engine.h"
#include "server/limits.h"
#include "server/request_limits.h"
#include "spdlog/spdlog.h"

namespace rubi::server {
namespace {

constexpr uint32_t kDefaultMinSize = 2;
constexpr uint32_t kDefaultMaxFaces = 2000;
constexpr int kMaxLabelFeatures = 10;
static_assert(kMaxLabelSightings == faces::kMaxUnknownClusterFaces);

void SetTimestamp(absl::Time t, google::protobuf::Timestamp* out) {
  const int64_t micros = absl::ToUnixMicros(t);
  out->set_seconds(micros / 1000000);
  out->set_nanos(static_cast<int32_t>(micros % 1000000) * 1000);
}

// Activity ids "a_<n>" sort by n, others after them by text.
bool ActivityLess(const std::string& x, const std::string& y) {
  int64_t a = 0, b = 0;
  const bool xa = x.rfind("a_", 0) == 0 && absl::SimpleAtoi(x.substr(2), &a);
  const bool ya = y.rfind("a_", 0) == 0 && absl::SimpleAtoi(y.substr(2), &b);
  if (xa && ya) return a < b;
  if (xa != ya) return xa;
  return x < y;
}

absl::Status CheckClassroom(Store* store, const std::string& classroom) {
  if (classroom.empty()) return absl::InvalidArgumentError("classroom_id is required");
  auto known = store->ClassroomKnown(classroom, KnownBy::kAnyRecord);
  if (!known.ok()) return known.status();
  if (!*known) {
    return absl::NotFoundError(absl::StrFormat(
        "classroom \"%s\" is unknown: nobody is enrolled, no activity was recorded and no face "
        "was seen there",
        classroom));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status FaceEngine::UnknownClusteringOn() const {
  if (absl::Status s = Available(); !s.ok()) return s;
  if (!options_.cluster_unknown) {
    return absl::FailedPreconditionError(
        "unknown faces are not kept: set faces.cluster_unknown: true (or --cluster-unknown true) "
        "in rubid's configuration to store their descriptors for clustering (docs/faces.md, "
        "\"Naming unknown faces\", explains the privacy trade-off)");
  }
  return absl::OkStatus();
}

absl::Status FaceEngine::ListUnknownClusters(const Caller& caller,
                                             const v1::ListUnknownClustersRequest& req,
                                             v1::ListUnknownClustersResponse* out) {
  if (absl::Status s = CheckRequestLimits(req); !s.ok()) return s;
  if (absl::Status s = UnknownClusteringOn(); !s.ok()) return s;
  if (absl::Status s = caller.CheckClassroom(req.classroom_id()); !s.ok()) return s;
  if (absl::Status s = CheckClassroom(store_, req.classroom_id()); !s.ok()) return s;
  const uint32_t min_size = req.min_size() == 0 ? kDefaultMinSize : req.min_size();
  const uint32_t max_faces = req.max_faces() == 0 ? kDefaultMaxFaces : req.max_faces();
  if (max_faces > static_cast<uint32_t>(faces::kMaxUnknownClusterFaces)) {
    return absl::InvalidArgumentError(absl::StrFormat("max_faces %d is above the limit of %d",
                                                      max_faces, faces::kMaxUnknownClusterFaces));
  }
  faces::UnknownClusterOptions options;
  if (req.distance_threshold() != 0) {
    if (!(req.distance_threshold() > 0 && req.distance_threshold() <= 4)) {
      return absl::InvalidArgumentError(
          absl::StrFormat("distance_threshold %g is outside (0, 4] (0 means the default %g)",
                          req.distance_threshold(), faces::kDefaultUnknownClusterThreshold));
    }
    options.threshold = req.distance_threshold();
  }
  // Expired rows must not be clustered even if no frame has triggered the writer's purge.
  if (auto p = store_->PurgeUnknownFaces(clock_->Now() - options_.unknown_retention); !p.ok()) {
    return p.status();
  }
  auto rows = store_->UnknownFaces(req.classroom_id(), PipelineName(), static_cast<int>(max_faces));
  if (!rows.ok()) return rows.status();
  std::vector<std::vector<float>> descriptors;
  std::vector<int64_t> frames;
  descriptors.reserve(rows->size());
  frames.reserve(rows->size());
  for (UnknownFaceRecord& r : *rows) {
    // A fused feature starts with the face-api descriptor the clustering compares.
    if (pipeline_->config().identity == faces::IdentityPipeline::kFused &&
        r.descriptor.size() > static_cast<size_t>(faces::kDeepDims)) {
      r.descriptor.resize(faces::kDeepDims);
    }
    descriptors.push_back(std::move(r.descriptor));
    frames.push_back(r.frame_key);
  }
  auto clusters = faces::ClusterUnknownFaces(descriptors, frames, options);
  if (!clusters.ok()) return clusters.status();

  std::vector<const std::vector<int>*> kept;
  for (const auto& c : *clusters) {
    if (c.size() >= min_size) kept.push_back(&c);
  }
  // Members are ascending indices into rows, which are ascending sighting ids: c[0] is the
  // smallest id. Largest first; ties: the older cluster first.
  std::stable_sort(kept.begin(), kept.end(),
                   [](const auto* x, const auto* y) { return x->size() > y->size(); });
  for (const auto* c : kept) {
    v1::UnknownCluster* uc = out->add_clusters();
    const UnknownFaceRecord& first = (*rows)[static_cast<size_t>((*c)[0])];
    uc->set_cluster_id("u_" + SightingIdString(first.sighting_id));
    uc->set_size(static_cast<uint32_t>(c->size()));
    absl::Time lo = absl::InfiniteFuture(), hi = absl::InfinitePast();
    std::set<std::string, decltype(&ActivityLess)> activities(&ActivityLess);
    for (int i : *c) {
      const UnknownFaceRecord& r = (*rows)[static_cast<size_t>(i)];
      uc->add_sighting_ids(SightingIdString(r.sighting_id));
      lo = std::min(lo, r.capture_time);
      hi = std::max(hi, r.capture_time);
      if (!r.activity_id.empty()) activities.insert(r.activity_id);
    }
    SetTimestamp(lo, uc->mutable_first_seen());
    SetTimestamp(hi, uc->mutable_last_seen());
    for (const std::string& a : activities) uc->add_activity_ids(a);
  }
  out->set_faces_considered(static_cast<uint32_t>(rows->size()));
  out->set_distance_threshold(options.threshold);
  return absl::OkStatus();
}

absl::Status FaceEngine::LabelCluster(const Caller& caller, const v1::LabelClusterRequest& req,
                                      v1::LabelClusterResponse* out) {
  if (absl::Status s = CheckRequestLimits(req); !s.ok()) return s;
  if (absl::Status s = UnknownClusteringOn(); !s.ok()) return s;
  if (absl::Status s = caller.CheckClassroom(req.classroom_id()); !s.ok()) return s;
  if (absl::Status s = CheckClassroom(store_, req.classroom_id()); !s.ok()) return s;
  if (req.sighting_ids().empty()) {
    return absl::InvalidArgumentError(
        "sighting_ids is empty: send the members of the cluster the teacher saw");
  }
  if (req.sighting_ids_size() > kMaxLabelSightings) {
    return absl::InvalidArgumentError(
        absl::StrFormat("sighting_ids has %d entries; the limit is %d", req.sighting_ids_size(),
                        kMaxLabelSightings));
  }
  std::vector<int64_t> ids;
  std::set<int64_t> seen;
  for (int i = 0; i < req.sighting_ids_size(); ++i) {
    auto id = ParseSightingId(req.sighting_ids(i), absl::StrFormat("sighting_ids[%d]", i));
    if (!id.ok()) return id.status();
    if (!seen.insert(*id).second) {
      return absl::InvalidArgumentError(
          absl::StrFormat("sighting_ids[%d] %s is listed twice", i, req.sighting_ids(i)));
    }
    ids.push_back(*id);
  }
  const bool has_person = !req.person_id().empty();
  const bool has_new = req.has_new_person();
  if (has_person == has_new) {
    return absl::InvalidArgumentError(
        "give exactly one of person_id (an enrolled person) and new_person (name and role)");
  }
  LabelTarget target;
  if (has_person) {
    auto pid = ParsePersonId(req.person_id(), "person_id");
    if (!pid.ok()) return pid.status();
    target.person_id = *pid;
  } else {
    if (req.new_person().name().empty()) {
      return absl::InvalidArgumentError("new_person.name is required");
    }
    if (absl::Status s = CheckName(req.new_person().name(), "new_person.name"); !s.ok()) {
      return s;
    }
    auto role = engine_internal::RoleName(req.new_person().role());
    if (!role.ok()) {
      return absl::InvalidArgumentError(absl::StrCat("new_person.", role.status().message()));
    }
    target.name = req.new_person().name();
    target.role = *role;
  }
  // The store names the person (target "p_<n>") in the same transaction.
  AuditEntry audit = MakeAudit(*clock_, caller.name(), "LabelCluster", "",
                               absl::StrFormat("classroom=%s sightings=%d new_person=%s",
                                               absl::CHexEscape(req.classroom_id()), ids.size(),
                                               has_new ? "true" : "false"));
  auto outcome = store_->LabelUnknownSightings(req.classroom_id(), ids, target, PipelineName(),
                                               kMaxLabelFeatures, clock_->Now(), &audit);
  if (!outcome.ok()) return outcome.status();
  audit.target = PersonIdString(outcome->person.id);
  LogAudit(audit);
  spdlog::info("labelled {} unknown sighting(s) of classroom {} as {}{} (+{} feature(s))",
               outcome->relabelled, LogSafe(req.classroom_id()), PersonIdString(outcome->person.id),
               outcome->created ? " (new)" : "", outcome->features_added);
  Rebuild(req.classroom_id());
  if (outcome->created) UpdatePeopleGauge();
  engine_internal::ToProto(outcome->person, out->mutable_person());
  out->set_person_created(outcome->created);
  out->set_sightings_relabelled(static_cast<uint32_t>(outcome->relabelled));
  out->set_features_added(static_cast<uint32_t>(outcome->features_added));
  out->set_descriptors_deleted(static_cast<uint32_t>(outcome->descriptors_deleted));
  return absl::OkStatus();
}

}  // namespace rubi::server
