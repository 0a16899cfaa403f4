// Store: everything rubid keeps between requests - enrolled people and their
// identity features, face sightings, activities, the presence aggregate the
// RUBIGram reads, and unknown faces' descriptors - behind one interface with
// two backends:
//
//   sqlite    (default) one embedded file, WAL, synchronous=FULL: one
//             classroom box (server/store/sqlite_store.h).
//   postgres  PostgreSQL 15 through libpqxx, a connection pool, shared by
//             any number of rubid replicas (server/store/postgres_store.h).
//
// Nothing outside server/store/ sees SQL or a database handle: engines call
// the typed operations below. Each backend owns its connection(s), its
// versioned migrations and one statement helper.
//
// Contract, both backends:
//   - Every operation returns its errors as a Status: NOT_FOUND (unknown
//     person / sighting / activity / classroom), ALREADY_EXISTS (a name taken
//     in the classroom), INVALID_ARGUMENT (a relabel across classrooms, an
//     activity that breaks models/analytics/records.h's rules),
//     FAILED_PRECONDITION (an activity already ended, a sighting already
//     labelled, a person deleted while their frame was analysed),
//     UNAVAILABLE (the database cannot be reached: retry), INTERNAL (any
//     other database failure, with the database's message).
//   - A call that returned OK is durable; every multi-row change is one
//     transaction, so a failure leaves nothing half-written.
//   - Sightings are group-committed (server/store/sighting_writer.h): one
//     transaction per batch of frames, and a frame whose rows fail (its
//     person was deleted meanwhile) fails alone (SQLite: a savepoint per
//     frame; PostgreSQL: the batch in one statement, redone frame by frame
//     in savepoints only when it fails, docs/store-postgres.md); a frame is
//     acknowledged only once its transaction committed.
//   - The presence aggregate (one row per classroom, activity and known
//     person: count, first and last capture time) is kept exact by the
//     database itself (triggers), whichever operation changes sightings, so
//     Presence() stays an indexed read.
//   - The schema is versioned; Open applies missing migrations and refuses
//     (FAILED_PRECONDITION) a database written by a newer rubid.
//   - Enrolment versions: every change to a classroom's people or features
//     bumps that classroom's version in the database, so a replica's identity
//     cache learns of enrolments made through another replica by polling
//     EnrolmentVersions() (server/face_engine.h).
//   - Names are personal data: the store never logs them; Describe() never
//     contains a password.
//   - Thread-safe.
#ifndef RUBI_SERVER_STORE_STORE_H_
#define RUBI_SERVER_STORE_STORE_H_

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "models/analytics/records.h"
#include "server/store/records.h"
#include "server/store/sighting_writer.h"

namespace rubi::server {

struct StoreOptions {
  std::string backend = "sqlite";  // sqlite | postgres
  // sqlite: a file path (its directory is created) or ":memory:" (tests).
  std::string sqlite_path = "var/rubi.db";
  // postgres: a libpq connection string ("host=... port=... dbname=...
  // user=..." or a postgresql:// URI). The password comes from
  // postgres_password_file (first line), never from logs or flags.
  std::string postgres_dsn;
  std::string postgres_password_file;
  int postgres_pool_size = 4;
  absl::Duration postgres_connect_timeout = absl::Seconds(5);
  SightingWriterOptions writer;
};

// How ClassroomKnown decides: by enrolled people or recorded activities
// (the Classroom service), or by any record at all, sightings included.
enum class KnownBy { kPeopleOrActivities, kAnyRecord };

// Where Presence() reads: the aggregate (what rubid uses) or a GROUP BY over
// the raw sightings (tests compare the two).
enum class PresenceSource { kAggregate, kSightings };

class Store {
 public:
  virtual ~Store();
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;

  // "sqlite" | "postgres".
  virtual std::string_view backend() const = 0;
  // For logs: the file, or host:port/dbname; never a password.
  virtual std::string Describe() const = 0;
  virtual int schema_version() const = 0;

