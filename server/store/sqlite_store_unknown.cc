// SqliteStore's unknown-face descriptors (migration v4): retention, reads for
// clustering and the one-transaction labelling of a cluster.
#include <sqlite3.h>

#include <algorithm>

#include "absl/strings/str_format.h"
#include "server/store/sqlite_statement.h"
#include "server/store/sqlite_store.h"

namespace rubi::server {

using sqlite::Stmt;
using sqlite::Txn;

void SqliteStore::SetUnknownFaceRetention(absl::Duration retention) {
  absl::MutexLock lock(&mu_);
  unknown_retention_ = retention;
}

absl::Status SqliteStore::MaybePurgeUnknownLocked() {
  if (unknown_retention_ <= absl::ZeroDuration()) return absl::OkStatus();
  const absl::Time now = absl::Now();
  if (now - last_unknown_purge_ < absl::Minutes(1)) return absl::OkStatus();
  Stmt q(db_, Prepared("purge_unknown_faces"));
  q.Int(1, absl::ToUnixMicros(now - unknown_retention_));
  if (q.Step() != SQLITE_DONE) return Error("purging old unknown-face descriptors");
  last_unknown_purge_ = now;
  return absl::OkStatus();
}

absl::StatusOr<int64_t> SqliteStore::PurgeUnknownFaces(absl::Time before) {
  absl::MutexLock lock(&mu_);
  Stmt q(db_, Prepared("purge_unknown_faces"));
  q.Int(1, before == absl::InfiniteFuture() ? INT64_MAX : absl::ToUnixMicros(before));
  if (q.Step() != SQLITE_DONE) return Error("purging unknown-face descriptors");
  return static_cast<int64_t>(sqlite3_changes(db_));
}

absl::StatusOr<int64_t> SqliteStore::CountUnknownFaces() {
  absl::MutexLock lock(&mu_);
  Stmt q(db_, "SELECT COUNT(*) FROM unknown_faces");
  if (!q.ok() || q.Step() != SQLITE_ROW) return q.Error("counting unknown faces");
  return q.ColInt(0);
}

absl::StatusOr<std::vector<UnknownFaceRecord>> SqliteStore::UnknownFaces(
    const std::string& classroom, const std::string& pipeline, int max_faces) {
  absl::MutexLock lock(&mu_);
  Stmt q(db_,
         "SELECT u.sighting_id, u.frame_key, u.capture_time, s.activity_id, u.descriptor "
         "FROM unknown_faces u JOIN sightings s ON s.id = u.sighting_id "
         "WHERE u.classroom = ?1 AND u.pipeline = ?2 AND s.person_id IS NULL "
         "ORDER BY u.sighting_id DESC LIMIT ?3");
  if (!q.ok()) return q.Error("reading unknown faces");
  q.Text(1, classroom);
  q.Text(2, pipeline);
  q.Int(3, max_faces);
  std::vector<UnknownFaceRecord> out;
  int rc;
  while ((rc = q.Step()) == SQLITE_ROW) {
    UnknownFaceRecord r;
    r.sighting_id = q.ColInt(0);
    r.frame_key = q.ColInt(1);
    r.capture_time = absl::FromUnixMicros(q.ColInt(2));
    r.activity_id = q.ColText(3);
    r.descriptor = q.ColFloats(4);
    out.push_back(std::move(r));
  }
  if (rc != SQLITE_DONE) return q.Error("reading unknown faces");
  std::reverse(out.begin(), out.end());
  return out;
}

absl::StatusOr<LabelOutcome> SqliteStore::LabelUnknownSightings(
    const std::string& classroom, const std::vector<int64_t>& sighting_ids,
    const LabelTarget& target, const std::string& pipeline, int max_features, absl::Time now,
    const AuditEntry* audit) {
  absl::MutexLock lock(&mu_);
  Txn txn(db_);
  if (!txn.begun()) return Error("beginning a transaction");
  // Every check before any change, so a refusal names the first bad sighting.
  std::vector<std::vector<float>> descriptors;
  {
    Stmt q(db_,
           "SELECT s.person_id, s.classroom, u.pipeline, u.descriptor FROM sightings s "
           "LEFT JOIN unknown_faces u ON u.sighting_id = s.id WHERE s.id = ?1");
    if (!q.ok()) return q.Error("reading a sighting");
    for (int64_t id : sighting_ids) {
      q.Reset();
      q.Int(1, id);
      const int rc = q.Step();
      if (rc == SQLITE_DONE) {
        return absl::NotFoundError(
            absl::StrFormat("sighting %s does not exist (deleted with its person or by retention)",
                            SightingIdString(id)));
      }
      if (rc != SQLITE_ROW) return q.Error("reading a sighting");
      const std::string sighting_classroom = q.ColText(1);
      if (sighting_classroom != classroom) {
        return absl::InvalidArgumentError(
            absl::StrFormat("sighting %s is from classroom \"%s\", not \"%s\"",
                            SightingIdString(id), sighting_classroom, classroom));
      }
      if (!q.ColNull(0)) {
        return absl::FailedPreconditionError(absl::StrFormat(
            "sighting %s is already labelled as %s; list the clusters again (or use Relabel)",
            SightingIdString(id), PersonIdString(q.ColInt(0))));
      }
      if (!q.ColNull(3) && q.ColView(2) == pipeline) descriptors.push_back(q.ColFloats(3));
    }
  }
  LabelOutcome out;
  int64_t person_id = 0;
  if (target.person_id) {
    auto person = GetPersonLocked(*target.person_id);
    if (!person.ok()) return person.status();
    if (person->classroom != classroom) {
      return absl::InvalidArgumentError(
          absl::StrFormat("person %s is enrolled in classroom \"%s\", not \"%s\"",
                          PersonIdString(*target.person_id), person->classroom, classroom));
    }
    person_id = *target.person_id;
  } else {
    Stmt q(db_, Prepared("insert_person"));
    q.Text(1, classroom);
    q.Text(2, target.name);
    q.Text(3, target.role);
    q.Int(4, absl::ToUnixMicros(now));
    const int rc = q.Step();
    if (rc == SQLITE_CONSTRAINT) {
      return absl::AlreadyExistsError(absl::StrFormat(
          "a person with that name is already enrolled in classroom \"%s\"; label the cluster "
          "with their person_id instead",
          classroom));
    }
    if (rc != SQLITE_DONE) return Error("inserting a person");
    person_id = sqlite3_last_insert_rowid(db_);
    out.created = true;
  }
  {
    Stmt d(db_, "SELECT COUNT(*) FROM unknown_faces WHERE sighting_id = ?1");
    if (!d.ok()) return d.Error("counting descriptors");
    for (int64_t id : sighting_ids) {
      d.Reset();
      d.Int(1, id);
      if (d.Step() != SQLITE_ROW) return d.Error("counting descriptors");
      out.descriptors_deleted += d.ColInt(0);
      // The unknown_faces_named trigger deletes the descriptor row.
      Stmt r(db_, Prepared("relabel"));
      r.Int(1, id);
      r.Int(2, person_id);
      if (r.Step() != SQLITE_DONE) return Error("relabelling a sighting");
      out.relabelled += sqlite3_changes(db_) > 0 ? 1 : 0;
    }
  }
  // Spread over the list (ordered as the teacher's cluster, usually by time)
  // rather than the first few, for more varied poses.
  std::vector<std::vector<float>> chosen;
  const size_t n = descriptors.size(), k = std::min(n, static_cast<size_t>(max_features));
  for (size_t i = 0; i < k; ++i) chosen.push_back(descriptors[i * n / k]);
  if (absl::Status s = InsertFeaturesLocked(person_id, pipeline, chosen, now); !s.ok()) return s;
  if (absl::Status s = BumpEnrolmentLocked(classroom); !s.ok()) return s;
  out.features_added = static_cast<int64_t>(chosen.size());
  auto person = GetPersonLocked(person_id);
  if (!person.ok()) return person.status();
  out.person = *std::move(person);
  if (audit != nullptr) {
    // The person's id is known only now.
    AuditEntry entry = *audit;
    if (entry.target.empty()) entry.target = PersonIdString(person_id);
    if (absl::Status s = InsertAuditLocked(&entry); !s.ok()) return s;
  }
  if (absl::Status s = txn.Commit("a cluster's labels"); !s.ok()) return s;
  return out;
}

}  // namespace rubi::server
