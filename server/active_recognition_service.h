// ActiveRecognitionService: rubi.v1.ActiveRecognition on gRPC's callback API.
// Unary calls are computed inline on the gRPC thread (microseconds, never
// blocking) and finished immediately; StreamEpisode gets one
// EpisodeStreamReactor per stream (server/episode_stream.h). The request
// bodies live in server/handlers.h; this layer only times the call, records
// its metrics and maps the status (server/status.h). Every call first passes
// the credentials check (server/auth.h): episodes are robot-facing,
// GetModelInfo is open to any role.
#ifndef RUBI_SERVER_ACTIVE_RECOGNITION_SERVICE_H_
#define RUBI_SERVER_ACTIVE_RECOGNITION_SERVICE_H_

#include "rubi/v1/active_recognition.grpc.pb.h"
#include "server/auth.h"
#include "server/handlers.h"
#include "server/metrics.h"
#include "server/stream_registry.h"

namespace rubi::server {

// Episode affinity behind a load balancer (docs/deployment.md): StartEpisode
// answers with the new id in this initial-metadata header; clients send it
// as request metadata on Observe and EndEpisode.
inline constexpr char kEpisodeIdMetadata[] = "rubi-episode-id";

class ActiveRecognitionService final : public v1::ActiveRecognition::CallbackService {
 public:
  // `streams`: the per-client stream cap and idle sweep StreamEpisode
  // streams get (server/stream_registry.h); default: neither.
  ActiveRecognitionService(Handlers* handlers, Metrics* metrics, const Authenticator* auth,
                           StreamEnv streams = {})
      : handlers_(handlers), metrics_(metrics), auth_(auth), streams_(std::move(streams)) {}

  grpc::ServerUnaryReactor* StartEpisode(grpc::CallbackServerContext* context,
                                         const v1::StartEpisodeRequest* request,
                                         v1::StartEpisodeResponse* response) override;
  grpc::ServerUnaryReactor* Observe(grpc::CallbackServerContext* context,
                                    const v1::ObserveRequest* request,
                                    v1::ObserveResponse* response) override;
  grpc::ServerUnaryReactor* EndEpisode(grpc::CallbackServerContext* context,
                                       const v1::EndEpisodeRequest* request,
                                       v1::EndEpisodeResponse* response) override;
  grpc::ServerUnaryReactor* GetModelInfo(grpc::CallbackServerContext* context,
                                         const v1::GetModelInfoRequest* request,
                                         v1::GetModelInfoResponse* response) override;
  grpc::ServerBidiReactor<v1::EpisodeStreamRequest, v1::EpisodeStreamResponse>* StreamEpisode(
      grpc::CallbackServerContext* context) override;

 private:
  // Finishes a unary call with `status` and records it.
  grpc::ServerUnaryReactor* Finish(grpc::CallbackServerContext* context, Method method,
                                   absl::Time started, const absl::Status& status);

  Handlers* handlers_;
  Metrics* metrics_;
  const Authenticator* auth_;
  const StreamEnv streams_;
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_ACTIVE_RECOGNITION_SERVICE_H_
