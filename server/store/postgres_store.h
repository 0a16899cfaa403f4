// PostgresStore: the shared backend of server/store/store.h - PostgreSQL 15
// through libpqxx, for any number of rubid replicas in front of one database
// (docs/store-postgres.md).
//
// Contract (beyond store.h's):
//   - Connection: store.postgres.dsn (a libpq keyword string or a
//     postgresql:// URI) plus the first line of store.postgres.password_file,
//     passed as a quoted password= keyword; store.postgres's connect timeout.
//     The password is never logged and is scrubbed from every message.
//     Describe() is "postgres host:port/dbname".
//   - Open errors: UNAVAILABLE "cannot connect to PostgreSQL at HOST:PORT
//     (store.postgres.dsn): <cause>" (unreachable, no such database, the
//     password file unreadable), PERMISSION_DENIED naming host, port and user
//     (authentication or authorisation refused), FAILED_PRECONDITION (a schema
//     written by a newer rubid), INVALID_ARGUMENT (a DSN libpq cannot parse),
//     INTERNAL (a failed migration).
//   - A pool of store.postgres.pool_size connections (callers wait for a free
//     one) plus one connection for the sighting writer. A broken connection
//     (PostgreSQL restarted, network cut) fails the operation that met it with
//     UNAVAILABLE "PostgreSQL at host:port is unreachable: ...; retry" and is
//     re-established on its next use, in the pool and in the writer alike.
//     No exception leaves a public method.
//   - Transactions run at READ COMMITTED; a check and the write depending on
//     it are made safe by row locks (FOR UPDATE / FOR KEY SHARE on the person
//     or sighting checked) and, for StartActivity, by a transaction-scoped
//     advisory lock per robot, so replicas cannot interleave them. Multi-
//     statement reads (Presence) use one REPEATABLE READ snapshot. A deadlock
//     or serialisation failure (SQLSTATE 40P01 / 40001) reruns the whole
//     transaction (a sighting batch too) up to 3 more times, then fails it
//     with UNAVAILABLE.
//   - Migrations (postgres_store.cc): versions 1-6, the same logical schema as
//     the SQLite backend's, each in its own transaction under a transaction
//     advisory lock, so replicas starting together apply each exactly once.
//     The presence aggregate is kept by PL/pgSQL triggers on sightings.
//     Text columns use the "C" collation (byte order, as SQLite's BINARY).
//   - Sighting batches: one transaction. The batch first locks the people
//     its frames name (FOR KEY SHARE, held to the commit): a frame naming one
//     deleted meanwhile fails alone (FAILED_PRECONDITION) and the others
//     cannot break their foreign key. Then all frames go in one INSERT ...
//     SELECT FROM unnest(<one binary array per column>) RETURNING id (and one
//     for the kept unknown descriptors) inside SAVEPOINT batch; should that
//     fail, each frame is written again in its own savepoint, so one frame's
//     failure never costs the others. (A savepoint per frame on the common
//     path costs PostgreSQL a subtransaction per frame and makes repeated
//     upserts of one aggregate row quadratic in the batch: measured 2.4 ms a
//     frame at 3,000 frames; docs/store-postgres.md.) A failed commit fails
//     every frame; a broken connection fails every frame with UNAVAILABLE
//     and the writer reconnects for the next batch. synchronous_commit stays
//     on (raised from off at connect).
//   - Deletions (DeletePerson, a relabel to unknown, the purges) commit,
//     then VACUUM the tables they touched: dead row versions and their index
//     entries go and the space is reused; PostgreSQL does not zero freed
//     space nor rewrite its WAL (docs/data-lifecycle.md, what the operator
//     configures).
//   - Error mapping: unique violation -> ALREADY_EXISTS, foreign key ->
//     FAILED_PRECONDITION, invalid data (SQLSTATE class 22) ->
//     INVALID_ARGUMENT, connection loss or a server shutting down ->
//     UNAVAILABLE, anything else -> INTERNAL "store: <what>: <message>" (the
//     message's first line; never its DETAIL, which may quote a name).
#ifndef RUBI_SERVER_STORE_POSTGRES_STORE_H_
#define RUBI_SERVER_STORE_POSTGRES_STORE_H_

