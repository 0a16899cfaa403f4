#include "server/classroom_engine.h"

#include "absl/strings/str_cat.h"
#include "server/proto_time.h"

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

absl::Status ClassroomEngine::StartActivity(const v1::StartActivityRequest& req,
                                            v1::StartActivityResponse* out) {
  if (req.kind() < v1::ACTIVITY_KIND_SONG || req.kind() > v1::ACTIVITY_KIND_IDLE) {
    return absl::InvalidArgumentError(absl::StrCat(
        "kind = ", req.kind(), " is not one of song, game, give_and_take, idle (1-4)"));
  }
  if (!req.has_start_time()) return absl::InvalidArgumentError("start_time is missing");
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

absl::Status ClassroomEngine::EndActivity(const v1::EndActivityRequest& req,
                                          v1::EndActivityResponse* out) {
  auto id = ParseActivityId(req.activity_id());
  if (!id.ok()) return id.status();
  if (!req.has_end_time()) return absl::InvalidArgumentError("end_time is missing");
  auto ended = store_->EndActivity(*id, ToTime(req.end_time()));
  if (!ended.ok()) return ended.status();
  ToProto(*ended, out->mutable_activity());
  return absl::OkStatus();
}

absl::Status ClassroomEngine::ListActivities(const v1::ListActivitiesRequest& req,
                                             v1::ListActivitiesResponse* out) {
  auto range = ToRange(req.range());
  if (!range.ok()) return range.status();
  if (absl::Status s = CheckClassroomKnown(store_, req.classroom_id()); !s.ok()) return s;
  auto acts = store_->ListActivities(req.classroom_id(), *range, req.name(),
                                     /*count_sightings=*/true);
  if (!acts.ok()) return acts.status();
  for (const ActivityRecord& a : *acts) ToProto(a, out->add_activities());
  return absl::OkStatus();
}

}  // namespace rubi::server
