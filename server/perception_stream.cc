#include "server/perception_stream.h"

#include <chrono>

#include "absl/strings/str_format.h"

namespace rubi::server {

FrameCall FrameCallOf(grpc::CallbackServerContext* context) {
  FrameCall call;
  if (context == nullptr) return call;
  const auto deadline = context->deadline();
  if (deadline != std::chrono::system_clock::time_point::max()) {
    call.deadline = absl::FromChrono(deadline);
  }
  call.cancelled = [context] { return context->IsCancelled(); };
  return call;
}

absl::Status FrameQueueFull(const WorkerPool& pool) {
  return absl::ResourceExhaustedError(absl::StrFormat(
      "this rubid replica is overloaded: %d frames are already waiting for analysis "
      "(limits.frame_queue); retry after a backoff (exponential, with jitter), lower the frame "
      "rate, or add replicas",
      pool.max_queued()));
}

FrameStreamReactor::FrameStreamReactor(FaceEngine* engine, WorkerPool* pool, Metrics* metrics,
                                       v1::DropPolicy default_policy, Caller caller,
                                       grpc::CallbackServerContext* context, StreamEnv env)
    : engine_(engine),
      pool_(pool),
      metrics_(metrics),
      started_at_(absl::Now()),
      default_policy_(default_policy),
      caller_(std::move(caller)),
      context_(context),
      env_(std::move(env)) {
  {
    absl::MutexLock lock(&mu_);
    reading_ = true;
    last_frame_ = env_.clock->Now();
  }
  if (env_.registry != nullptr) env_.registry->Add(this);
  StartRead(&incoming_);
}

void FrameStreamReactor::SweepIdle(absl::Time now) {
  {
    absl::MutexLock lock(&mu_);
    if (finished_ || !reading_ || busy_ || waiting_ || now - last_frame_ < env_.idle_timeout) {
      return;
    }
    finished_ = true;
    final_code_ = grpc::StatusCode::DEADLINE_EXCEEDED;
  }
  metrics_->StreamIdleClosed(IdleStream::kFrames);
  Finish(grpc::Status(
      grpc::StatusCode::DEADLINE_EXCEEDED,
      absl::StrFormat("no frame on this StreamFrames stream for %g s "
                      "(limits.frame_stream_idle_seconds); the stream was ended; open a new one "
                      "to send more frames",
                      absl::ToDoubleSeconds(env_.idle_timeout))));
}

void FrameStreamReactor::OnReadDone(bool ok) {
  if (!ok) {
    // Half-close or cancellation: answer what is in hand, then finish.
    bool finish = false;
    {
      absl::MutexLock lock(&mu_);
      reading_ = false;
      read_closed_ = true;
      finish = !busy_ && !finished_;
    }
    if (finish) FinishOnce(grpc::Status::OK);
    return;
  }
  if (first_) {
    first_ = false;
    policy_ = incoming_.drop_policy() == v1::DROP_POLICY_UNSPECIFIED ? default_policy_
                                                                     : incoming_.drop_policy();
    if (policy_ != v1::DROP_POLICY_WAIT) policy_ = v1::DROP_POLICY_DROP_OLDEST;
  }
  auto frame = std::make_unique<v1::Frame>();
  frame->Swap(&incoming_);
  const absl::Time arrived = env_.clock->Now();

  bool read_more = false;
  std::unique_ptr<v1::Frame> dispatch;
  uint32_t dropped_before = 0;
  {
    absl::MutexLock lock(&mu_);
    reading_ = false;
    last_frame_ = arrived;
    if (finished_) return;
    if (!busy_) {
      busy_ = true;
      dispatch = std::move(frame);
      dropped_before = dropped_;
      dropped_ = 0;
      read_more = true;
    } else if (!waiting_) {
      waiting_ = std::move(frame);
      read_more = policy_ == v1::DROP_POLICY_DROP_OLDEST;  // WAIT: the slot is full, stop
    } else {
      waiting_ = std::move(frame);  // only reachable under DROP_OLDEST
      ++dropped_;
      metrics_->StreamFramesDropped(1);
      read_more = true;
    }
    if (read_more) reading_ = true;
  }
  if (dispatch) Dispatch(std::move(dispatch), dropped_before);
  if (read_more) StartRead(&incoming_);
}

void FrameStreamReactor::Dispatch(std::unique_ptr<v1::Frame> frame, uint32_t dropped_before) {
  // std::function needs a copyable callable: hand the frame over as a raw
  // pointer owned by the task.
  // Frames of all of the client's streams share its turn (server/worker_pool.h).
  v1::Frame* raw = frame.release();
  if (pool_->TrySubmit(env_.client, [this, raw, dropped_before] {
        Analyze(std::unique_ptr<v1::Frame>(raw), dropped_before);
      })) {
    return;
  }
  // Overloaded: this frame is answered with RESOURCE_EXHAUSTED in its
  // `error` and the stream goes on.
  std::unique_ptr<v1::Frame> refused(raw);
  metrics_->FrameShed();
  const absl::Status s = FrameQueueFull(*pool_);
  outgoing_.Clear();
  outgoing_.set_sequence(refused->sequence());
  outgoing_.set_camera_id(refused->camera_id());
  outgoing_.mutable_error()->set_code(static_cast<int32_t>(s.code()));
  outgoing_.mutable_error()->set_message(std::string(s.message()));
  outgoing_.set_dropped_before(dropped_before);
  StartWrite(&outgoing_);
}

void FrameStreamReactor::Analyze(std::unique_ptr<v1::Frame> frame, uint32_t dropped_before) {
  outgoing_.Clear();
  const v1::Frame& f = *frame;
  // A failed frame is answered in its FrameAnalysis.error; the stream goes on.
  auto reply = [this, dropped_before](const v1::Frame& answered, const absl::Status& s) {
    if (!s.ok()) {
      outgoing_.Clear();
      outgoing_.set_sequence(answered.sequence());
      outgoing_.set_camera_id(answered.camera_id());
      outgoing_.mutable_error()->set_code(static_cast<int32_t>(s.code()));
      outgoing_.mutable_error()->set_message(std::string(s.message()));
    }
    outgoing_.set_dropped_before(dropped_before);
    StartWrite(&outgoing_);
  };
  if (absl::Status denied = CheckFrameScope(caller_, f); !denied.ok()) {
    reply(f, denied);
    return;
  }
  // The answer is written from the completion, i.e. once the frame's
  // sightings are committed; the reactor stays busy_ (so alive) until then.
  engine_->AnalyzeFrameAsync(
      f, &outgoing_, [reply, frame = std::move(frame)](absl::Status s) { reply(*frame, s); },
      FrameCallOf(context_), &tracks_);
}

void FrameStreamReactor::OnWriteDone(bool ok) {
  if (!ok) {
    {
      absl::MutexLock lock(&mu_);
      busy_ = false;
      waiting_.reset();
    }
    FinishOnce(grpc::Status(grpc::StatusCode::CANCELLED, "the client went away"));
    return;
  }
  std::unique_ptr<v1::Frame> dispatch;
  uint32_t dropped_before = 0;
  bool read_more = false, finish = false;
  const absl::Time now = env_.clock->Now();
  {
    absl::MutexLock lock(&mu_);
    busy_ = false;
    last_frame_ = now;  // time spent answering is not idle time
    if (finished_) return;
    if (waiting_) {
      dispatch = std::move(waiting_);
      busy_ = true;
      dropped_before = dropped_;
      dropped_ = 0;
      if (!reading_ && !read_closed_) read_more = reading_ = true;
    } else if (read_closed_) {
      finish = true;
    }
  }
  if (dispatch) Dispatch(std::move(dispatch), dropped_before);
  if (read_more) StartRead(&incoming_);
  if (finish) FinishOnce(grpc::Status::OK);
}

void FrameStreamReactor::FinishOnce(const grpc::Status& status) {
  {
    absl::MutexLock lock(&mu_);
    if (finished_) return;
    finished_ = true;
    final_code_ = status.error_code();
  }
  Finish(status);
}

void FrameStreamReactor::OnDone() {
  grpc::StatusCode code;
  {
    absl::MutexLock lock(&mu_);
    code = final_code_;
  }
  metrics_->RecordRpc(Method::kStreamFrames, code, absl::Now() - started_at_);
  if (env_.limits != nullptr) env_.limits->Release(env_.client);
  if (env_.registry != nullptr) env_.registry->Remove(this);
  Unref();
}

}  // namespace rubi::server
