#include "server/lifecycle_engine.h"

#include <algorithm>
#include <map>
#include <utility>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "nlohmann/json.hpp"
#include "server/proto_time.h"
#include "server/request_limits.h"
#include "spdlog/spdlog.h"

namespace rubi::server {
namespace {

using Json = nlohmann::ordered_json;

constexpr size_t kMaxClassroomIdBytes = 128;
constexpr uint32_t kDefaultAuditLimit = 100;
constexpr uint32_t kMaxAuditLimit = 1000;
// Sightings read from the store per round while an export part fills up.
constexpr int kExportPage = 500;
constexpr char kExportSchema[] = "rubi.person-export.v1";

std::string Escaped(std::string_view v) {
  return absl::CHexEscape(absl::string_view(v.data(), v.size()));
}

std::string Rfc3339(absl::Time t) {
  return absl::FormatTime("%Y-%m-%dT%H:%M:%E6SZ", t, absl::UTCTimeZone());
}

Json TimeOrNull(absl::Time t) {
  if (t == absl::InfiniteFuture() || t == absl::InfinitePast()) return nullptr;
  return Rfc3339(t);
}

Json Floats(const std::vector<float>& v) {
  Json a = Json::array();
  for (float f : v) a.push_back(f);
  return a;
}

Json PersonJson(const PersonRecord& p) {
  return Json{{"person_id", PersonIdString(p.id)},
              {"classroom_id", p.classroom},
              {"name", p.name},
              {"role", p.role},
              {"enrolled_at", Rfc3339(p.enrolled_at)}};
}

Json SightingJson(const ExportedSighting& s) {
  const SightingRecord& r = s.record;
  Json expressions = Json::object();
  for (int i = 0; i < analytics::kNumChannels; ++i) {
    expressions[analytics::ChannelName(static_cast<analytics::Channel>(i))] = r.expressions[i];
  }
  return Json{
      {"sighting_id", SightingIdString(s.id)},
      {"capture_time", Rfc3339(r.capture_time)},
      {"classroom_id", r.classroom},
      {"robot_id", r.robot},
      {"camera_id", r.camera},
      {"activity_id", r.activity_id.empty() ? Json(nullptr) : Json(r.activity_id)},
      {"box", {{"x", r.box[0]}, {"y", r.box[1]}, {"width", r.box[2]}, {"height", r.box[3]}}},
      {"identity_confidence", r.identity_confidence},
      {"expressions", std::move(expressions)},
      {"pipeline", r.pipeline},
      {"descriptor", r.feature.empty() ? Json(nullptr) : Floats(r.feature)},
      {"thumbnail_jpeg_base64",
       r.thumbnail.empty() ? Json(nullptr) : Json(absl::Base64Escape(r.thumbnail))}};
}

Json ActivityJson(const analytics::Activity& a) {
  return Json{{"activity_id", a.id},
              {"name", a.name},
              {"kind", analytics::ActivityKindName(a.kind)},
              {"robot_id", a.robot},
              {"start", Rfc3339(a.start)},
              {"end", TimeOrNull(a.end)}};
}

Json AuditJson(const AuditEntry& e) {
  return Json{{"id", e.id},         {"time", Rfc3339(e.time)}, {"actor", e.actor},
              {"action", e.action}, {"target", e.target},      {"details", e.details}};
}

// Invalid UTF-8 (a name stored by an old client) is replaced, not refused.
std::string Dump(const Json& j) { return j.dump(-1, ' ', false, Json::error_handler_t::replace); }

void ToProto(const PurgeCounts& c, v1::PurgeCounts* out) {
  out->set_sightings(static_cast<uint64_t>(c.sightings));
  out->set_thumbnails(static_cast<uint64_t>(c.thumbnails));
  out->set_unknown_faces(static_cast<uint64_t>(c.unknown_faces));
  out->set_people(static_cast<uint64_t>(c.people));
  out->set_features(static_cast<uint64_t>(c.features));
  out->set_activities(static_cast<uint64_t>(c.activities));
  out->set_presence_rows(static_cast<uint64_t>(c.presence_rows));
}

}  // namespace

void LogAudit(const AuditEntry& e) {
  spdlog::info("audit: {} {} {} {}", Escaped(e.actor), Escaped(e.action), Escaped(e.target),
               Escaped(e.details));
}

AuditEntry MakeAudit(const Clock& clock, std::string_view actor, std::string_view action,
                     std::string_view target, std::string_view details) {
  AuditEntry e;
  e.time = clock.Now();
  e.actor = std::string(actor);
  e.action = std::string(action);
  e.target = std::string(target);
  e.details = std::string(details);
  return e;
}

LifecycleEngine::LifecycleEngine(Store* store, Metrics* metrics, const Clock* clock,
                                 LifecycleOptions options)
    : store_(store), metrics_(metrics), clock_(clock), options_(std::move(options)) {}

void LifecycleEngine::CountPurged(const PurgeCounts& c) {
  if (metrics_ == nullptr) return;
  metrics_->RowsPurged(Purged::kSightings, c.sightings);
  metrics_->RowsPurged(Purged::kThumbnails, c.thumbnails);
  metrics_->RowsPurged(Purged::kUnknownFaces, c.unknown_faces);
  metrics_->RowsPurged(Purged::kPeople, c.people);
  metrics_->RowsPurged(Purged::kFeatures, c.features);
  metrics_->RowsPurged(Purged::kActivities, c.activities);
}

absl::StatusOr<PurgeCounts> LifecycleEngine::RunRetention(std::string_view actor, bool scheduled,
                                                          v1::PurgeResponse* out) {
  const absl::Time now = clock_->Now();
  const RetentionOptions& r = options_.retention;
  RetentionCutoffs cutoffs;
  std::string details;
  if (r.sightings > absl::ZeroDuration()) cutoffs.sightings_before = now - r.sightings;
  if (r.thumbnails > absl::ZeroDuration()) cutoffs.thumbnails_before = now - r.thumbnails;
  // Without faces.cluster_unknown nothing may keep an unknown face's template.
  cutoffs.unknown_before = r.cluster_unknown ? now - r.unknown_descriptors : absl::InfiniteFuture();
  for (const auto& [key, cutoff] : {std::pair{"sightings_before", cutoffs.sightings_before},
                                    std::pair{"thumbnails_before", cutoffs.thumbnails_before},
                                    std::pair{"unknown_before", cutoffs.unknown_before}}) {
    absl::StrAppend(&details, details.empty() ? "" : " ", key, "=",
                    !cutoff                             ? "never"
                    : *cutoff == absl::InfiniteFuture() ? "all"
                                                        : Rfc3339(*cutoff));
  }
  cutoffs.audit_when_nothing_purged = !scheduled;
  AuditEntry audit = MakeAudit(*clock_, actor, "PurgeExpired", "retention", details);
  auto counts = store_->PurgeExpired(cutoffs, &audit);
  if (!counts.ok()) return counts.status();
  CountPurged(*counts);
  if (!scheduled || counts->sightings + counts->thumbnails + counts->unknown_faces > 0) {
    audit.details = AppendPurgeCounts(audit.details, *counts);
    LogAudit(audit);
  }
  if (out != nullptr) {
    ToProto(*counts, out->mutable_purged());
    if (cutoffs.sightings_before)
      FromTime(*cutoffs.sightings_before, out->mutable_sightings_before());
    if (cutoffs.thumbnails_before) {
      FromTime(*cutoffs.thumbnails_before, out->mutable_thumbnails_before());
    }
    if (r.cluster_unknown)
      FromTime(*cutoffs.unknown_before, out->mutable_unknown_descriptors_before());
  }
  return counts;
}

absl::Status LifecycleEngine::PurgeExpired(const Caller& caller, const v1::PurgeExpiredRequest& req,
                                           v1::PurgeResponse* out) {
  if (absl::Status s = CheckRequestLimits(req); !s.ok()) return s;
  return RunRetention(caller.name(), false, out).status();
}

absl::Status LifecycleEngine::PurgeClassroom(const Caller& caller,
                                             const v1::PurgeClassroomRequest& req,
                                             v1::PurgeResponse* out) {
  if (absl::Status s = CheckRequestLimits(req); !s.ok()) return s;
  const std::string& classroom = req.classroom_id();
  if (classroom.empty()) return absl::InvalidArgumentError("classroom_id is required");
  if (classroom.size() > kMaxClassroomIdBytes) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "classroom_id is %d bytes long; the limit is %d", classroom.size(), kMaxClassroomIdBytes));
  }
  if (!req.confirm()) {
    return absl::InvalidArgumentError(
        "PurgeClassroom deletes everything stored about the classroom and cannot be undone: set "
        "confirm to true (rubictl admin purge-classroom ID --yes)");
  }
  AuditEntry audit = MakeAudit(*clock_, caller.name(), "PurgeClassroom", classroom, "");
  auto counts = store_->PurgeClassroom(classroom, &audit);
  if (!counts.ok()) return counts.status();
  CountPurged(*counts);
  audit.details = AppendPurgeCounts(audit.details, *counts);
  LogAudit(audit);
  if ((counts->people > 0 || counts->features > 0) && options_.on_enrolment_changed) {
    options_.on_enrolment_changed();
  }
  ToProto(*counts, out->mutable_purged());
  return absl::OkStatus();
}

