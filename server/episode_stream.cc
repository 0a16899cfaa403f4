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

EpisodeStreamReactor::EpisodeStreamReactor(Handlers* handlers, Metrics* metrics)
    : handlers_(handlers), metrics_(metrics), started_at_(absl::Now()) {
  StartRead(&req_);
}

void EpisodeStreamReactor::OnReadDone(bool ok) {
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
  StartRead(&req_);
}

bool EpisodeStreamReactor::Handle() {
  resp_.Clear();
  switch (req_.kind_case()) {
    case v1::EpisodeStreamRequest::kStart: {
      if (!episode_id_.empty()) {
        FinishStream(grpc::Status(grpc::StatusCode::FAILED_PRECONDITION,
                                  absl::StrFormat("this stream already started episode %s; one "
                                                  "stream is one episode, open a new stream",
                                                  episode_id_)));
        return false;
      }
      absl::Status s =
          handlers_->StartEpisode(req_.start(), Access::kStream, resp_.mutable_started());
      if (!s.ok()) {
        FinishStream(ToGrpcStatus(s));
        return false;
      }
      episode_id_ = resp_.started().episode_id();
      return true;
    }
    case v1::EpisodeStreamRequest::kObserve:
    case v1::EpisodeStreamRequest::kEnd: {
      if (episode_id_.empty()) {
        FinishStream(grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                                  "the first message on a StreamEpisode stream must carry start"));
        return false;
      }
      if (ended_) {
        FinishStream(grpc::Status(
            grpc::StatusCode::FAILED_PRECONDITION,
            absl::StrFormat("episode %s was ended on this stream; close the stream", episode_id_)));
        return false;
      }
      const bool observe = req_.kind_case() == v1::EpisodeStreamRequest::kObserve;
      const std::string& id = observe ? req_.observe().episode_id() : req_.end().episode_id();
      if (!id.empty() && id != episode_id_) {
        SetError(absl::InvalidArgumentError(absl::StrFormat(
                     "episode_id \"%s\" is not this stream's episode %s; leave it empty on a "
                     "stream",
                     id.substr(0, 64), episode_id_)),
                 &resp_);
        return true;
      }
      absl::Status s = observe ? handlers_->Observe(req_.observe(), episode_id_, Access::kStream,
                                                    resp_.mutable_observed())
                               : handlers_->EndEpisode(episode_id_, Access::kStream,
                                                       EndReason::kEnded, resp_.mutable_ended());
      if (!s.ok()) {
        SetError(s, &resp_);
      } else if (!observe) {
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
  CloseEpisode();
  final_code_ = status.error_code();
  Finish(status);
}

void EpisodeStreamReactor::CloseEpisode() {
  if (episode_id_.empty() || ended_) return;
  ended_ = true;
  // NOT_FOUND here would mean it is already gone, which is what we want.
  handlers_->EndEpisode(episode_id_, Access::kStream, EndReason::kStreamClosed, nullptr)
      .IgnoreError();
}

void EpisodeStreamReactor::OnDone() {
  CloseEpisode();
  metrics_->RecordRpc(Method::kStreamEpisode, final_code_, absl::Now() - started_at_);
  delete this;
}

}  // namespace rubi::server
