#include "server/perception_stream.h"

namespace rubi::server {

FrameStreamReactor::FrameStreamReactor(FaceEngine* engine, WorkerPool* pool, Metrics* metrics,
                                       v1::DropPolicy default_policy)
    : engine_(engine),
      pool_(pool),
      metrics_(metrics),
      started_at_(absl::Now()),
      default_policy_(default_policy) {
  {
    absl::MutexLock lock(&mu_);
    reading_ = true;
  }
  StartRead(&incoming_);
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

  bool read_more = false;
  std::unique_ptr<v1::Frame> dispatch;
  uint32_t dropped_before = 0;
  {
    absl::MutexLock lock(&mu_);
    reading_ = false;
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
  v1::Frame* raw = frame.release();
  pool_->Submit(
      [this, raw, dropped_before] { Analyze(std::unique_ptr<v1::Frame>(raw), dropped_before); });
}

void FrameStreamReactor::Analyze(std::unique_ptr<v1::Frame> frame, uint32_t dropped_before) {
  outgoing_.Clear();
  const v1::Frame& f = *frame;
  // The answer is written from the completion, i.e. once the frame's
  // sightings are committed; the reactor stays busy_ (so alive) until then.
  engine_->AnalyzeFrameAsync(
      f, &outgoing_, [this, frame = std::move(frame), dropped_before](absl::Status s) {
        if (!s.ok()) {
          outgoing_.Clear();
          outgoing_.set_sequence(frame->sequence());
          outgoing_.set_camera_id(frame->camera_id());
          outgoing_.mutable_error()->set_code(static_cast<int32_t>(s.code()));
          outgoing_.mutable_error()->set_message(std::string(s.message()));
        }
        outgoing_.set_dropped_before(dropped_before);
        StartWrite(&outgoing_);
      });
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
  {
    absl::MutexLock lock(&mu_);
    busy_ = false;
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
  delete this;
}

}  // namespace rubi::server
