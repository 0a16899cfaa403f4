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
// Tracks (FaceAnalysis.track_id): "t_<n>", n in [1, 2^62) chosen at random by
// the tracker (models/faces/tracker.h), not by the store.
std::string TrackIdString(int64_t id);
absl::StatusOr<int64_t> ParseTrackId(std::string_view s, std::string_view field);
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
// NOT_FOUND: no stored sighting has the track.
absl::Status TrackNotFoundError(int64_t track_id);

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
  // face-api's age estimate in years (models/faces/age_gender_net.h), stored
  // for unknown faces only (column sightings.age_years, NULL otherwise) so
  // analytics can leave out unknown adults; a known face's age is not kept.
  std::optional<float> age_years;
  // The face's track on its stream and camera (StreamFrames); nullopt when
  // untracked (AnalyzeFrame, a frame out of time order).
  std::optional<int64_t> track_id;
};

// Which sightings the analytics reads count, and how (docs/analytics.md "One
// child, one moment").
struct SightingFilter {
  // Also people enrolled as "adult" / "teacher" and unknown faces whose age
  // estimate is >= kAdultAgeYears (unknown faces without an estimate count as
  // children).
  bool include_adults = false;
  // > 0: presences - one per key and bin of capture time, with the mean of
  // its sightings' channel values; the key is the known person, else the
  // unknown face's track, else the sighting itself. 0: every sighting.
  absl::Duration presence_bin = absl::Seconds(1);
  // The counting rubid had before presences: every sighting, adults too.
  static SightingFilter AllSightings() { return {true, absl::ZeroDuration()}; }
};
inline constexpr float kAdultAgeYears = 18.0f;

// A track's stored sightings (Store::GetTrack).
struct TrackRecord {
  int64_t track_id = 0;
  std::string classroom;
  int64_t sightings = 0;
  int64_t first_sighting = 0;
  // The person most of its sightings have (nullopt: unknown).
  std::optional<int64_t> majority;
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

// One line of the audit log (docs/data-lifecycle.md): who (the credential's
// name, or "retention" for the scheduled purge) did what to what, and when.
// `details` is space-separated key=value pairs; a person appears in it only
// as "key=p_<n>" (ExportPerson finds the entries about a person so). Never a
// name.
struct AuditEntry {
  int64_t id = 0;  // assigned by the store
  absl::Time time;
  std::string actor, action, target, details;
};

// What the retention purge removes: sightings captured before
// `sightings_before` (with their descriptors and thumbnails), thumbnails of
// sightings captured before `thumbnails_before` (the sighting stays), and
// unknown-face descriptors captured before `unknown_before`. nullopt keeps
// that kind forever.
struct RetentionCutoffs {
  std::optional<absl::Time> sightings_before, thumbnails_before, unknown_before;
  // false: the audit entry is written only when something was purged (the
  // scheduled purge), so an idle school's log is not one line an hour.
  bool audit_when_nothing_purged = true;
};

// Rows removed by a purge (thumbnails: sightings whose thumbnail was
// cleared; presence_rows: aggregate rows that went with them).
struct PurgeCounts {
  int64_t sightings = 0, thumbnails = 0, unknown_faces = 0, people = 0, features = 0,
          activities = 0, presence_rows = 0;
};

// `details` followed by " sightings=N thumbnails=N ..." (the audit entry
// of a purge).
std::string AppendPurgeCounts(const std::string& details, const PurgeCounts& counts);
// NOT_FOUND: PurgeClassroom of a classroom the store holds nothing about.
absl::Status NothingStoredAboutClassroomError(std::string_view classroom);
// The most audit entries an export carries.
inline constexpr int kMaxExportAuditEntries = 10000;

// A stored identity feature with its metadata (ExportPerson).
struct ExportedFeature {
  int64_t id = 0;
  std::string pipeline;
  absl::Time created_at;
  std::vector<float> values;
};

// A stored sighting with its id (ExportPerson).
struct ExportedSighting {
  int64_t id = 0;
  SightingRecord record;  // keep_unknown_descriptor unused
};

// Everything the store holds about one person: the record, features, a
// page of sightings (ascending id, after the requested one), the activities
// those sightings belong to, the classroom's enrolment version and the audit
// entries naming the person (target "p_<n>" or a "=p_<n>" detail).
struct PersonExport {
  PersonRecord person;
  int64_t enrolment_version = 0;
  std::vector<ExportedFeature> features;
  std::vector<ExportedSighting> sightings;
  std::vector<analytics::Activity> activities;
  std::vector<AuditEntry> audit;
  bool more_sightings = false;  // sightings after the page exist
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
