// The records rubid's store reads and writes (server/store/store.h), and the
// wire form of their ids. Plain data: no SQL, no gRPC.
//
// Ids on the wire are "p_<n>" (people), "s_<n>" (sightings) and "a_<n>"
// (activities); n is the backend's auto-increment key, never reused after a
// deletion.
#ifndef RUBI_SERVER_STORE_RECORDS_H_
#define RUBI_SERVER_STORE_RECORDS_H_

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "models/analytics/records.h"

namespace rubi::server {

std::string PersonIdString(int64_t id);
std::string SightingIdString(int64_t id);
std::string ActivityIdString(int64_t id);
// INVALID_ARGUMENT naming `field` when `s` is not "p_<n>" / "s_<n>" / "a_<n>".
absl::StatusOr<int64_t> ParsePersonId(std::string_view s, std::string_view field);
absl::StatusOr<int64_t> ParseSightingId(std::string_view s, std::string_view field);
absl::StatusOr<int64_t> ParseActivityId(std::string_view s, std::string_view field = "activity_id");

// The errors both backends (and the engines) report in the same words.
// NOT_FOUND: a classroom where nobody is enrolled and no activity was
// recorded; a sighting that is gone. FAILED_PRECONDITION: a frame whose
// person was deleted while it was analysed.
absl::Status UnknownClassroomError(std::string_view classroom);
absl::Status SightingNotFoundError(int64_t sighting_id);
absl::Status PersonDeletedMeanwhileError(int64_t person_id);

struct PersonRecord {
  int64_t id = 0;
  std::string classroom;
  std::string name;
  std::string role;  // "toddler" | "adult" | "teacher"
  absl::Time enrolled_at;
  int64_t num_features = 0;
};

struct SightingRecord {
  std::optional<int64_t> person_id;  // nullopt = unknown
  std::string classroom, robot, camera, activity_id;
  absl::Time capture_time;
  std::array<float, 4> box{};  // x, y, width, height in frame pixels
  float identity_confidence = 0.0f;
  // anger, disgust, fear, joy, sadness, surprise, neutral
  std::array<float, 7> expressions{};
  std::string pipeline;        // identity pipeline that computed `feature`
  std::vector<float> feature;  // kept for relabel (known faces only)
  std::string thumbnail;       // JPEG bytes; empty unless privacy.store_thumbnails
  // Also keep `feature` in unknown_faces when the face is unknown
  // (faces.cluster_unknown); same savepoint as the sighting.
  bool keep_unknown_descriptor = false;
};

struct UnknownFaceRecord {
  int64_t sighting_id = 0;
  int64_t frame_key = 0;  // shared by the faces of one frame
  absl::Time capture_time;
  std::string activity_id;
  std::vector<float> descriptor;
};

// Who LabelUnknownSightings names the sightings as: an enrolled person, or a
// new one (name + role) created in the same transaction.
struct LabelTarget {
  std::optional<int64_t> person_id;
  std::string name, role;
};

struct LabelOutcome {
  PersonRecord person;
  bool created = false;
  int64_t relabelled = 0;
  int64_t features_added = 0;
  int64_t descriptors_deleted = 0;
};

struct DeleteCounts {
  int64_t features = 0;
  int64_t sightings = 0;
};

struct RelabelOutcome {
  std::optional<int64_t> previous;
  std::string classroom;
};

struct StoredFeature {
  int64_t person_id = 0;
  std::vector<float> feature;
};

// An activity with the number of sightings recorded during it.
struct ActivityRecord {
  analytics::Activity activity;
  uint64_t sightings = 0;
};

// A person of a classroom as the analytics read it.
struct PersonName {
  int64_t id = 0;
  std::string name;
};

// One row of the presence aggregate: a known person seen in an activity.
struct PresenceRow {
  std::string activity_id;
  int64_t person_id = 0;
  int64_t sightings = 0;
  int64_t first_time = 0, last_time = 0;  // unix microseconds
  bool operator==(const PresenceRow&) const = default;
};

// Sightings of one activity in a time range: how many, and how many had each
// expression channel above a threshold.
struct ActivityExpressionCounts {
  std::string activity_id;
  uint64_t faces = 0;
  std::array<uint64_t, analytics::kNumChannels> above{};
};

// One channel's value at a capture time (a song's timeline).
struct ChannelSample {
  absl::Time capture_time;
  float value = 0.0f;
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_STORE_RECORDS_H_
