#include "server/classroom_service.h"

#include "server/offload.h"

namespace rubi::server {

grpc::ServerUnaryReactor* ClassroomService::StartActivity(grpc::CallbackServerContext* context,
                                                          const v1::StartActivityRequest* request,
                                                          v1::StartActivityResponse* response) {
  if (auto* r = DenyUnary(*auth_, context, Audience::kRobot, "rubi.v1.Classroom/StartActivity")) {
    return r;
  }
  ClassroomEngine* engine = engine_;
  return OffloadUnary(
      context, pool_, metrics_, Method::kStartActivity,
      [engine, request, response] { return engine->StartActivity(*request, response); });
}

grpc::ServerUnaryReactor* ClassroomService::EndActivity(grpc::CallbackServerContext* context,
                                                        const v1::EndActivityRequest* request,
                                                        v1::EndActivityResponse* response) {
  if (auto* r = DenyUnary(*auth_, context, Audience::kRobot, "rubi.v1.Classroom/EndActivity")) {
    return r;
  }
  ClassroomEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kEndActivity, [engine, request, response] {
    return engine->EndActivity(*request, response);
  });
}

grpc::ServerUnaryReactor* ClassroomService::ListActivities(grpc::CallbackServerContext* context,
                                                           const v1::ListActivitiesRequest* request,
                                                           v1::ListActivitiesResponse* response) {
  if (auto* r =
          DenyUnary(*auth_, context, Audience::kAnyRole, "rubi.v1.Classroom/ListActivities")) {
    return r;
  }
  ClassroomEngine* engine = engine_;
  return OffloadUnary(
      context, pool_, metrics_, Method::kListActivities,
      [engine, request, response] { return engine->ListActivities(*request, response); });
}

}  // namespace rubi::server
