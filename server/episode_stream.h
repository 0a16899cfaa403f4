// EpisodeStreamReactor: one StreamEpisode call, which is one episode.
//
// Protocol (see the proto): the first message must be `start`; then
// `observe` messages (episode_id empty or equal to the stream's) and an
// optional `end`. Every message gets exactly one response, in order: reads
// and writes strictly alternate, so there is never more than one outstanding
// operation and no locking is needed inside the reactor.
//   - A failed start finishes the stream with the start's status (there is no
//     episode to continue with).
//   - A bad observe/end is answered with a StreamError; the stream goes on.
//   - Protocol violations finish the stream: no start first or an empty
//     message -> INVALID_ARGUMENT; a second start, or anything after end ->
//     FAILED_PRECONDITION.
//   - When the stream ends for any reason (client half-close, cancellation,
//     error) an episode that is still open is closed with reason
//     stream_closed.
// The reactor deletes itself in OnDone.
#ifndef RUBI_SERVER_EPISODE_STREAM_H_
#define RUBI_SERVER_EPISODE_STREAM_H_

#include <string>

#include "absl/time/time.h"
#include "grpcpp/grpcpp.h"
#include "rubi/v1/active_recognition.pb.h"
#include "server/handlers.h"
#include "server/metrics.h"

namespace rubi::server {

class EpisodeStreamReactor final
    : public grpc::ServerBidiReactor<v1::EpisodeStreamRequest, v1::EpisodeStreamResponse> {
 public:
  EpisodeStreamReactor(Handlers* handlers, Metrics* metrics);

  void OnReadDone(bool ok) override;
  void OnWriteDone(bool ok) override;
  void OnDone() override;

 private:
  // Handles req_ into resp_. Returns false when it finished the stream.
  bool Handle();
  void FinishStream(const grpc::Status& status);
  void CloseEpisode();

  Handlers* handlers_;
  Metrics* metrics_;
  absl::Time started_at_;
  v1::EpisodeStreamRequest req_;
  v1::EpisodeStreamResponse resp_;
  std::string episode_id_;  // empty until started
  bool ended_ = false;      // the client sent `end`
  grpc::StatusCode final_code_ = grpc::StatusCode::OK;
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_EPISODE_STREAM_H_