  // ---- people and features ----
  // Inserts the person and all features in one transaction.
  virtual absl::StatusOr<PersonRecord> AddPerson(const std::string& classroom,
                                                 const std::string& name, const std::string& role,
                                                 const std::string& pipeline,
                                                 const std::vector<std::vector<float>>& features,
                                                 absl::Time now) = 0;
  virtual absl::StatusOr<PersonRecord> AddFeatures(int64_t person_id, const std::string& pipeline,
                                                   const std::vector<std::vector<float>>& features,
                                                   absl::Time now) = 0;
  virtual absl::StatusOr<PersonRecord> GetPerson(int64_t person_id) = 0;
  virtual absl::StatusOr<std::optional<PersonRecord>> FindPerson(const std::string& classroom,
                                                                 const std::string& name) = 0;
  // Empty `classroom` lists all, ordered by classroom then id.
  virtual absl::StatusOr<std::vector<PersonRecord>> ListPeople(const std::string& classroom) = 0;
  virtual absl::StatusOr<int64_t> CountPeople() = 0;
  // Deletes the person, their features and their sightings in one
  // transaction, with `audit` (when not null) in the same transaction; then
  // removes what the backend can of the deleted bytes (SQLite: secure_delete
  // and a WAL checkpoint(TRUNCATE); PostgreSQL: VACUUM of the tables).
  virtual absl::StatusOr<DeleteCounts> DeletePerson(int64_t person_id, const AuditEntry* audit) = 0;
  absl::StatusOr<DeleteCounts> DeletePerson(int64_t person_id) {
    return DeletePerson(person_id, nullptr);
  }
  // The classroom's features of `pipeline`, ordered by person then feature.
  virtual absl::StatusOr<std::vector<StoredFeature>> ClassroomFeatures(
      const std::string& classroom, const std::string& pipeline) = 0;
  // classroom -> version, bumped by every change to its people or features.
  virtual absl::StatusOr<std::map<std::string, int64_t>> EnrolmentVersions() = 0;

  // ---- sightings ----
  // Inserts all sightings atomically (sharing the transaction with other
  // frames' sightings); returns their ids in order once committed. A sighting
  // without an activity id gets its robot's activity open at its capture time.
  absl::StatusOr<std::vector<int64_t>> AddSightings(const std::vector<SightingRecord>& sightings);
  // The same without blocking: `done` runs on the committer thread once the
  // rows are committed (see SightingWriter for what it may do). `admit` is
  // asked right before the transaction (SightingWriter::Admit).
  void AddSightingsAsync(std::vector<SightingRecord> sightings, SightingWriter::Done done,
                         SightingWriter::Admit admit = nullptr);
  // Transactions the sighting writer has run (tests, benchmarks).
  int64_t sighting_batches() const;
  virtual absl::StatusOr<SightingRecord> GetSighting(int64_t sighting_id) = 0;
  virtual absl::StatusOr<int64_t> CountSightings() = 0;
  // `person_id` nullopt marks the sighting unknown. The person must be in the
  // sighting's classroom (INVALID_ARGUMENT). Marked unknown, the sighting
  // loses its stored descriptor (it is a template of someone nobody named);
  // with `keep_unknown_descriptor` (faces.cluster_unknown) the descriptor
  // moves to unknown_faces instead, under that retention. `audit` (when not
  // null) is written in the same transaction; a relabel to unknown then
  // removes the old bytes as DeletePerson does.
  struct RelabelOptions {
    bool keep_unknown_descriptor = false;
    const AuditEntry* audit = nullptr;
  };
  virtual absl::StatusOr<RelabelOutcome> Relabel(int64_t sighting_id,
                                                 std::optional<int64_t> person_id,
                                                 const RelabelOptions& options) = 0;
  absl::StatusOr<RelabelOutcome> Relabel(int64_t sighting_id, std::optional<int64_t> person_id) {
    return Relabel(sighting_id, person_id, RelabelOptions{});
  }
  // The stored sightings of a track: NOT_FOUND when none has it.
  virtual absl::StatusOr<TrackRecord> GetTrack(int64_t track_id) = 0;
  // One transaction: every sighting of the track whose person differs gets
  // `person_id` (nullopt: unknown; those lose their stored descriptor). The
  // person must be in the track's classroom (INVALID_ARGUMENT); NOT_FOUND
  // when no sighting has the track. `audit` (when not null) in the same
  // transaction. Returns how many sightings changed.
  virtual absl::StatusOr<int64_t> RelabelTrack(int64_t track_id, std::optional<int64_t> person_id,
                                               const AuditEntry* audit) = 0;

