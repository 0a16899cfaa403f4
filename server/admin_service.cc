#include "server/admin_service.h"

#include <utility>

#include "server/offload.h"
#include "server/status.h"

namespace rubi::server {
namespace {

// Admits an admin, or finishes the call with the denial (recorded like any
// other finished call) and returns nullopt.
std::optional<Caller> AdmitAdmin(const Authenticator& auth, grpc::CallbackServerContext* context,
                                 Metrics* metrics, Method method, const char* name,
                                 grpc::ServerUnaryReactor** reactor) {
  absl::StatusOr<Caller> caller = auth.Admit(*context, Audience::kAdmin, name);
  if (caller.ok()) return *std::move(caller);
  const grpc::Status status = ToGrpcStatus(caller.status());
  metrics->RecordRpc(method, status.error_code(), absl::ZeroDuration());
  *reactor = context->DefaultReactor();
  (*reactor)->Finish(status);
  return std::nullopt;
}

}  // namespace

grpc::ServerUnaryReactor* AdminService::PurgeExpired(grpc::CallbackServerContext* context,
                                                     const v1::PurgeExpiredRequest* request,
                                                     v1::PurgeResponse* response) {
  grpc::ServerUnaryReactor* denied = nullptr;
  auto caller = AdmitAdmin(*auth_, context, metrics_, Method::kPurgeExpired,
                           "rubi.v1.Admin/PurgeExpired", &denied);
  if (!caller) return denied;
  LifecycleEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kPurgeExpired,
                      [engine, caller = *std::move(caller), request, response] {
                        return engine->PurgeExpired(caller, *request, response);
                      });
}

grpc::ServerUnaryReactor* AdminService::PurgeClassroom(grpc::CallbackServerContext* context,
                                                       const v1::PurgeClassroomRequest* request,
                                                       v1::PurgeResponse* response) {
  grpc::ServerUnaryReactor* denied = nullptr;
  auto caller = AdmitAdmin(*auth_, context, metrics_, Method::kPurgeClassroom,
                           "rubi.v1.Admin/PurgeClassroom", &denied);
  if (!caller) return denied;
  LifecycleEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kPurgeClassroom,
                      [engine, caller = *std::move(caller), request, response] {
                        return engine->PurgeClassroom(caller, *request, response);
                      });
}

grpc::ServerUnaryReactor* AdminService::ExportPerson(grpc::CallbackServerContext* context,
                                                     const v1::ExportPersonRequest* request,
                                                     v1::ExportPersonResponse* response) {
  grpc::ServerUnaryReactor* denied = nullptr;
  auto caller = AdmitAdmin(*auth_, context, metrics_, Method::kExportPerson,
                           "rubi.v1.Admin/ExportPerson", &denied);
  if (!caller) return denied;
  LifecycleEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kExportPerson,
                      [engine, caller = *std::move(caller), request, response] {
                        return engine->ExportPerson(caller, *request, response);
                      });
}

grpc::ServerUnaryReactor* AdminService::ListAuditLog(grpc::CallbackServerContext* context,
                                                     const v1::ListAuditLogRequest* request,
                                                     v1::ListAuditLogResponse* response) {
  grpc::ServerUnaryReactor* denied = nullptr;
  auto caller = AdmitAdmin(*auth_, context, metrics_, Method::kListAuditLog,
                           "rubi.v1.Admin/ListAuditLog", &denied);
  if (!caller) return denied;
  LifecycleEngine* engine = engine_;
  return OffloadUnary(context, pool_, metrics_, Method::kListAuditLog,
                      [engine, caller = *std::move(caller), request, response] {
                        return engine->ListAuditLog(caller, *request, response);
                      });
}

}  // namespace rubi::server
