#include "server/episode_stream.h"

#include "absl/strings/str_format.h"
#include "server/status.h"

namespace rubi::server {
namespace {

void SetError(const absl::Status& status, v1::EpisodeStreamResponse* resp) {
  resp->Clear();
  v1::StreamError* error = resp->mutable_error();
  error->set_code(static_cast<int32_t>(status.code()));
  error->set_message(std::string(status.message()));
}

}  // namespace

EpisodeStreamReactor::EpisodeStreamReactor(Handlers* handlers, Metrics* metrics, StreamEnv env)
    : handlers_(handlers), metrics_(metrics), env_(std::move(env)), started_at_(absl::Now()) {
  {
    absl::MutexLock lock(&mu_);
    reading_ = true;
    waiting_since_ = env_.clock->Now();
  }
  if (env_.registry != nullptr) env_.registry->Add(this);
  StartRead(&req_);
}

std::string EpisodeStreamReactor::EpisodeId() const {
  absl::MutexLock lock(&mu_);
  return episode_id_;
}

void EpisodeStreamReactor::OnReadDone(bool ok) {
  {
    absl::MutexLock lock(&mu_);
    reading_ = false;
    if (finished_) return;  // ended meanwhile (idle sweep); OnDone follows
  }
  if (!ok) {
    // The client half-closed (or the call was cancelled): the stream is over.
    FinishStream(grpc::Status::OK);
    return;
  }
  if (Handle()) StartWrite(&resp_);
}

void EpisodeStreamReactor::OnWriteDone(bool ok) {
  if (!ok) {
    FinishStream(grpc::Status(grpc::StatusCode::CANCELLED, "the client went away"));
    return;
  }
  {
    absl::MutexLock lock(&mu_);
    if (finished_) return;
    reading_ = true;
    waiting_since_ = env_.clock->Now();
  }
  StartRead(&req_);
}

void EpisodeStreamReactor::SweepIdle(absl::Time now) {
  std::string id;
  {
    absl::MutexLock lock(&mu_);
    if (finished_ || !reading_ || now - waiting_since_ < env_.idle_timeout) return;
    finished_ = true;
    final_code_ = grpc::StatusCode::DEADLINE_EXCEEDED;
    id = episode_id_;
  }
  CloseEpisode(EndReason::kExpired);
  metrics_->StreamIdleClosed(IdleStream::kEpisode);
  const double seconds = absl::ToDoubleSeconds(env_.idle_timeout);
  Finish(grpc::Status(
      grpc::StatusCode::DEADLINE_EXCEEDED,
      id.empty() ? absl::StrFormat("no message on this StreamEpisode stream for %g s "
                                   "(episodes.idle_timeout_seconds); the stream was ended",
                                   seconds)
                 : absl::StrFormat("no message on this StreamEpisode stream for %g s "
                                   "(episodes.idle_timeout_seconds); episode %s was ended; open "
                                   "a new stream to start another",
                                   seconds, id)));
}

bool EpisodeStreamReactor::Handle() {
  resp_.Clear();
  switch (req_.kind_case()) {
    case v1::EpisodeStreamRequest::kStart: {
      if (const std::string started = EpisodeId(); !started.empty()) {
        FinishStream(grpc::Status(grpc::StatusCode::FAILED_PRECONDITION,
                                  absl::StrFormat("this stream already started episode %s; one "
                                                  "stream is one episode, open a new stream",
                                                  started)));
        return false;
      }
      absl::Status s = handlers_->StartEpisode(req_.start(), Access::kStream,
                                               resp_.mutable_started(), env_.client);
      if (!s.ok()) {
        FinishStream(ToGrpcStatus(s));
        return false;
      }
      absl::MutexLock lock(&mu_);
      episode_id_ = resp_.started().episode_id();
      return true;
    }
    case v1::EpisodeStreamRequest::kObserve:
    case v1::EpisodeStreamRequest::kEnd: {
      std::string episode_id;
      bool ended = false;
      {
        absl::MutexLock lock(&mu_);
        episode_id = episode_id_;
        ended = ended_;
      }
      if (episode_id.empty()) {
        FinishStream(grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                                  "the first message on a StreamEpisode stream must carry start"));
        return false;
      }
      if (ended) {
        FinishStream(grpc::Status(
            grpc::StatusCode::FAILED_PRECONDITION,
            absl::StrFormat("episode %s was ended on this stream; close the stream", episode_id)));
        return false;
      }
      const bool observe = req_.kind_case() == v1::EpisodeStreamRequest::kObserve;
      const std::string& id = observe ? req_.observe().episode_id() : req_.end().episode_id();
      if (!id.empty() && id != episode_id) {
        SetError(absl::InvalidArgumentError(absl::StrFormat(
                     "episode_id \"%s\" is not this stream's episode %s; leave it empty on a "
                     "stream",
                     id.substr(0, 64), episode_id)),
                 &resp_);
        return true;
      }
      absl::Status s = observe ? handlers_->Observe(req_.observe(), episode_id, Access::kStream,
                                                    resp_.mutable_observed())
                               : handlers_->EndEpisode(episode_id, Access::kStream,
                                                       EndReason::kEnded, resp_.mutable_ended());
      if (!s.ok()) {
        SetError(s, &resp_);
      } else if (!observe) {
        absl::MutexLock lock(&mu_);
        ended_ = true;
      }
      return true;
    }
    case v1::EpisodeStreamRequest::KIND_NOT_SET:
      break;
  }
  FinishStream(grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                            "stream message carries none of start, observe, end"));
  return false;
}

void EpisodeStreamReactor::FinishStream(const grpc::Status& status) {
  {
    absl::MutexLock lock(&mu_);
    if (finished_) return;
    finished_ = true;
    final_code_ = status.error_code();
  }
  CloseEpisode(EndReason::kStreamClosed);
  Finish(status);
}

void EpisodeStreamReactor::CloseEpisode(EndReason reason) {
  std::string id;
  {
    absl::MutexLock lock(&mu_);
    if (episode_id_.empty() || ended_) return;
    ended_ = true;
    id = episode_id_;
  }
  // NOT_FOUND here would mean it is already gone, which is what we want.
  handlers_->EndEpisode(id, Access::kStream, reason, nullptr).IgnoreError();
}

void EpisodeStreamReactor::OnDone() {
  CloseEpisode(EndReason::kStreamClosed);
  grpc::StatusCode code;
  {
    absl::MutexLock lock(&mu_);
    code = final_code_;
  }
  metrics_->RecordRpc(Method::kStreamEpisode, code, absl::Now() - started_at_);
  if (env_.limits != nullptr) env_.limits->Release(env_.client);
  if (env_.registry != nullptr) env_.registry->Remove(this);
  Unref();
}

}  // namespace rubi::server
