#include "server/admin_service.h"

#include <utility>

#include "server/offload.h"
#include "server/status.h"

namespace rubi::server {
namespace {

// Every Admin method: admit an admin (a denial is finished and recorded like
// any other finished call), then run the engine's method on the query pool.
template <typename Request, typename Response>
grpc::ServerUnaryReactor* Serve(const Authenticator& auth, LifecycleEngine* engine,
                                WorkerPool* pool, Metrics* metrics,
                                grpc::CallbackServerContext* context, Method method,
                                const char* name, const Request* request, Response* response,
                                absl::Status (LifecycleEngine::*run)(const Caller&, const Request&,
                                                                     Response*)) {
  absl::StatusOr<Caller> caller = auth.Admit(*context, Audience::kAdmin, name);
  if (!caller.ok()) {
    metrics->RecordRpc(method, ToGrpcStatus(caller.status()).error_code(), absl::ZeroDuration());
    return FinishDenied(context, caller.status());
  }
  return OffloadUnary(context, pool, metrics, method,
                      [engine, run, caller = *std::move(caller), request, response] {
                        return (engine->*run)(caller, *request, response);
                      });
}

}  // namespace

grpc::ServerUnaryReactor* AdminService::PurgeExpired(grpc::CallbackServerContext* context,
                                                     const v1::PurgeExpiredRequest* request,
                                                     v1::PurgeResponse* response) {
  return Serve(*auth_, engine_, pool_, metrics_, context, Method::kPurgeExpired,
               "rubi.v1.Admin/PurgeExpired", request, response, &LifecycleEngine::PurgeExpired);
}

grpc::ServerUnaryReactor* AdminService::PurgeClassroom(grpc::CallbackServerContext* context,
                                                       const v1::PurgeClassroomRequest* request,
                                                       v1::PurgeResponse* response) {
  return Serve(*auth_, engine_, pool_, metrics_, context, Method::kPurgeClassroom,
               "rubi.v1.Admin/PurgeClassroom", request, response, &LifecycleEngine::PurgeClassroom);
}

grpc::ServerUnaryReactor* AdminService::ExportPerson(grpc::CallbackServerContext* context,
                                                     const v1::ExportPersonRequest* request,
                                                     v1::ExportPersonResponse* response) {
  return Serve(*auth_, engine_, pool_, metrics_, context, Method::kExportPerson,
               "rubi.v1.Admin/ExportPerson", request, response, &LifecycleEngine::ExportPerson);
}

grpc::ServerUnaryReactor* AdminService::ListAuditLog(grpc::CallbackServerContext* context,
                                                     const v1::ListAuditLogRequest* request,
                                                     v1::ListAuditLogResponse* response) {
  return Serve(*auth_, engine_, pool_, metrics_, context, Method::kListAuditLog,
               "rubi.v1.Admin/ListAuditLog", request, response, &LifecycleEngine::ListAuditLog);
}

}  // namespace rubi::server