  // ---- unknown faces (docs/faces.md "Naming unknown faces") ----
  // Rows older than `retention` are purged by the sighting writer (at most
  // once a minute, in a batch that writes descriptors). Zero disables it.
  virtual void SetUnknownFaceRetention(absl::Duration retention) = 0;
  // Deletes descriptors captured before `before` (InfiniteFuture: all).
  virtual absl::StatusOr<int64_t> PurgeUnknownFaces(absl::Time before) = 0;
  // The classroom's most recent `max_faces` unknown descriptors of
  // `pipeline`, oldest first.
  virtual absl::StatusOr<std::vector<UnknownFaceRecord>> UnknownFaces(const std::string& classroom,
                                                                      const std::string& pipeline,
                                                                      int max_faces) = 0;
  virtual absl::StatusOr<int64_t> CountUnknownFaces() = 0;
  // One transaction: checks every sighting (NOT_FOUND; INVALID_ARGUMENT when
  // of another classroom; FAILED_PRECONDITION when already labelled), creates
  // the person when asked (ALREADY_EXISTS), relabels the sightings, adds up
  // to `max_features` of their stored descriptors of `pipeline` (spread over
  // the list) as the person's features and deletes their descriptors.
  // `audit` (when not null) is written in the same transaction.
  virtual absl::StatusOr<LabelOutcome> LabelUnknownSightings(
      const std::string& classroom, const std::vector<int64_t>& sighting_ids,
      const LabelTarget& target, const std::string& pipeline, int max_features, absl::Time now,
      const AuditEntry* audit) = 0;
  absl::StatusOr<LabelOutcome> LabelUnknownSightings(const std::string& classroom,
                                                     const std::vector<int64_t>& sighting_ids,
                                                     const LabelTarget& target,
                                                     const std::string& pipeline, int max_features,
                                                     absl::Time now) {
    return LabelUnknownSightings(classroom, sighting_ids, target, pipeline, max_features, now,
                                 nullptr);
  }

  // ---- classrooms and activities ----
  virtual absl::StatusOr<bool> ClassroomKnown(const std::string& classroom, KnownBy by) = 0;
  // One transaction, serialised per robot across replicas: NOT_FOUND for a
  // classroom unknown by kPeopleOrActivities, then
  // analytics::ValidateNewActivity against the robot's activities, then the
  // insert. Returns the activity with its id.
  virtual absl::StatusOr<analytics::Activity> StartActivity(
      const analytics::Activity& activity) = 0;
  // The activity, or NOT_FOUND "activity 'a_N' not found".
  virtual absl::StatusOr<analytics::Activity> GetActivity(int64_t activity_id) = 0;
  // NOT_FOUND, or analytics::ValidateEndActivity's error; the ended activity
  // with its sighting count.
  virtual absl::StatusOr<ActivityRecord> EndActivity(int64_t activity_id, absl::Time end) = 0;
  // The classroom's activities overlapping `range` (open ones included; a
  // zero-length one when its start is inside), oldest first; `name` filters
  // when non-empty. Sighting counts only when `count_sightings`.
  virtual absl::StatusOr<std::vector<ActivityRecord>> ListActivities(
      const std::string& classroom, const analytics::TimeRange& range, const std::string& name,
      bool count_sightings) = 0;

