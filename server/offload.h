// OffloadUnary: how a callback-API unary handler runs a body that may block
// (a store query, an image decode, an enrolment): on a WorkerPool, finishing
// the call from there and recording rubi_rpc_* for it, so gRPC's callback
// threads never block. gRPC keeps the request and response alive until
// Finish.
#ifndef RUBI_SERVER_OFFLOAD_H_
#define RUBI_SERVER_OFFLOAD_H_

#include <functional>

#include "absl/status/status.h"
#include "absl/time/clock.h"
#include "grpcpp/grpcpp.h"
#include "server/metrics.h"
#include "server/status.h"
#include "server/worker_pool.h"

namespace rubi::server {

inline grpc::ServerUnaryReactor* OffloadUnary(grpc::CallbackServerContext* context,
                                              WorkerPool* pool, Metrics* metrics, Method method,
                                              std::function<absl::Status()> body) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const absl::Time started = absl::Now();
  pool->Submit([reactor, metrics, method, started, body = std::move(body)] {
    grpc::Status status = ToGrpcStatus(body());
    metrics->RecordRpc(method, status.error_code(), absl::Now() - started);
    reactor->Finish(status);
  });
  return reactor;
}

}  // namespace rubi::server

#endif  // RUBI_SERVER_OFFLOAD_H_
