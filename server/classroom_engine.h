// ClassroomEngine: the transport-independent body of rubi.v1.Classroom
// (classroom.proto): validates and translates a request, then one store
// operation (server/store/store.h). ClassroomService calls it from a worker
// pool, never from gRPC's threads.
//
// Contract:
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
//   overlapping the range with their sighting counts.
// Activity ids on the wire are "a_<n>". Thread-safe.
#ifndef RUBI_SERVER_CLASSROOM_ENGINE_H_
#define RUBI_SERVER_CLASSROOM_ENGINE_H_

#include "absl/status/status.h"
#include "rubi/v1/classroom.pb.h"
#include "server/store/store.h"

namespace rubi::server {

// NOT_FOUND naming the classroom when `by` finds nothing there;
// INVALID_ARGUMENT when it is empty.
absl::Status CheckClassroomKnown(Store* store, const std::string& classroom,
                                 KnownBy by = KnownBy::kPeopleOrActivities);

class ClassroomEngine {
 public:
  explicit ClassroomEngine(Store* store) : store_(store) {}

  absl::Status StartActivity(const v1::StartActivityRequest& req, v1::StartActivityResponse* out);
  absl::Status EndActivity(const v1::EndActivityRequest& req, v1::EndActivityResponse* out);
  absl::Status ListActivities(const v1::ListActivitiesRequest& req,
                              v1::ListActivitiesResponse* out);

 private:
  Store* store_;
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_CLASSROOM_ENGINE_H_
