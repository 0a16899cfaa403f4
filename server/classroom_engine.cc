#include "server/classroom_engine.h"

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "server/limits.h"
#include "server/proto_time.h"
#include "server/request_limits.h"

namespace rubi::server {
namespace {

void ToProto(const ActivityRecord& r, v1::Activity* out) {
  const analytics::Activity& a = r.activity;
  out->set_activity_id(a.id);
  out->set_classroom_id(a.classroom);
  out->set_robot_id(a.robot);
  out->set_name(a.name);
  out->set_kind(static_cast<v1::ActivityKind>(a.kind));
  FromTime(a.start, out->mutable_start_time());
  if (a.ended()) FromTime(a.end, out->mutable_end_time());
  out->set_num_sightings(r.sightings);
}

}  // namespace

absl::Status CheckClassroomKnown(Store* store, const std::string& classroom, KnownBy by) {
  if (classroom.empty()) return absl::InvalidArgumentError("classroom_id is empty");
  auto known = store->ClassroomKnown(classroom, by);
  if (!known.ok()) return known.status();
  if (!*known) return UnknownClassroomError(classroom);
  return absl::OkStatus();
}

absl::Status ClassroomEngine::CheckActivityTime(const google::protobuf::Timestamp& ts,
                                                const char* field) const {
  const absl::Time now = clock_->Now();
  const absl::Time t = ToTime(ts);
  const auto refuse = [&](const char* side, absl::Duration limit, const char* key) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s %s is %.0f s %s the daemon's clock (%s); the limit is %s = %.0f s; check the "
        "robot's clock (NTP)",
        field, absl::FormatTime(absl::RFC3339_sec, t, absl::UTCTimeZone()),
        absl::ToDoubleSeconds(absl::AbsDuration(t - now)), side,
        absl::FormatTime(absl::RFC3339_sec, now, absl::UTCTimeZone()), key,
        absl::ToDoubleSeconds(limit)));
  };
  if (t - now > options_.max_clock_skew) {
    return refuse("ahead of", options_.max_clock_skew, "faces.max_clock_skew_seconds");
  }
  if (options_.max_activity_age > absl::ZeroDuration() && now - t > options_.max_activity_age) {
    return refuse("behind", options_.max_activity_age, "limits.max_activity_age_days");
  }
  return absl::OkStatus();
}

absl::Status ClassroomEngine::StartActivity(const Caller& caller,
                                            const v1::StartActivityRequest& req,
                                            v1::StartActivityResponse* out) {
  if (absl::Status s = CheckRequestLimits(req); !s.ok()) return s;
  if (absl::Status s = caller.CheckClassroom(req.classroom_id()); !s.ok()) return s;
  if (absl::Status s = caller.CheckRobot(req.robot_id()); !s.ok()) return s;
  if (req.kind() < v1::ACTIVITY_KIND_SONG || req.kind() > v1::ACTIVITY_KIND_IDLE) {
    return absl::InvalidArgumentError(absl::StrCat(
        "kind = ", req.kind(), " is not one of song, game, give_and_take, idle (1-4)"));
  }
  if (!req.has_start_time()) return absl::InvalidArgumentError("start_time is missing");
  if (absl::Status s = CheckActivityTime(req.start_time(), "start_time"); !s.ok()) return s;
  analytics::Activity a;
  a.classroom = req.classroom_id();
  a.robot = req.robot_id();
  a.name = req.name();
  a.kind = static_cast<analytics::ActivityKind>(req.kind());
  a.start = ToTime(req.start_time());
  auto started = store_->StartActivity(a);
  if (!started.ok()) return started.status();
  out->set_activity_id(started->id);
  return absl::OkStatus();
}

absl::Status ClassroomEngine::EndActivity(const Caller& caller, const v1::EndActivityRequest& req,
                                          v1::EndActivityResponse* out) {
  if (absl::Status s = CheckRequestLimits(req); !s.ok()) return s;
  auto id = ParseActivityId(req.activity_id());
  if (!id.ok()) return id.status();
  if (!req.has_end_time()) return absl::InvalidArgumentError("end_time is missing");
  if (absl::Status s = CheckActivityTime(req.end_time(), "end_time"); !s.ok()) return s;
  // Only an activity of the caller's own classrooms and robots.
  auto activity = store_->GetActivity(*id);
  if (!activity.ok()) return activity.status();
  if (absl::Status s = caller.CheckClassroom(activity->classroom); !s.ok()) return s;
  if (absl::Status s = caller.CheckRobot(activity->robot); !s.ok()) return s;
  auto ended = store_->EndActivity(*id, ToTime(req.end_time()));
  if (!ended.ok()) return ended.status();
  ToProto(*ended, out->mutable_activity());
  return absl::OkStatus();
}

absl::Status ClassroomEngine::ListActivities(const Caller& caller,
                                             const v1::ListActivitiesRequest& req,
                                             v1::ListActivitiesResponse* out) {
  if (absl::Status s = CheckRequestLimits(req); !s.ok()) return s;
  if (absl::Status s = caller.CheckClassroom(req.classroom_id()); !s.ok()) return s;
  auto range = ToRange(req.range());
  if (!range.ok()) return range.status();
  if (absl::Status s = CheckClassroomKnown(store_, req.classroom_id()); !s.ok()) return s;
  auto acts = store_->ListActivities(req.classroom_id(), *range, req.name(),
                                     /*count_sightings=*/true);
  if (!acts.ok()) return acts.status();
  if (absl::Status s =
          CheckListed(static_cast<int64_t>(acts->size()), "activities", kMaxListedActivities,
                      "narrow range (or filter by name) and ask again");
      !s.ok()) {
    return s;
  }
  for (const ActivityRecord& a : *acts) ToProto(a, out->add_activities());
  return absl::OkStatus();
}

}  // namespace rubi::server