absl::Status LifecycleEngine::ExportPerson(const Caller& caller, const v1::ExportPersonRequest& req,
                                           v1::ExportPersonResponse* out) {
  if (absl::Status s = CheckRequestLimits(req); !s.ok()) return s;
  auto person_id = ParsePersonId(req.person_id(), "person_id");
  if (!person_id.ok()) return person_id.status();
  int64_t after = 0;
  if (!req.after_sighting_id().empty()) {
    auto s = ParseSightingId(req.after_sighting_id(), "after_sighting_id");
    if (!s.ok()) return s.status();
    after = *s;
  }
  auto first = store_->ExportPerson(*person_id, after, kExportPage);
  if (!first.ok()) return first.status();
  PersonExport& data = *first;

  Json doc;
  doc["schema"] = kExportSchema;
  doc["exported_at"] = Rfc3339(clock_->Now());
  doc["exported_by"] = caller.name();
  doc["person"] = PersonJson(data.person);
  Json features = Json::array();
  for (const ExportedFeature& f : data.features) {
    features.push_back(Json{{"feature_id", f.id},
                            {"pipeline", f.pipeline},
                            {"created_at", Rfc3339(f.created_at)},
                            {"values", Floats(f.values)}});
  }
  doc["enrolment"] = Json{{"num_features", data.person.num_features},
                          {"classroom_enrolment_version", data.enrolment_version},
                          {"features", std::move(features)}};
  Json audit = Json::array();
  for (const AuditEntry& e : data.audit) audit.push_back(AuditJson(e));
  doc["audit"] = std::move(audit);
  // What is left for the sightings and their activities.
  const size_t base = Dump(doc).size() + 256;
  if (base > options_.max_export_bytes) {
    return absl::ResourceExhaustedError(absl::StrFormat(
        "the export of %s without its sightings is %d bytes, above the %d-byte part limit",
        req.person_id(), base, options_.max_export_bytes));
  }
  size_t used = base;
  Json sightings = Json::array();
  std::map<std::string, Json> activities;
  int64_t last = after;
  bool complete = true;
  for (bool more_pages = true; more_pages;) {
    std::map<std::string, const analytics::Activity*> page_activities;
    for (const analytics::Activity& a : data.activities) page_activities[a.id] = &a;
    bool full = false;
    for (const ExportedSighting& s : data.sightings) {
      Json j = SightingJson(s);
      size_t need = Dump(j).size() + 1;
      Json activity;
      const std::string& aid = s.record.activity_id;
      const bool new_activity =
          !aid.empty() && activities.count(aid) == 0 && page_activities.count(aid) > 0;
      if (new_activity) {
        activity = ActivityJson(*page_activities[aid]);
        need += Dump(activity).size() + 1;
      }
      // At least one sighting per part, so every part makes progress.
      if (used + need > options_.max_export_bytes && !sightings.empty()) {
        full = true;
        break;
      }
      used += need;
      sightings.push_back(std::move(j));
      if (new_activity) activities[aid] = std::move(activity);
      last = s.id;
    }
    if (full) {
      complete = false;
      break;
    }
    more_pages = data.more_sightings;
    if (more_pages) {
      auto next = store_->ExportPerson(*person_id, last, kExportPage);
      if (!next.ok()) return next.status();
      data = *std::move(next);
    }
  }
  Json activity_list = Json::array();
  for (auto& [id, a] : activities) activity_list.push_back(std::move(a));
  doc["activities"] = std::move(activity_list);
  const size_t count = sightings.size();
  doc["sightings"] = std::move(sightings);
  doc["part"] = Json{{"after_sighting_id", req.after_sighting_id()},
                     {"complete", complete},
                     {"next_after_sighting_id", complete ? "" : SightingIdString(last)}};
  out->set_json(Dump(doc));
  out->set_complete(complete);
  out->set_next_after_sighting_id(complete ? "" : SightingIdString(last));
  out->set_sightings(static_cast<uint32_t>(count));

  AuditEntry entry = MakeAudit(*clock_, caller.name(), "ExportPerson", PersonIdString(*person_id),
                               absl::StrFormat("after=%s sightings=%d complete=%s",
                                               after == 0 ? "start" : SightingIdString(after),
                                               count, complete ? "true" : "false"));
  if (auto id = store_->AppendAudit(entry); !id.ok()) {
    // An export nobody can account for must not leave: refuse it.
    out->Clear();
    return id.status();
  }
  LogAudit(entry);
  return absl::OkStatus();
}