#include <memory>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/functional/function_ref.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"
#include "server/store/store.h"

namespace pqxx {
class transaction_base;
}  // namespace pqxx

namespace rubi::server {

namespace pg {
struct ConnInfo;
class Conn;
class Pool;
}  // namespace pg

class PostgresStore final : public Store {
 public:
  static absl::StatusOr<std::unique_ptr<Store>> Open(const StoreOptions& options);
  // The version this build migrates every database to.
  static int latest_schema_version();
  ~PostgresStore() override;

  std::string_view backend() const override { return "postgres"; }
  std::string Describe() const override;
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

  void SetUnknownFaceRetention(absl::Duration retention) override ABSL_LOCKS_EXCLUDED(purge_mu_);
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
  // How an operation talks to the database: one autocommit statement
  // (kStatement), a READ COMMITTED read-write transaction committed when the
  // body returns OK (kWrite), or a REPEATABLE READ snapshot (kSnapshot).
  enum class Mode { kStatement, kWrite, kSnapshot };

  explicit PostgresStore(std::unique_ptr<pg::ConnInfo> info);

  // Leases a pool connection and runs `body` in `mode`; maps every exception
  // to a Status (store.h's codes) and reruns `body` after a deadlock or
  // serialisation failure. `what` names the operation in INTERNAL errors.
  absl::Status Run(Mode mode, absl::string_view what,
                   absl::FunctionRef<absl::Status(pqxx::transaction_base&)> body);
  // The same for a body returning absl::StatusOr<T> or absl::Status.
  template <typename Body>
  std::invoke_result_t<Body&, pqxx::transaction_base&> Call(Mode mode, absl::string_view what,
                                                            Body&& body);

  absl::Status Migrate(pg::Conn& conn);
  // VACUUM of `tables` (a comma-separated list) after a committed deletion;
  // the error names `what` was done.
  absl::Status VacuumAfterDeletion(absl::string_view what, absl::string_view tables);

  // The sighting writer's commit (committer thread only): one transaction for
  // the whole batch, retried after a deadlock.
  std::vector<SightingWriter::Ids> WriteSightingBatch(
      std::span<const std::vector<SightingRecord>* const> batch);
  // One attempt; sets *retry when a deadlock or serialisation failure rolled
  // the batch back.
  std::vector<SightingWriter::Ids> TryWriteSightingBatch(
      std::span<const std::vector<SightingRecord>* const> batch, bool* retry);
  // Whether the retention purge is due now; returns the cut-off.
  std::optional<int64_t> UnknownPurgeDue(absl::Time now) ABSL_LOCKS_EXCLUDED(purge_mu_);
  void UnknownPurged(absl::Time now) ABSL_LOCKS_EXCLUDED(purge_mu_);

  const std::unique_ptr<pg::ConnInfo> info_;
  std::unique_ptr<pg::Pool> pool_;
  // The sighting writer's own connection (committer thread only once the
  // writer runs); null after it broke, reconnected by the next batch.
  std::unique_ptr<pg::Conn> writer_conn_;
  int schema_version_ = 0;

  absl::Mutex purge_mu_;
  absl::Duration unknown_retention_ ABSL_GUARDED_BY(purge_mu_) = absl::ZeroDuration();
  absl::Time last_unknown_purge_ ABSL_GUARDED_BY(purge_mu_) = absl::InfinitePast();
};

// ---- implementation ----

namespace pg {
inline absl::Status StatusOf(const absl::Status& s) { return s; }
template <typename T>
absl::Status StatusOf(const absl::StatusOr<T>& s) {
  return s.status();
}
}  // namespace pg

template <typename Body>
std::invoke_result_t<Body&, pqxx::transaction_base&> PostgresStore::Call(Mode mode,
                                                                         absl::string_view what,
                                                                         Body&& body) {
  using Result = std::invoke_result_t<Body&, pqxx::transaction_base&>;
  Result result = absl::UnknownError("store: the operation did not run");
  absl::Status s = Run(mode, what, [&](pqxx::transaction_base& txn) {
    result = body(txn);
    return pg::StatusOf(result);
  });
  if (!s.ok()) return s;
  return result;
}

}  // namespace rubi::server

#endif  // RUBI_SERVER_STORE_POSTGRES_STORE_H_
