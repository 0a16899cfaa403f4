// EpisodeStreamReactor: one StreamEpisode call, which is one episode.
//
// Protocol (see the proto): the first message must be `start`; then
// `observe` messages (episode_id empty or equal to the stream's) and an
// optional `end`. Every message gets exactly one response, in order: reads
// and writes strictly alternate, so there is never more than one outstanding
// operation from gRPC's side; the idle sweep (below) is the one other
// thread, so the reactor's state is under mu_.
//   - A failed start finishes the stream with the start's status (there is no
//     episode to continue with).
//   - A bad observe/end is answered with a StreamError; the stream goes on.
//   - Protocol violations finish the stream: no start first or an empty
//     message -> INVALID_ARGUMENT; a second start, or anything after end ->
//     FAILED_PRECONDITION.
//   - When the stream ends for any reason (client half-close, cancellation,
//     error) an episode that is still open is closed with reason
//     stream_closed.
//   - Idle timeout (episodes.idle_timeout_seconds, as for unary episodes):
//     while rubid waits for the client's next message, RubidServer's reaper
//     (StreamRegistry::Sweep) ends a stream that sent nothing for the
//     timeout with DEADLINE_EXCEEDED ("no message for N s; episode ... was
//     ended"), closing its episode as expired, so idle streams do not hold
//     episode capacity forever. Time spent answering does not count.
//   - The stream holds one of its client's limits.streams_per_client slots
//     and its episode counts against limits.episodes_per_client; both are
//     released when it ends.
// The reactor is reference counted (StreamRegistry::Member) and deleted
// after OnDone once no sweep holds it.
#ifndef RUBI_SERVER_EPISODE_STREAM_H_
#define RUBI_SERVER_EPISODE_STREAM_H_

#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "grpcpp/grpcpp.h"
#include "rubi/v1/active_recognition.pb.h"
#include "server/handlers.h"
#include "server/metrics.h"
#include "server/stream_registry.h"

namespace rubi::server {

class EpisodeStreamReactor final
    : public grpc::ServerBidiReactor<v1::EpisodeStreamRequest, v1::EpisodeStreamResponse>,
      public StreamRegistry::Member {
 public:
  EpisodeStreamReactor(Handlers* handlers, Metrics* metrics, StreamEnv env = {});

  void OnReadDone(bool ok) override;
  void OnWriteDone(bool ok) override;
  void OnDone() override;
  void SweepIdle(absl::Time now) override;

 private:
  // Handles req_ into resp_. Returns false when it finished the stream.
  bool Handle();
  void FinishStream(const grpc::Status& status);
  void CloseEpisode(EndReason reason);
  std::string EpisodeId() const;

  Handlers* handlers_;
  Metrics* metrics_;
  const StreamEnv env_;
  absl::Time started_at_;
  // Touched by the read/write path only (one operation at a time).
  v1::EpisodeStreamRequest req_;
  v1::EpisodeStreamResponse resp_;

  mutable absl::Mutex mu_;
  std::string episode_id_ ABSL_GUARDED_BY(mu_);  // empty until started
  bool ended_ ABSL_GUARDED_BY(mu_) = false;      // `end` sent, or closed by the stream
  bool reading_ ABSL_GUARDED_BY(mu_) = false;    // waiting for the client's next message
  absl::Time waiting_since_ ABSL_GUARDED_BY(mu_);
  bool finished_ ABSL_GUARDED_BY(mu_) = false;
  grpc::StatusCode final_code_ ABSL_GUARDED_BY(mu_) = grpc::StatusCode::OK;
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_EPISODE_STREAM_H_
