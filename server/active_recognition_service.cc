#include "server/active_recognition_service.h"

#include "server/client_limits.h"
#include "server/episode_stream.h"
#include "server/status.h"

namespace rubi::server {

grpc::ServerUnaryReactor* ActiveRecognitionService::Finish(grpc::CallbackServerContext* context,
                                                           Method method, absl::Time started,
                                                           const absl::Status& status) {
  grpc::Status grpc_status = ToGrpcStatus(status);
  metrics_->RecordRpc(method, grpc_status.error_code(), absl::Now() - started);
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  reactor->Finish(grpc_status);
  return reactor;
}

grpc::ServerUnaryReactor* ActiveRecognitionService::StartEpisode(
    grpc::CallbackServerContext* context, const v1::StartEpisodeRequest* request,
    v1::StartEpisodeResponse* response) {
  if (auto* r =
          DenyUnary(*auth_, context, Audience::kRobot, "rubi.v1.ActiveRecognition/StartEpisode")) {
    return r;
  }
  absl::Time started = absl::Now();
  absl::Status status =
      handlers_->StartEpisode(*request, Access::kUnary, response, ClientKeyOf(*auth_, *context));
  // A load balancer learns which replica holds the episode from this header
  // (deploy/haproxy/haproxy.cfg) and routes the client's later calls, which
  // carry it as request metadata, to the same replica.
  if (status.ok()) context->AddInitialMetadata(kEpisodeIdMetadata, response->episode_id());
  return Finish(context, Method::kStartEpisode, started, status);
}

grpc::ServerUnaryReactor* ActiveRecognitionService::Observe(grpc::CallbackServerContext* context,
                                                            const v1::ObserveRequest* request,
                                                            v1::ObserveResponse* response) {
  if (auto* r = DenyUnary(*auth_, context, Audience::kRobot, "rubi.v1.ActiveRecognition/Observe"))
    return r;
  absl::Time started = absl::Now();
  return Finish(context, Method::kObserve, started,
                handlers_->Observe(*request, request->episode_id(), Access::kUnary, response));
}

grpc::ServerUnaryReactor* ActiveRecognitionService::EndEpisode(grpc::CallbackServerContext* context,
                                                               const v1::EndEpisodeRequest* request,
                                                               v1::EndEpisodeResponse* response) {
  if (auto* r =
          DenyUnary(*auth_, context, Audience::kRobot, "rubi.v1.ActiveRecognition/EndEpisode")) {
    return r;
  }
  absl::Time started = absl::Now();
  return Finish(
      context, Method::kEndEpisode, started,
      handlers_->EndEpisode(request->episode_id(), Access::kUnary, EndReason::kEnded, response));
}

grpc::ServerUnaryReactor* ActiveRecognitionService::GetModelInfo(
    grpc::CallbackServerContext* context, const v1::GetModelInfoRequest* request,
    v1::GetModelInfoResponse* response) {
  if (auto* r = DenyUnary(*auth_, context, Audience::kAnyRole,
                          "rubi.v1.ActiveRecognition/GetModelInfo")) {
    return r;
  }
  absl::Time started = absl::Now();
  return Finish(context, Method::kGetModelInfo, started,
                handlers_->GetModelInfo(*request, response));
}

grpc::ServerBidiReactor<v1::EpisodeStreamRequest, v1::EpisodeStreamResponse>*
ActiveRecognitionService::StreamEpisode(grpc::CallbackServerContext* context) {
  if (auto* r = DenyBidi<v1::EpisodeStreamRequest, v1::EpisodeStreamResponse>(
          *auth_, context, Audience::kRobot, "rubi.v1.ActiveRecognition/StreamEpisode")) {
    return r;
  }
  auto env = OpenStream(streams_, ClientKeyOf(*auth_, *context), metrics_);
  if (!env.ok()) {
    metrics_->RecordRpc(Method::kStreamEpisode, ToGrpcStatus(env.status()).error_code(),
                        absl::ZeroDuration());
    return new RejectedBidiReactor<v1::EpisodeStreamRequest, v1::EpisodeStreamResponse>(
        env.status());
  }
  return new EpisodeStreamReactor(handlers_, metrics_, *std::move(env));
}

}  // namespace rubi::server
