// FaceStore: rubid's embedded SQLite database of enrolled people, their
// identity features and the sightings of faces in frames.
//
// Contract:
//   - One connection, WAL journal (a file path) or a private in-memory
//     database (":memory:", tests), synchronous=FULL so a call that returned
//     OK survives a crash or power loss. All statements are prepared once at
//     Open; every method runs under one mutex (SQLite serialises writers
//     anyway) and every multi-row change is one transaction, so a failure
//     leaves nothing half-written.
//   - The schema is versioned: table schema_migrations records each applied
//     migration; Open applies the missing ones in order, each in its own
//     transaction, and refuses (FAILED_PRECONDITION) a database written by a
//     newer rubid. A missing parent directory is created. Later issues append migrations
//     (activities, sighting columns) to the list in face_store.cc; never edit an applied one.
//   - Sightings are group-committed (server/sighting_writer.h): AddSightings
//     and AddSightingsAsync hand their rows to the store's committer thread,
//     which writes every frame queued meanwhile in one transaction, each frame
//     in its own savepoint. A frame is answered only after that transaction
//     committed; a frame whose rows fail (e.g. its person was just deleted) is
//     rolled back alone; a failed COMMIT fails every frame of the batch.
//   - Migration v3 keeps table sighting_presence = per (classroom, activity,
//     known person) the count and first/last capture time of the sightings,
//     maintained by triggers on sightings (insert, delete, relabel and any
//     other UPDATE), so it is exact after relabels and deletions whichever
//     code path changes sightings. The RUBIGram reads it instead of grouping
//     the raw sightings (server/presence_query.h).
//   - Migration v4 adds unknown_faces: descriptors of unknown sightings kept
//     for clustering only when faces.cluster_unknown is on (biometric
//     templates of people nobody enrolled), written in their sighting's
//     savepoint, removed with their sighting (ON DELETE CASCADE), when the
//     sighting gets a person (trigger) and after faces.unknown_retention_days.
//   - Ids on the wire are "p_<n>" (people) and "s_<n>" (sightings); n is the
//     table's AUTOINCREMENT key, never reused after deletion.
//   - Names are personal data: this class never logs.
// Errors: NOT_FOUND (unknown person / sighting), ALREADY_EXISTS (name taken in
// the classroom), INVALID_ARGUMENT (a relabel across classrooms), INTERNAL
// (SQLite failure, with SQLite's message).
#ifndef RUBI_SERVER_FACE_STORE_H_
#define RUBI_SERVER_FACE_STORE_H_

#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/functional/function_ref.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "server/sighting_writer.h"

struct sqlite3;
struct sqlite3_stmt;

namespace rubi::server {

std::string PersonIdString(int64_t id);
std::string SightingIdString(int64_t id);
// INVALID_ARGUMENT naming `field` when `s` is not "p_<n>" / "s_<n>".
absl::StatusOr<int64_t> ParsePersonId(std::string_view s, std::string_view field);
absl::StatusOr<int64_t> ParseSightingId(std::string_view s, std::string_view field);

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
  std::vector<float> feature;  // kept for relabel / clustering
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

class FaceStore {
 public:
  static absl::StatusOr<std::unique_ptr<FaceStore>> Open(const std::string& path);
  ~FaceStore();
  FaceStore(const FaceStore&) = delete;
  FaceStore& operator=(const FaceStore&) = delete;

  int schema_version() const { return schema_version_; }
  // The version this build migrates every store file to.
  static int latest_schema_version();

  // Inserts the person and all features in one transaction.
  absl::StatusOr<PersonRecord> AddPerson(const std::string& classroom, const std::string& name,
                                         const std::string& role, const std::string& pipeline,
                                         const std::vector<std::vector<float>>& features,
                                         absl::Time now);
  absl::StatusOr<PersonRecord> AddFeatures(int64_t person_id, const std::string& pipeline,
                                           const std::vector<std::vector<float>>& features,
                                           absl::Time now);
  absl::StatusOr<PersonRecord> GetPerson(int64_t person_id);
  absl::StatusOr<std::optional<PersonRecord>> FindPerson(const std::string& classroom,
                                                         const std::string& name);
  // Empty `classroom` lists all, ordered by classroom then id.
  absl::StatusOr<std::vector<PersonRecord>> ListPeople(const std::string& classroom);
  absl::StatusOr<int64_t> CountPeople();
  // Deletes the person, their features and their sightings in one transaction.
  absl::StatusOr<DeleteCounts> DeletePerson(int64_t person_id);

  absl::StatusOr<std::vector<StoredFeature>> ClassroomFeatures(const std::string& classroom,
                                                               const std::string& pipeline);

