// FrameCall: whether the caller of a frame still wants its answer, with no
// gRPC in it (the service fills it from grpc::CallbackServerContext).
//
// A frame is checked when a worker takes it (not analysed when no longer
// wanted), before its sightings go to the store, and by the sighting writer
// right before the transaction that would hold them, so a frame whose call
// was cancelled or whose deadline passed is never stored. The writer asks
// whether the answer can still arrive in time once the transaction is done
// (`answer_by`: now + the last transaction's duration + kAnswerMargin), so
// a frame the client will see as DEADLINE_EXCEEDED is not stored either.
#ifndef RUBI_SERVER_FRAME_CALL_H_
#define RUBI_SERVER_FRAME_CALL_H_

#include <functional>
#include <string_view>

#include "absl/status/status.h"
#include "absl/strings/str_format.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"

namespace rubi::server {

// Allowance for sending the answer after the commit (loopback or LAN).
inline constexpr absl::Duration kAnswerMargin = absl::Milliseconds(5);

struct FrameCall {
  absl::Time received = absl::Now();
  absl::Time deadline = absl::InfiniteFuture();
  std::function<bool()> cancelled;  // null: never

  // OK while the answer is wanted and can be sent by `answer_by`; else
  // CANCELLED or DEADLINE_EXCEEDED saying what was skipped (`stage`: "it
  // was not analysed", "its sightings were not stored").
  absl::Status StillWanted(absl::Time answer_by, std::string_view stage) const {
    // First: gRPC also marks a call cancelled once its deadline passed.
    if (answer_by >= deadline) {
      return absl::DeadlineExceededError(absl::StrFormat(
          "the call's deadline (%.0f ms after rubid received the frame) passed or would pass "
          "before the answer; %s. Give frames a longer deadline, send smaller frames, or add "
          "replicas if rubid is overloaded",
          absl::ToDoubleMilliseconds(deadline - received), stage));
    }
    if (cancelled && cancelled()) {
      return absl::CancelledError(
          absl::StrFormat("the call was cancelled by the client; %s", stage));
    }
    return absl::OkStatus();
  }
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_FRAME_CALL_H_
