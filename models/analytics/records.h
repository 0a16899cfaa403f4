// Classroom records: activities (intervals a robot reports) and sightings (a
// face seen in a frame), plus the rules the Classroom service enforces on
// them. Plain values; the SQLite store persists them, this library only
// computes on them.
//
// Contract:
// - Times are absl::Time. An Activity with end == absl::InfiniteFuture() is
//   open; analytics ignore open activities (no defined duration yet - a
//   caller wanting a live view passes a copy with end = now).
// - A TimeRange is half-open [from, to); from > to is INVALID_ARGUMENT.
//   An activity counts in a range when it has ended and overlaps it;
//   ClippedSeconds is its duration inside the range.
// - Sighting.person_id empty = unknown face. Sighting.activity_id empty =
//   seen outside every activity (ignored by per-activity analytics).
// - Channel values are probabilities in [0, 1] (not re-validated here).
#ifndef RUBI_MODELS_ANALYTICS_RECORDS_H_
#define RUBI_MODELS_ANALYTICS_RECORDS_H_

#include <array>
#include <span>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"

namespace rubi::analytics {

// Order and numbering follow rubi.v1.ExpressionChannel minus one, so
// `static_cast<Channel>(proto_value - 1)` converts.
enum class Channel { kAnger, kDisgust, kFear, kJoy, kSadness, kSurprise, kNeutral };
inline constexpr int kNumChannels = 7;
inline constexpr std::array<Channel, kNumChannels> kAllChannels = {
    Channel::kAnger,   Channel::kDisgust,  Channel::kFear,   Channel::kJoy,
    Channel::kSadness, Channel::kSurprise, Channel::kNeutral};

const char* ChannelName(Channel channel);  // "anger" ... "neutral"
// Accepts the names above; INVALID_ARGUMENT otherwise.
absl::StatusOr<Channel> ParseChannel(std::string_view name);

// Numbering follows rubi.v1.ActivityKind (0 = unspecified is not a kind).
enum class ActivityKind { kSong = 1, kGame = 2, kGiveAndTake = 3, kIdle = 4 };
const char* ActivityKindName(ActivityKind kind);  // "song", "game", "give_and_take", "idle"
absl::StatusOr<ActivityKind> ParseActivityKind(std::string_view name);

struct Activity {
  std::string id;
  std::string classroom;
  std::string robot;
  std::string name;
  ActivityKind kind = ActivityKind::kGame;
  absl::Time start;
  absl::Time end = absl::InfiniteFuture();

  bool ended() const { return end != absl::InfiniteFuture(); }
};

struct Sighting {
  std::string person_id;  // empty = unknown
  absl::Time time;
  std::string activity_id;  // empty = outside every activity
  std::string camera;
  std::array<float, kNumChannels> channels{};

  float value(Channel c) const { return channels[static_cast<int>(c)]; }
};

struct TimeRange {
  absl::Time from = absl::InfinitePast();
  absl::Time to = absl::InfiniteFuture();

  bool Contains(absl::Time t) const { return t >= from && t < to; }
};

// INVALID_ARGUMENT naming both bounds when from > to.
absl::Status ValidateTimeRange(const TimeRange& range);

// True when the activity has ended and [start, end) overlaps the range (a
// zero-length activity counts when its start is in the range).
bool CountsInRange(const Activity& activity, const TimeRange& range);

// Seconds of [start, end) inside the range; 0 for open activities.
double ClippedSeconds(const Activity& activity, const TimeRange& range);

// --- Classroom service rules (the store calls these inside its transaction).

// A new activity on a robot, given that robot's existing activities.
// INVALID_ARGUMENT: empty classroom/robot/name, start infinite.
// FAILED_PRECONDITION: the robot has an open activity, or `start` falls in
// [start, end) of an ended one, or an ended one starts after `start` (the
// new activity would overlap it once ended). Messages name the conflict.
absl::Status ValidateNewActivity(const Activity& candidate,
                                 std::span<const Activity> robot_activities);

// Ending `activity` at `end`. FAILED_PRECONDITION when already ended (the
// message gives the recorded end), INVALID_ARGUMENT when end is before start
// or infinite.
absl::Status ValidateEndActivity(const Activity& activity, absl::Time end);

// The activity of `robot_activities` whose [start, end) contains t (open
// activities extend to the future); nullptr when none. Assigns a frame that
// carries no activity id.
const Activity* FindActivityAt(std::span<const Activity> robot_activities, absl::Time t);

}  // namespace rubi::analytics

#endif  // RUBI_MODELS_ANALYTICS_RECORDS_H_
