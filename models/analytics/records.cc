#include "models/analytics/records.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace rubi::analytics {
namespace {

constexpr std::array<const char*, kNumChannels> kChannelNames = {
    "anger", "disgust", "fear", "joy", "sadness", "surprise", "neutral"};

std::string TimeText(absl::Time t) {
  if (t == absl::InfiniteFuture()) return "open";
  if (t == absl::InfinitePast()) return "-inf";
  return absl::FormatTime(absl::RFC3339_full, t, absl::UTCTimeZone());
}

}  // namespace

const char* ChannelName(Channel channel) { return kChannelNames[static_cast<int>(channel)]; }

absl::StatusOr<Channel> ParseChannel(std::string_view name) {
  for (int i = 0; i < kNumChannels; ++i) {
    if (name == kChannelNames[i]) return static_cast<Channel>(i);
  }
  return absl::InvalidArgumentError(absl::StrCat("channel '", std::string(name), "' is not one of ",
                                                 absl::StrJoin(kChannelNames, ", ")));
}

const char* ActivityKindName(ActivityKind kind) {
  switch (kind) {
    case ActivityKind::kSong:
      return "song";
    case ActivityKind::kGame:
      return "game";
    case ActivityKind::kGiveAndTake:
      return "give_and_take";
    case ActivityKind::kIdle:
      return "idle";
  }
  return "?";
}

absl::StatusOr<ActivityKind> ParseActivityKind(std::string_view name) {
  for (ActivityKind k : {ActivityKind::kSong, ActivityKind::kGame, ActivityKind::kGiveAndTake,
                         ActivityKind::kIdle}) {
    if (name == ActivityKindName(k)) return k;
  }
  return absl::InvalidArgumentError(absl::StrCat(
      "activity kind '", std::string(name), "' is not one of song, game, give_and_take, idle"));
}

absl::Status ValidateTimeRange(const TimeRange& range) {
  if (range.from > range.to) {
    return absl::InvalidArgumentError(absl::StrCat("time range is reversed: start ",
                                                   TimeText(range.from), " is after end ",
                                                   TimeText(range.to)));
  }
  return absl::OkStatus();
}

bool CountsInRange(const Activity& activity, const TimeRange& range) {
  if (!activity.ended()) return false;
  if (activity.start == activity.end) return range.Contains(activity.start);
  return activity.start < range.to && activity.end > range.from;
}

double ClippedSeconds(const Activity& activity, const TimeRange& range) {
  if (!activity.ended()) return 0.0;
  const absl::Time lo = std::max(activity.start, range.from);
  const absl::Time hi = std::min(activity.end, range.to);
  return hi > lo ? absl::ToDoubleSeconds(hi - lo) : 0.0;
}

absl::Status ValidateNewActivity(const Activity& candidate,
                                 std::span<const Activity> robot_activities) {
  if (candidate.classroom.empty()) return absl::InvalidArgumentError("classroom_id is empty");
  if (candidate.robot.empty()) return absl::InvalidArgumentError("robot_id is empty");
  if (candidate.name.empty()) return absl::InvalidArgumentError("activity name is empty");
  if (candidate.start == absl::InfiniteFuture() || candidate.start == absl::InfinitePast()) {
    return absl::InvalidArgumentError("start_time is missing");
  }
  for (const Activity& a : robot_activities) {
    if (!a.ended()) {
      return absl::FailedPreconditionError(
          absl::StrCat("robot '", candidate.robot, "' already runs activity ", a.id, " ('", a.name,
                       "', started ", TimeText(a.start), "); end it first"));
    }
    if (candidate.start >= a.start && candidate.start < a.end) {
      return absl::FailedPreconditionError(absl::StrCat(
          "start_time ", TimeText(candidate.start), " falls inside activity ", a.id, " (",
          TimeText(a.start), " to ", TimeText(a.end), ") of robot '", candidate.robot, "'"));
    }
    if (a.start > candidate.start) {
      return absl::FailedPreconditionError(
          absl::StrCat("start_time ", TimeText(candidate.start), " is before activity ", a.id,
                       " (starting ", TimeText(a.start), ") of robot '", candidate.robot,
                       "'; activities of one robot cannot overlap"));
    }
  }
  return absl::OkStatus();
}

absl::Status ValidateEndActivity(const Activity& activity, absl::Time end) {
  if (activity.ended()) {
    return absl::FailedPreconditionError(
        absl::StrCat("activity ", activity.id, " already ended at ", TimeText(activity.end)));
  }
  if (end == absl::InfiniteFuture() || end == absl::InfinitePast()) {
    return absl::InvalidArgumentError("end_time is missing");
  }
  if (end < activity.start) {
    return absl::InvalidArgumentError(absl::StrCat("end_time ", TimeText(end),
                                                   " is before the start of activity ", activity.id,
                                                   " (", TimeText(activity.start), ")"));
  }
  return absl::OkStatus();
}

const Activity* FindActivityAt(std::span<const Activity> robot_activities, absl::Time t) {
  for (const Activity& a : robot_activities) {
    if (t >= a.start && t < a.end) return &a;
  }
  return nullptr;
}

}  // namespace rubi::analytics
