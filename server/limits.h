// Limits on everything a client sends, and the one way client values reach
// the logs. docs/configuration.md ("Limits") has the table; this header is
// the single definition the engines (server/*_engine.cc, handlers.cc) check
// against, so no limit is written twice.
//
// Contract:
// - Every string a client sends has a byte limit: ids (classroom, robot,
//   camera, activity, person, sighting, episode, model, policy) kMaxIdBytes,
//   names (people, activities, judges, the activity names a judge ranks)
//   kMaxNameBytes. Every repeated field and map has a count limit below.
//   Both are checked before any work proportional to the value is done (no
//   judge pair is computed, no image decoded, nothing stored), and a refusal
//   is INVALID_ARGUMENT - the request is malformed whatever the daemon's
//   state - with a message naming the field, its size and the limit:
//   "judges has 4000 entries; the limit is 64".
// - Times a robot reports (an activity's start and end, a frame's capture
//   time) may not be ahead of the daemon's clock by more than
//   faces.max_clock_skew_seconds (default 300 s): INVALID_ARGUMENT naming
//   the field, the time, the daemon's clock and the limit, so an activity
//   starting in the year 3000 cannot block its robot. The past is bounded
//   only by limits.max_activity_age_days (0 = unbounded, the default:
//   recorded sessions are imported with their own times).
// - Sizes that depend on the deployment are RESOURCE_EXHAUSTED: the gRPC
//   message size (grpc.max_message_bytes), the pixel limit
//   (faces.max_pixels), the episode capacity, and a list response that
//   would hold more than its cap (kMaxListedActivities, kMaxListedPeople):
//   the message says how many matched and how to narrow the request.
// - Error messages never echo more than kMaxEchoBytes of a client's value,
//   escaped (EchoValue), so a refusal stays small and printable.
// - LogSafe: every client-supplied value that reaches spdlog goes through
//   it: C-escaped (a newline becomes \n, so it cannot start a forged log
//   line) and cut to kMaxLogValueBytes.
#ifndef RUBI_SERVER_LIMITS_H_
#define RUBI_SERVER_LIMITS_H_

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace rubi::server {

// ---- strings (bytes) ----
// Ids: classroom_id, robot_id, camera_id, activity_id, person_id,
// sighting_id, episode_id, cluster ids, object model and policy names.
inline constexpr size_t kMaxIdBytes = 128;
// Names: a person's name, an activity's name (and the activity names in
// rankings and filters), a judge's name.
inline constexpr size_t kMaxNameBytes = 200;

// ---- repeated fields and maps (entries) ----
// EnrollPerson / AddImages images.
inline constexpr int kMaxEnrollImages = 100;
// CompareWithRatings: judges, and activities one judge ranks. The judge
// pairs are judges * (judges - 1) / 2 correlations: 64 judges = 2016.
inline constexpr int kMaxJudges = 64;
inline constexpr int kMaxRanksPerJudge = 64;
// LabelCluster sighting_ids (= models/faces' kMaxUnknownClusterFaces).
inline constexpr int kMaxLabelSightings = 5000;
// Observe belief.probabilities: no object model has more labels.
inline constexpr int kMaxBeliefEntries = 4096;

// ---- responses (entries) ----
inline constexpr int kMaxListedActivities = 10000;
inline constexpr int kMaxListedPeople = 10000;
// GetRubiGram: nodes (people seen); the edges are every pair, 124,750 at
// 500 nodes (about 6 MB, under the 8 MiB message limit).
inline constexpr int kMaxRubiGramNodes = 500;
// GetActivityPreferences: distinct activity names in the range.
inline constexpr int kMaxPreferenceActivities = 10000;

// ---- messages and logs ----
inline constexpr size_t kMaxEchoBytes = 64;
inline constexpr size_t kMaxLogValueBytes = 64;

// `value` C-escaped and cut to `max_bytes` of input, with "...(N bytes)"
// when it was cut.
inline std::string EscapeCut(std::string_view value, size_t max_bytes) {
  const bool cut = value.size() > max_bytes;
  std::string out =
      absl::CHexEscape(absl::string_view(value.data(), cut ? max_bytes : value.size()));
  if (cut) absl::StrAppend(&out, "...(", value.size(), " bytes)");
  return out;
}

// A client value in an error message.
inline std::string EchoValue(std::string_view value) { return EscapeCut(value, kMaxEchoBytes); }

// A client value in a log line: one line, bounded.
inline std::string LogSafe(std::string_view value) { return EscapeCut(value, kMaxLogValueBytes); }

// INVALID_ARGUMENT "<field> is N bytes long; the limit is L" when `value`
// is longer than `limit`.
inline absl::Status CheckLength(std::string_view value, std::string_view field, size_t limit) {
  if (value.size() <= limit) return absl::OkStatus();
  return absl::InvalidArgumentError(
      absl::StrFormat("%s is %d bytes long; the limit is %d", field, value.size(), limit));
}
inline absl::Status CheckId(std::string_view value, std::string_view field) {
  return CheckLength(value, field, kMaxIdBytes);
}
inline absl::Status CheckName(std::string_view value, std::string_view field) {
  return CheckLength(value, field, kMaxNameBytes);
}

// INVALID_ARGUMENT "<field> has N entries; the limit is L<hint>".
inline absl::Status CheckCount(int64_t count, std::string_view field, int64_t limit,
                               std::string_view hint = "") {
  if (count <= limit) return absl::OkStatus();
  return absl::InvalidArgumentError(
      absl::StrFormat("%s has %d entries; the limit is %d%s", field, count, limit, hint));
}

// RESOURCE_EXHAUSTED for a list response holding more than `limit` entries.
inline absl::Status CheckListed(int64_t count, std::string_view what, int64_t limit,
                                std::string_view narrow) {
  if (count <= limit) return absl::OkStatus();
  return absl::ResourceExhaustedError(
      absl::StrFormat("%d %s match; a response holds at most %d: %s", count, what, limit, narrow));
}

}  // namespace rubi::server

#endif  // RUBI_SERVER_LIMITS_H_
