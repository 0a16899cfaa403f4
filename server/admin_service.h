// AdminService: rubi.v1.Admin (admin.proto) on gRPC's callback API. Admits
// admin credentials only (Audience::kAdmin; robots and teachers get
// PERMISSION_DENIED), then runs the body (server/lifecycle_engine.h) on the
// store's worker pool with the admitted Caller, whose name goes into the
// audit log, and records rubi_rpc_* for every call.
#ifndef RUBI_SERVER_ADMIN_SERVICE_H_
#define RUBI_SERVER_ADMIN_SERVICE_H_

#include "rubi/v1/admin.grpc.pb.h"
#include "server/auth.h"
#include "server/lifecycle_engine.h"
#include "server/metrics.h"
#include "server/worker_pool.h"

namespace rubi::server {

class AdminService final : public v1::Admin::CallbackService {
 public:
  AdminService(LifecycleEngine* engine, WorkerPool* pool, Metrics* metrics,
               const Authenticator* auth)
      : engine_(engine), pool_(pool), metrics_(metrics), auth_(auth) {}

  grpc::ServerUnaryReactor* PurgeExpired(grpc::CallbackServerContext* context,
                                         const v1::PurgeExpiredRequest* request,
                                         v1::PurgeResponse* response) override;
  grpc::ServerUnaryReactor* PurgeClassroom(grpc::CallbackServerContext* context,
                                           const v1::PurgeClassroomRequest* request,
                                           v1::PurgeResponse* response) override;
  grpc::ServerUnaryReactor* ExportPerson(grpc::CallbackServerContext* context,
                                         const v1::ExportPersonRequest* request,
                                         v1::ExportPersonResponse* response) override;
  grpc::ServerUnaryReactor* ListAuditLog(grpc::CallbackServerContext* context,
                                         const v1::ListAuditLogRequest* request,
                                         v1::ListAuditLogResponse* response) override;

 private:
  LifecycleEngine* engine_;
  WorkerPool* pool_;
  Metrics* metrics_;
  const Authenticator* auth_;
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_ADMIN_SERVICE_H_
