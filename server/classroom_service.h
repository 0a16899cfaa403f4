// ClassroomService: rubi.v1.Classroom (classroom.proto) on gRPC's callback
// API. Authorizes (robots start and end activities; any role lists them),
// then runs the body (server/classroom_engine.h) on the store's worker pool
// and records rubi_rpc_* for every call.
#ifndef RUBI_SERVER_CLASSROOM_SERVICE_H_
#define RUBI_SERVER_CLASSROOM_SERVICE_H_

#include "rubi/v1/classroom.grpc.pb.h"
#include "server/auth.h"
#include "server/classroom_engine.h"
#include "server/metrics.h"
#include "server/worker_pool.h"

namespace rubi::server {

class ClassroomService final : public v1::Classroom::CallbackService {
 public:
  ClassroomService(ClassroomEngine* engine, WorkerPool* pool, Metrics* metrics,
                   const Authenticator* auth)
      : engine_(engine), pool_(pool), metrics_(metrics), auth_(auth) {}

  grpc::ServerUnaryReactor* StartActivity(grpc::CallbackServerContext* context,
                                          const v1::StartActivityRequest* request,
                                          v1::StartActivityResponse* response) override;
  grpc::ServerUnaryReactor* EndActivity(grpc::CallbackServerContext* context,
                                        const v1::EndActivityRequest* request,
                                        v1::EndActivityResponse* response) override;
  grpc::ServerUnaryReactor* ListActivities(grpc::CallbackServerContext* context,
                                           const v1::ListActivitiesRequest* request,
                                           v1::ListActivitiesResponse* response) override;

 private:
  ClassroomEngine* engine_;
  WorkerPool* pool_;
  Metrics* metrics_;
  const Authenticator* auth_;
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_CLASSROOM_SERVICE_H_