absl::Status LifecycleEngine::ListAuditLog(const Caller&, const v1::ListAuditLogRequest& req,
                                           v1::ListAuditLogResponse* out) {
  if (absl::Status s = CheckRequestLimits(req); !s.ok()) return s;
  const uint32_t limit = req.limit() == 0 ? kDefaultAuditLimit : req.limit();
  if (limit > kMaxAuditLimit) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "limit %d is above %d; page with after_id (the last id of the previous page)", limit,
        kMaxAuditLimit));
  }
  if (req.after_id() > static_cast<uint64_t>(INT64_MAX)) {
    return absl::InvalidArgumentError("after_id is out of range");
  }
  const absl::Time since = req.has_since() ? ToTime(req.since()) : absl::InfinitePast();
  auto entries =
      store_->ListAudit(since, static_cast<int64_t>(req.after_id()), static_cast<int>(limit) + 1);
  if (!entries.ok()) return entries.status();
  out->set_more(entries->size() > limit);
  if (entries->size() > limit) entries->resize(limit);
  for (const AuditEntry& e : *entries) {
    v1::AuditEntry* a = out->add_entries();
    a->set_id(static_cast<uint64_t>(e.id));
    FromTime(e.time, a->mutable_time());
    a->set_actor(e.actor);
    a->set_action(e.action);
    a->set_target(e.target);
    a->set_details(e.details);
  }
  return absl::OkStatus();
}

}  // namespace rubi::server
