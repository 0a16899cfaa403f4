// rubi.v1.Classroom: activities a robot reports (classroom.proto), stored in
// the activities table of rubid's SQLite file (FaceStore migration v2).
//
// Contract:
// - Validation follows models/analytics/records.h (ValidateNewActivity,
//   ValidateEndActivity) run inside one IMMEDIATE transaction, so two robots'
//   concurrent calls cannot both pass the overlap check; on error nothing is
//   written.
// - A classroom is known once someone is enrolled in it or it has an
//   activity; StartActivity and ListActivities on an unknown one are
//   NOT_FOUND. Activity ids on the wire are "a_<n>".
// - Helpers shared with the analytics service: ToTime / ToRange convert the
//   wire types (a missing bound is open) and LoadActivities reads a
//   classroom's activities overlapping a range.
#ifndef RUBI_SERVER_CLASSROOM_SERVICE_H_
#define RUBI_SERVER_CLASSROOM_SERVICE_H_

#include <sqlite3.h>

#include <vector>

#include "absl/status/statusor.h"
#include "models/analytics/records.h"
#include "rubi/v1/classroom.grpc.pb.h"
#include "server/auth.h"
#include "server/face_store.h"

namespace rubi::server {

absl::Time ToTime(const google::protobuf::Timestamp& ts);
void FromTime(absl::Time t, google::protobuf::Timestamp* ts);
// INVALID_ARGUMENT for a reversed range (message names both bounds).
absl::StatusOr<analytics::TimeRange> ToRange(const v1::TimeRange& range);
absl::StatusOr<int64_t> ParseActivityId(const std::string& id);
// NOT_FOUND naming the classroom when nobody is enrolled and no activity exists.
absl::Status CheckClassroomKnown(sqlite3* db, const std::string& classroom);
// Activities of the classroom overlapping the range (open ones included),
// oldest first; `name` filters when non-empty.
absl::StatusOr<std::vector<analytics::Activity>> LoadActivities(sqlite3* db,
                                                                const std::string& classroom,
                                                                const analytics::TimeRange& range,
                                                                const std::string& name = "");

class ClassroomService final : public v1::Classroom::Service {
 public:
  ClassroomService(FaceStore* store, const Authenticator* auth) : store_(store), auth_(auth) {}

  grpc::Status StartActivity(grpc::ServerContext* ctx, const v1::StartActivityRequest* req,
                             v1::StartActivityResponse* resp) override;
  grpc::Status EndActivity(grpc::ServerContext* ctx, const v1::EndActivityRequest* req,
                           v1::EndActivityResponse* resp) override;
  grpc::Status ListActivities(grpc::ServerContext* ctx, const v1::ListActivitiesRequest* req,
                              v1::ListActivitiesResponse* resp) override;

 private:
  FaceStore* store_;
  const Authenticator* auth_;
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_CLASSROOM_SERVICE_H_