  // ---- analytics reads ----
  // The classroom's people, by id.
  virtual absl::StatusOr<std::vector<PersonName>> ClassroomPeople(const std::string& classroom) = 0;
  // Every distinct (activity id, person id) with at least one sighting of
  // that known person in that activity captured in `range`.
  virtual absl::StatusOr<std::vector<std::pair<std::string, int64_t>>> Presence(
      const std::string& classroom, const analytics::TimeRange& range,
      PresenceSource source = PresenceSource::kAggregate) = 0;
  // The aggregate's rows of the classroom, ordered by activity then person
  // (tests check them against the raw sightings).
  virtual absl::StatusOr<std::vector<PresenceRow>> PresenceAggregate(
      const std::string& classroom) = 0;
  // Per activity (non-empty id) with sightings in `range`: faces, and faces
  // with each channel > threshold, counted as `filter` says (records.h:
  // presences or sightings, adults or not).
  virtual absl::StatusOr<std::vector<ActivityExpressionCounts>> ExpressionCounts(
      const std::string& classroom, const analytics::TimeRange& range, double threshold,
      const SightingFilter& filter) = 0;
  // Every sighting, adults too.
  absl::StatusOr<std::vector<ActivityExpressionCounts>> ExpressionCounts(
      const std::string& classroom, const analytics::TimeRange& range, double threshold) {
    return ExpressionCounts(classroom, range, threshold, SightingFilter::AllSightings());
  }
  // One channel of the activity's sightings captured in `range`, by time
  // (presences: one sample per presence at its first capture time, with its
  // mean value).
  virtual absl::StatusOr<std::vector<ChannelSample>> ChannelSamples(
      const std::string& classroom, const std::string& activity_id, analytics::Channel channel,
      const analytics::TimeRange& range, const SightingFilter& filter) = 0;
  absl::StatusOr<std::vector<ChannelSample>> ChannelSamples(const std::string& classroom,
                                                            const std::string& activity_id,
                                                            analytics::Channel channel,
                                                            const analytics::TimeRange& range) {
    return ChannelSamples(classroom, activity_id, channel, range, SightingFilter::AllSightings());
  }

  // ---- data lifecycle (docs/data-lifecycle.md) ----
  // One transaction: the retention purge of `cutoffs` (records.h), with
  // `audit` (when not null); then the deleted bytes are removed as after
  // DeletePerson when anything was purged.
  virtual absl::StatusOr<PurgeCounts> PurgeExpired(const RetentionCutoffs& cutoffs,
                                                   const AuditEntry* audit) = 0;
  // One transaction: everything stored about `classroom` (people, features,
  // sightings, unknown faces, activities, presence rows, enrolment version),
  // with `audit`; then the bytes as after DeletePerson. NOT_FOUND when
  // nothing is stored about it.
  virtual absl::StatusOr<PurgeCounts> PurgeClassroom(const std::string& classroom,
                                                     const AuditEntry* audit) = 0;
  // Everything stored about the person, with at most `max_sightings` of
  // their sightings with ids above `after_sighting_id`, in one snapshot.
  // NOT_FOUND for an unknown person.
  virtual absl::StatusOr<PersonExport> ExportPerson(int64_t person_id, int64_t after_sighting_id,
                                                    int max_sightings) = 0;
  // Appends one audit entry (its own transaction); returns its id.
  virtual absl::StatusOr<int64_t> AppendAudit(const AuditEntry& entry) = 0;
  // Entries with time >= `since` and id > `after_id`, by id, at most `limit`.
  virtual absl::StatusOr<std::vector<AuditEntry>> ListAudit(absl::Time since, int64_t after_id,
                                                            int limit) = 0;

 protected:
  Store() = default;
  // Backends start the writer at the end of Open and stop it first in their
  // destructor (it commits what is queued while the connection is open).
  void StartWriter(SightingWriter::CommitFn commit, SightingWriterOptions options);
  void StopWriter();

 private:
  std::unique_ptr<SightingWriter> writer_;
};

// Opens the configured backend. Errors name the file, or host, port and
// cause (never the password): UNAVAILABLE (cannot reach or open),
// FAILED_PRECONDITION (schema newer than this rubid), INVALID_ARGUMENT (an
// unknown backend), PERMISSION_DENIED (authentication failed).
absl::StatusOr<std::unique_ptr<Store>> OpenStore(const StoreOptions& options);

// Unix microseconds for a range bound; the infinite bounds map to +-2^62.
int64_t StoreMicros(absl::Time t);

}  // namespace rubi::server

#endif  // RUBI_SERVER_STORE_STORE_H_
