#include "server/classroom_service.h"

#include "server/offload.h"

namespace rubi::server {

grpc::ServerUnaryReactor* ClassroomService::StartActivity(grpc::CallbackServerContext* context,
                                                          const v1::StartActivityRequest* request,
                                                          v1::StartActivityResponse* response) {
  auto caller = auth_->Admit(*context, Audience::kRobot, "rubi.v1.Classroom/StartActivity");
  if (!caller.ok()) return FinishDenied(context, caller.status());
  ClassroomEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kStartActivity,
                      [engine, request, response, caller = *std::move(caller)] {
                        return engine->StartActivity(caller, *request, response);
                      });
}

grpc::ServerUnaryReactor* ClassroomService::EndActivity(grpc::CallbackServerContext* context,
                                                        const v1::EndActivityRequest* request,
                                                        v1::EndActivityResponse* response) {
  auto caller = auth_->Admit(*context, Audience::kRobot, "rubi.v1.Classroom/EndActivity");
  if (!caller.ok()) return FinishDenied(context, caller.status());
  ClassroomEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kEndActivity,
                      [engine, request, response, caller = *std::move(caller)] {
                        return engine->EndActivity(caller, *request, response);
                      });
}

grpc::ServerUnaryReactor* ClassroomService::ListActivities(grpc::CallbackServerContext* context,
                                                           const v1::ListActivitiesRequest* request,
                                                           v1::ListActivitiesResponse* response) {
  auto caller = auth_->Admit(*context, Audience::kTeacher, "rubi.v1.Classroom/ListActivities");
  if (!caller.ok()) return FinishDenied(context, caller.status());
  ClassroomEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kListActivities,
                      [engine, request, response, caller = *std::move(caller)] {
                        return engine->ListActivities(caller, *request, response);
                      });
}

}  // namespace rubi::server
