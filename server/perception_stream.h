// FrameStreamReactor: one StreamFrames call. Frames in, one analysis out per
// analysed frame, in arrival order.
//
// Backpressure (the proto's contract): at most one frame is analysed (on the
// WorkerPool) and at most one more waits. The drop policy comes from the
// first frame (UNSPECIFIED: the daemon's faces.stream_drop_policy):
//   - DROP_OLDEST: reading never stops; a frame arriving while one already
//     waits replaces it, and the replaced frames are counted in the next
//     analysis's dropped_before (and rubi_stream_frames_dropped_total).
//   - WAIT: once a frame waits, no read is posted until the analysing one is
//     written, so HTTP/2 flow control makes the client's writes block.
// A bad frame is answered with an analysis carrying `error`; the stream goes
// on. After the client half-closes, the analysing and waiting frames are
// still answered, then the stream finishes OK.
//
// Tracks: the stream keeps one face tracker per camera id (StreamTracks,
// server/face_engine.h), so FaceAnalysis.track_id is stable per camera and
// stream while the face stays in view.
//
// Sightings: the answer is written once the frame's sightings are committed
// (FaceEngine::AnalyzeFrameAsync; the store group-commits frames of all
// streams and AnalyzeFrame calls). One stream keeps one frame in analysis at
// a time - its frames are answered in order and its commit is short next to
// its analysis - so the sharing is across streams (docs/analytics.md).
//
// Threads: reads/writes complete on gRPC threads, analyses run on the pool
// and answers are written from the pool or the store's committer thread;
// the shared state is under mu_, and gRPC operations are started outside it.
// Finish is only called when no analysis is outstanding, so OnDone (which
// deletes the reactor) never races a pool task.
//
// Scheduling and limits: frames go to the pool under the stream's client
// key (fair across clients, server/worker_pool.h); a frame refused because
// limits.frame_queue frames wait is answered with RESOURCE_EXHAUSTED in its
// `error` (FrameQueueFull) and the stream goes on. A frame whose stream was
// cancelled (or passed its deadline) before or during its analysis is not
// stored (server/frame_call.h). The stream holds one of its client's
// limits.streams_per_client slots. With no frame for
// limits.frame_stream_idle_seconds while rubid waits for one, the idle sweep
// ends it with DEADLINE_EXCEEDED. The reactor is reference counted
// (StreamRegistry::Member) and deleted after OnDone once no sweep holds it.
#ifndef RUBI_SERVER_PERCEPTION_STREAM_H_
#define RUBI_SERVER_PERCEPTION_STREAM_H_

#include <memory>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "grpcpp/grpcpp.h"
#include "rubi/v1/perception.pb.h"
#include "server/caller.h"
#include "server/face_engine.h"
#include "server/frame_call.h"
#include "server/metrics.h"
#include "server/stream_registry.h"
#include "server/worker_pool.h"

namespace rubi::server {

// The FrameCall of a frame on `context` (null: always wanted).
FrameCall FrameCallOf(grpc::CallbackServerContext* context);
// RESOURCE_EXHAUSTED: `pool`'s limits.frame_queue is full (the replica is
// overloaded; retry with backoff or add replicas).
absl::Status FrameQueueFull(const WorkerPool& pool);

class FrameStreamReactor final : public grpc::ServerBidiReactor<v1::Frame, v1::FrameAnalysis>,
                                 public StreamRegistry::Member {
 public:
  // `caller`: who opened the stream; each frame must be in its scope.
  FrameStreamReactor(FaceEngine* engine, WorkerPool* pool, Metrics* metrics,
                     v1::DropPolicy default_policy, Caller caller,
                     grpc::CallbackServerContext* context = nullptr, StreamEnv env = {});

  void OnReadDone(bool ok) override;
  void OnWriteDone(bool ok) override;
  void OnDone() override;
  void SweepIdle(absl::Time now) override;

 private:
  void Dispatch(std::unique_ptr<v1::Frame> frame, uint32_t dropped_before);
  void Analyze(std::unique_ptr<v1::Frame> frame, uint32_t dropped_before);
  void FinishOnce(const grpc::Status& status);

  FaceEngine* engine_;
  WorkerPool* pool_;
  Metrics* metrics_;
  const absl::Time started_at_;
  v1::DropPolicy default_policy_;
  const Caller caller_;
  grpc::CallbackServerContext* const context_;  // null: frames are always wanted
  const StreamEnv env_;

  // Touched only by the read path (one read outstanding at a time).
  v1::Frame incoming_;
  bool first_ = true;
  v1::DropPolicy policy_ = v1::DROP_POLICY_DROP_OLDEST;
  // Touched only by the write path (one write outstanding at a time).
  v1::FrameAnalysis outgoing_;
  // The stream's face tracks (FaceEngine::AnalyzeFrameAsync); only the one analysing frame uses
  // them.
  StreamTracks tracks_;

  absl::Mutex mu_;
  std::unique_ptr<v1::Frame> waiting_ ABSL_GUARDED_BY(mu_);
  uint32_t dropped_ ABSL_GUARDED_BY(mu_) = 0;  // replaced since the waiting slot was last taken
  bool busy_ ABSL_GUARDED_BY(mu_) = false;     // a frame is analysed or its answer written
  bool reading_ ABSL_GUARDED_BY(mu_) = false;  // a StartRead is outstanding
  bool read_closed_ ABSL_GUARDED_BY(mu_) = false;
  bool finished_ ABSL_GUARDED_BY(mu_) = false;
  absl::Time last_frame_ ABSL_GUARDED_BY(mu_);  // or the last answer, whichever is later
  grpc::StatusCode final_code_ ABSL_GUARDED_BY(mu_) = grpc::StatusCode::OK;
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_PERCEPTION_STREAM_H_