  // Inserts all sightings atomically (sharing the transaction with other
  // frames' sightings); returns their ids in order once committed.
  absl::StatusOr<std::vector<int64_t>> AddSightings(const std::vector<SightingRecord>& sightings);
  // The same without blocking: `done` runs on the committer thread once the
  // rows are committed (see SightingWriter for what it may do).
  void AddSightingsAsync(std::vector<SightingRecord> sightings, SightingWriter::Done done);
  // Transactions the sighting writer has run (tests, benchmarks).
  int64_t sighting_batches() const { return writer_->batches(); }
  absl::StatusOr<SightingRecord> GetSighting(int64_t sighting_id);
  absl::StatusOr<int64_t> CountSightings();
  // `person_id` nullopt marks the sighting unknown. The person must be in the
  // sighting's classroom.
  absl::StatusOr<RelabelOutcome> Relabel(int64_t sighting_id, std::optional<int64_t> person_id);

  // ---- unknown faces (face_store_unknown.cc; docs/faces.md "Naming unknown faces") ----
  // Rows older than `retention` are purged by the sighting writer (at most once a minute,
  // in a batch that writes descriptors). Zero disables that purge.
  void SetUnknownFaceRetention(absl::Duration retention) ABSL_LOCKS_EXCLUDED(mu_);
  // Deletes descriptors captured before `before` (InfiniteFuture: all); returns the count.
  absl::StatusOr<int64_t> PurgeUnknownFaces(absl::Time before);
  // The classroom's most recent `max_faces` unknown descriptors of `pipeline`, oldest first.
  absl::StatusOr<std::vector<UnknownFaceRecord>> UnknownFaces(const std::string& classroom,
                                                              const std::string& pipeline,
                                                              int max_faces);
  absl::StatusOr<int64_t> CountUnknownFaces();
  // Somebody is enrolled, an activity was recorded or a face was seen there.
  absl::StatusOr<bool> ClassroomKnown(const std::string& classroom);
  // One transaction: checks every sighting (NOT_FOUND; INVALID_ARGUMENT when of another
  // classroom; FAILED_PRECONDITION when already labelled), creates the person when asked
  // (ALREADY_EXISTS), relabels the sightings, adds up to `max_features` of their stored
  // descriptors of `pipeline` (spread over the list) as the person's features and deletes
  // their unknown_faces rows.
  absl::StatusOr<LabelOutcome> LabelUnknownSightings(const std::string& classroom,
                                                     const std::vector<int64_t>& sighting_ids,
                                                     const LabelTarget& target,
                                                     const std::string& pipeline, int max_features,
                                                     absl::Time now);

  // Runs `fn` on the connection under the store's mutex: the classroom and
  // analytics stores (classroom_service.cc, analytics_service.cc) keep their
  // SQL next to their services but share this connection and its
  // serialisation. `fn` manages its own transaction and statements.
  absl::Status WithDatabase(absl::FunctionRef<absl::Status(sqlite3*)> fn);

 private:
  std::string OpenActivityAt(const SightingRecord& r) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  explicit FaceStore(sqlite3* db) : db_(db) {}
  // The committer's body: one transaction for the whole batch.
  std::vector<SightingWriter::Ids> WriteSightingBatch(
      std::span<const std::vector<SightingRecord>* const> batch) ABSL_LOCKS_EXCLUDED(mu_);
  absl::StatusOr<std::vector<int64_t>> InsertSightingsLocked(
      const std::vector<SightingRecord>& rows) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // The writer's rate-limited retention purge (inside the batch's transaction).
  absl::Status MaybePurgeUnknownLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::Status Migrate();
  absl::Status Prepare();
  absl::Status Exec(const char* sql) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::Status Error(const char* what) const;
  sqlite3_stmt* Stmt(const char* name) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::StatusOr<PersonRecord> GetPersonLocked(int64_t person_id)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::Status InsertFeaturesLocked(int64_t person_id, const std::string& pipeline,
                                    const std::vector<std::vector<float>>& features, absl::Time now)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  absl::Mutex mu_;
  sqlite3* db_;
  absl::Duration unknown_retention_ ABSL_GUARDED_BY(mu_) = absl::ZeroDuration();
  absl::Time last_unknown_purge_ ABSL_GUARDED_BY(mu_) = absl::InfinitePast();
  int schema_version_ = 0;
  std::map<std::string, sqlite3_stmt*> stmts_ ABSL_GUARDED_BY(mu_);
  // Created at the end of Open, stopped first in the destructor (it commits
  // what is queued while the connection is still open).
  std::unique_ptr<SightingWriter> writer_;
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_FACE_STORE_H_
