// SqliteStore: the embedded backend of server/store/store.h - one SQLite
// file next to rubid, for a single classroom box (the default).
//
// Contract (beyond store.h's):
//   - One connection, WAL journal (a file path) or a private in-memory
//     database (":memory:", tests), synchronous=FULL so a call that returned
//     OK survives a crash or power loss, foreign keys on. The hot statements
//     are prepared once at Open; every operation runs under one mutex (SQLite
//     serialises writers anyway). A missing parent directory is created.
//   - Migrations: table schema_migrations records each applied one; Open
//     applies the missing ones in order, each in its own transaction. The list
//     is append-only (sqlite_store.cc); never edit an applied migration.
//   - v3 keeps table sighting_presence exact by triggers on sightings
//     (insert, delete, relabel and any other UPDATE); v4 adds unknown_faces
//     (descriptors kept for clustering under faces.cluster_unknown, removed
//     with their sighting, when it gets a person, and after the retention);
//     v5 adds enrolment_versions.
//   - Sightings of a batch: one IMMEDIATE transaction, a savepoint per frame.
//     v6 adds audit_log and clears descriptors that relabels to unknown
//     left in sightings.
//   - Deletion leaves nothing behind: the file is mode 0600 (and so its -wal
//     and -shm) in a directory created 0700, secure_delete zeroes freed
//     content, and DeletePerson, a relabel to unknown, PurgeExpired and
//     PurgeClassroom checkpoint and truncate the WAL after their commit.
#ifndef RUBI_SERVER_STORE_SQLITE_STORE_H_
#define RUBI_SERVER_STORE_SQLITE_STORE_H_

#include <map>
#include <memory>
#include <span>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "server/store/store.h"

struct sqlite3;
struct sqlite3_stmt;

namespace rubi::server {

class SqliteStore final : public Store {
 public:
  static absl::StatusOr<std::unique_ptr<Store>> Open(const StoreOptions& options);
  // Open with default options and this file (tests, tools).
  static absl::StatusOr<std::unique_ptr<Store>> OpenFile(const std::string& path);
  // The version this build migrates every store file to.
  static int latest_schema_version();
  ~SqliteStore() override;

  std::string_view backend() const override { return "sqlite"; }
  std::string Describe() const override { return "sqlite " + path_; }
  int schema_version() const override { return schema_version_; }

  absl::StatusOr<PersonRecord> AddPerson(const std::string& classroom, const std::string& name,
                                         const std::string& role, const std::string& pipeline,
                                         const std::vector<std::vector<float>>& features,
                                         absl::Time now) override;
  absl::StatusOr<PersonRecord> AddFeatures(int64_t person_id, const std::string& pipeline,
                                           const std::vector<std::vector<float>>& features,
                                           absl::Time now) override;
  absl::StatusOr<PersonRecord> GetPerson(int64_t person_id) override;
  absl::StatusOr<std::optional<PersonRecord>> FindPerson(const std::string& classroom,
                                                         const std::string& name) override;
  absl::StatusOr<std::vector<PersonRecord>> ListPeople(const std::string& classroom) override;
  absl::StatusOr<int64_t> CountPeople() override;
  using Store::DeletePerson;
  using Store::LabelUnknownSightings;
  using Store::Relabel;
  absl::StatusOr<DeleteCounts> DeletePerson(int64_t person_id, const AuditEntry* audit) override;
  absl::StatusOr<std::vector<StoredFeature>> ClassroomFeatures(
      const std::string& classroom, const std::string& pipeline) override;
  absl::StatusOr<std::map<std::string, int64_t>> EnrolmentVersions() override;

  absl::StatusOr<SightingRecord> GetSighting(int64_t sighting_id) override;
  absl::StatusOr<int64_t> CountSightings() override;
  absl::StatusOr<RelabelOutcome> Relabel(int64_t sighting_id, std::optional<int64_t> person_id,
                                         const RelabelOptions& options) override;
  absl::StatusOr<TrackRecord> GetTrack(int64_t track_id) override;
  absl::StatusOr<int64_t> RelabelTrack(int64_t track_id, std::optional<int64_t> person_id,
                                       const AuditEntry* audit) override;

  void SetUnknownFaceRetention(absl::Duration retention) override ABSL_LOCKS_EXCLUDED(mu_);
  absl::StatusOr<int64_t> PurgeUnknownFaces(absl::Time before) override;
  absl::StatusOr<std::vector<UnknownFaceRecord>> UnknownFaces(const std::string& classroom,
                                                              const std::string& pipeline,
                                                              int max_faces) override;
  absl::StatusOr<int64_t> CountUnknownFaces() override;
  absl::StatusOr<LabelOutcome> LabelUnknownSightings(const std::string& classroom,
                                                     const std::vector<int64_t>& sighting_ids,
                                                     const LabelTarget& target,
                                                     const std::string& pipeline, int max_features,
                                                     absl::Time now,
                                                     const AuditEntry* audit) override;

