// ClassroomEngine: the transport-independent body of rubi.v1.Classroom
// (classroom.proto): validates and translates a request, then one store
// operation (server/store/store.h). ClassroomService calls it from a worker
// pool, never from gRPC's threads.
//
// Contract:
// - Every request: server/limits.h's limits first (CheckRequestLimits:
//   ids kMaxIdBytes, names kMaxNameBytes), INVALID_ARGUMENT naming the field.
// - StartActivity / EndActivity: INVALID_ARGUMENT for a start or end time
//   more than options.max_clock_skew ahead of the clock (an activity in the
//   year 3000 would block its robot) or, when options.max_activity_age is
//   set, further behind it.
// - StartActivity: INVALID_ARGUMENT for a bad kind or missing start time;
//   the store checks, in one transaction serialised per robot, that the
//   classroom is known (someone enrolled or an activity recorded: else
//   NOT_FOUND) and models/analytics/records.h's ValidateNewActivity (no
//   overlap with the robot's activities), so two robots' concurrent calls,
//   through the same replica or two, cannot both pass; on error nothing is
//   written.
// - EndActivity: INVALID_ARGUMENT for a malformed id or missing end time,
//   NOT_FOUND, or ValidateEndActivity's error.
// - ListActivities: NOT_FOUND for an unknown classroom; activities
//   overlapping the range with their sighting counts; RESOURCE_EXHAUSTED
//   when more than kMaxListedActivities match (narrow the range).
// Activity ids on the wire are "a_<n>". Thread-safe.
#ifndef RUBI_SERVER_CLASSROOM_ENGINE_H_
#define RUBI_SERVER_CLASSROOM_ENGINE_H_

#include "absl/status/status.h"
#include "rubi/v1/classroom.pb.h"
#include "server/caller.h"
#include "server/clock.h"
#include "server/store/store.h"

namespace rubi::server {

// NOT_FOUND naming the classroom when `by` finds nothing there;
// INVALID_ARGUMENT when it is empty.
absl::Status CheckClassroomKnown(Store* store, const std::string& classroom,
                                 KnownBy by = KnownBy::kPeopleOrActivities);

struct ClassroomEngineOptions {
  // An activity's start or end may be at most this far ahead of the daemon's
  // clock (faces.max_clock_skew_seconds; server/limits.h).
  absl::Duration max_clock_skew = absl::Seconds(300);
  // And at most this far behind it; zero: unbounded (limits.max_activity_age_days).
  absl::Duration max_activity_age = absl::ZeroDuration();
};

class ClassroomEngine {
 public:
  explicit ClassroomEngine(Store* store, ClassroomEngineOptions options = {},
                           const Clock* clock = SystemClock::Get())
      : store_(store), options_(options), clock_(clock) {}

  absl::Status StartActivity(const Caller& caller, const v1::StartActivityRequest& req,
                             v1::StartActivityResponse* out);
  absl::Status EndActivity(const Caller& caller, const v1::EndActivityRequest& req,
                           v1::EndActivityResponse* out);
  absl::Status ListActivities(const Caller& caller, const v1::ListActivitiesRequest& req,
                              v1::ListActivitiesResponse* out);

 private:
  // INVALID_ARGUMENT when `t` (field `field`) is outside the clock bounds.
  absl::Status CheckActivityTime(const google::protobuf::Timestamp& t, const char* field) const;

  Store* store_;
  ClassroomEngineOptions options_;
  const Clock* clock_;
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_CLASSROOM_ENGINE_H_