  absl::StatusOr<bool> ClassroomKnown(const std::string& classroom, KnownBy by) override;
  absl::StatusOr<analytics::Activity> StartActivity(const analytics::Activity& activity) override;
  absl::StatusOr<analytics::Activity> GetActivity(int64_t activity_id) override;
  absl::StatusOr<ActivityRecord> EndActivity(int64_t activity_id, absl::Time end) override;
  absl::StatusOr<std::vector<ActivityRecord>> ListActivities(const std::string& classroom,
                                                             const analytics::TimeRange& range,
                                                             const std::string& name,
                                                             bool count_sightings) override;

  absl::StatusOr<std::vector<PersonName>> ClassroomPeople(const std::string& classroom) override;
  absl::StatusOr<std::vector<std::pair<std::string, int64_t>>> Presence(
      const std::string& classroom, const analytics::TimeRange& range,
      PresenceSource source) override;
  absl::StatusOr<std::vector<PresenceRow>> PresenceAggregate(const std::string& classroom) override;
  using Store::ChannelSamples;
  using Store::ExpressionCounts;
  absl::StatusOr<std::vector<ActivityExpressionCounts>> ExpressionCounts(
      const std::string& classroom, const analytics::TimeRange& range, double threshold,
      const SightingFilter& filter) override;
  absl::StatusOr<std::vector<ChannelSample>> ChannelSamples(const std::string& classroom,
                                                            const std::string& activity_id,
                                                            analytics::Channel channel,
                                                            const analytics::TimeRange& range,
                                                            const SightingFilter& filter) override;

  absl::StatusOr<PurgeCounts> PurgeExpired(const RetentionCutoffs& cutoffs,
                                           const AuditEntry* audit) override;
  absl::StatusOr<PurgeCounts> PurgeClassroom(const std::string& classroom,
                                             const AuditEntry* audit) override;
  absl::StatusOr<PersonExport> ExportPerson(int64_t person_id, int64_t after_sighting_id,
                                            int max_sightings) override;
  absl::StatusOr<int64_t> AppendAudit(const AuditEntry& entry) override;
  absl::StatusOr<std::vector<AuditEntry>> ListAudit(absl::Time since, int64_t after_id,
                                                    int limit) override;

 private:
  SqliteStore(sqlite3* db, std::string path) : db_(db), path_(std::move(path)) {}
  absl::Status Migrate() ABSL_LOCKS_EXCLUDED(mu_);
  absl::Status Prepare() ABSL_LOCKS_EXCLUDED(mu_);
  absl::Status Error(absl::string_view what) const;
  sqlite3_stmt* Prepared(const char* name) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  absl::StatusOr<TrackRecord> GetTrackLocked(int64_t track_id) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::StatusOr<PersonRecord> GetPersonLocked(int64_t person_id)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::Status InsertFeaturesLocked(int64_t person_id, const std::string& pipeline,
                                    const std::vector<std::vector<float>>& features, absl::Time now)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::Status BumpEnrolmentLocked(const std::string& classroom) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::Status ClassroomKnownLocked(const std::string& classroom, KnownBy by, bool* known)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::StatusOr<std::vector<ActivityRecord>> ActivitiesLocked(const std::string& where,
                                                               const std::string& text_arg,
                                                               int64_t int_arg)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::StatusOr<analytics::Activity> GetActivityLocked(int64_t activity_id)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::StatusOr<uint64_t> CountActivitySightingsLocked(const analytics::Activity& activity)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  // The sighting writer's commit: one transaction for the whole batch.
  std::vector<SightingWriter::Ids> WriteSightingBatch(
      std::span<const std::vector<SightingRecord>* const> batch) ABSL_LOCKS_EXCLUDED(mu_);
  absl::StatusOr<std::vector<int64_t>> InsertSightingsLocked(
      const std::vector<SightingRecord>& rows) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  std::string OpenActivityAtLocked(const SightingRecord& r) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // The writer's rate-limited retention purge (inside the batch's transaction).
  absl::Status MaybePurgeUnknownLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Inserts `entry` (inside the caller's transaction); a null entry is a no-op.
  absl::Status InsertAuditLocked(const AuditEntry* entry) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // After a committed deletion: copies the zeroed pages back into the file
  // and empties the WAL (checkpoint TRUNCATE). `what` names the deletion.
  absl::Status TruncateWalLocked(absl::string_view what) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  absl::Mutex mu_;
  sqlite3* db_;
  const std::string path_;
  int schema_version_ = 0;
  absl::Duration unknown_retention_ ABSL_GUARDED_BY(mu_) = absl::ZeroDuration();
  absl::Time last_unknown_purge_ ABSL_GUARDED_BY(mu_) = absl::InfinitePast();
  std::map<std::string, sqlite3_stmt*> prepared_ ABSL_GUARDED_BY(mu_);
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_STORE_SQLITE_STORE_H_
