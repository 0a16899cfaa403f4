// FaceStore's unknown-face descriptors (migration v4): retention, reads for
// clustering and the one-transaction labelling of a cluster.
#include <sqlite3.h>

#include <algorithm>

#include "absl/strings/str_format.h"
#include "server/face_store.h"
#include "server/face_store_internal.h"

namespace rubi::server {

using store_internal::Bound;
using store_internal::ColFloats;
using store_internal::ColText;
using store_internal::FaceStoreTxn;
using store_internal::Micros;

namespace {

// Statements used once per call: prepared on the spot (the hot path's
// statements are the prepared ones in face_store.cc).
class Query {
 public:
  Query(sqlite3* db, const char* sql) { ok_ = sqlite3_prepare_v2(db, sql, -1, &s_, nullptr) == 0; }
  ~Query() { sqlite3_finalize(s_); }
  bool ok() const { return ok_; }
  sqlite3_stmt* get() const { return s_; }

 private:
  sqlite3_stmt* s_ = nullptr;
  bool ok_ = false;
};

}  // namespace

void FaceStore::SetUnknownFaceRetention(absl::Duration retention) {
  absl::MutexLock lock(&mu_);
  unknown_retention_ = retention;
}

absl::Status FaceStore::MaybePurgeUnknownLocked() {
  if (unknown_retention_ <= absl::ZeroDuration()) return absl::OkStatus();
  const absl::Time now = absl::Now();
  if (now - last_unknown_purge_ < absl::Minutes(1)) return absl::OkStatus();
  Bound q(Stmt("purge_unknown_faces"));
  q.Int(1, Micros(now - unknown_retention_));
  if (q.Step() != SQLITE_DONE) return Error("purging old unknown-face descriptors");
  last_unknown_purge_ = now;
  return absl::OkStatus();
}

absl::StatusOr<int64_t> FaceStore::PurgeUnknownFaces(absl::Time before) {
  absl::MutexLock lock(&mu_);
  Bound q(Stmt("purge_unknown_faces"));
  q.Int(1, before == absl::InfiniteFuture() ? INT64_MAX : Micros(before));
  if (q.Step() != SQLITE_DONE) return Error("purging unknown-face descriptors");
  return static_cast<int64_t>(sqlite3_changes(db_));
}

absl::StatusOr<int64_t> FaceStore::CountUnknownFaces() {
  absl::MutexLock lock(&mu_);
  Query q(db_, "SELECT COUNT(*) FROM unknown_faces");
  if (!q.ok() || sqlite3_step(q.get()) != SQLITE_ROW) return Error("counting unknown faces");
  return sqlite3_column_int64(q.get(), 0);
}

absl::StatusOr<bool> FaceStore::ClassroomKnown(const std::string& classroom) {
  absl::MutexLock lock(&mu_);
  Query q(db_,
          "SELECT EXISTS(SELECT 1 FROM people WHERE classroom = ?1) OR "
          "EXISTS(SELECT 1 FROM activities WHERE classroom = ?1) OR "
          "EXISTS(SELECT 1 FROM sightings WHERE classroom = ?1)");
  if (!q.ok()) return Error("looking up a classroom");
  sqlite3_bind_text(q.get(), 1, classroom.data(), static_cast<int>(classroom.size()),
                    SQLITE_TRANSIENT);
  if (sqlite3_step(q.get()) != SQLITE_ROW) return Error("looking up a classroom");
  return sqlite3_column_int(q.get(), 0) != 0;
}

absl::StatusOr<std::vector<UnknownFaceRecord>> FaceStore::UnknownFaces(const std::string& classroom,
                                                                       const std::string& pipeline,
                                                                       int max_faces) {
  absl::MutexLock lock(&mu_);
  Query q(db_,
          "SELECT u.sighting_id, u.frame_key, u.capture_time, s.activity_id, u.descriptor "
          "FROM unknown_faces u JOIN sightings s ON s.id = u.sighting_id "
          "WHERE u.classroom = ?1 AND u.pipeline = ?2 AND s.person_id IS NULL "
          "ORDER BY u.sighting_id DESC LIMIT ?3");
  if (!q.ok()) return Error("reading unknown faces");
  sqlite3_bind_text(q.get(), 1, classroom.data(), static_cast<int>(classroom.size()),
                    SQLITE_TRANSIENT);
  sqlite3_bind_text(q.get(), 2, pipeline.data(), static_cast<int>(pipeline.size()),
                    SQLITE_TRANSIENT);
  sqlite3_bind_int64(q.get(), 3, max_faces);
  std::vector<UnknownFaceRecord> out;
  int rc;
  while ((rc = sqlite3_step(q.get())) == SQLITE_ROW) {
    UnknownFaceRecord r;
    r.sighting_id = sqlite3_column_int64(q.get(), 0);
    r.frame_key = sqlite3_column_int64(q.get(), 1);
    r.capture_time = absl::FromUnixMicros(sqlite3_column_int64(q.get(), 2));
    r.activity_id = ColText(q.get(), 3);
    r.descriptor = ColFloats(q.get(), 4);
    out.push_back(std::move(r));
  }
  if (rc != SQLITE_DONE) return Error("reading unknown faces");
  std::reverse(out.begin(), out.end());
  return out;
}

absl::StatusOr<LabelOutcome> FaceStore::LabelUnknownSightings(
    const std::string& classroom, const std::vector<int64_t>& sighting_ids,
    const LabelTarget& target, const std::string& pipeline, int max_features, absl::Time now) {
  absl::MutexLock lock(&mu_);
  FaceStoreTxn txn(Stmt("begin"), Stmt("commit"), Stmt("rollback"));
  if (!txn.begun()) return Error("beginning a transaction");
  // Every check before any change, so a refusal names the first bad sighting.
  std::vector<std::vector<float>> descriptors;
  {
    Query q(db_,
            "SELECT s.person_id, s.classroom, u.pipeline, u.descriptor FROM sightings s "
            "LEFT JOIN unknown_faces u ON u.sighting_id = s.id WHERE s.id = ?1");
    if (!q.ok()) return Error("reading a sighting");
    for (int64_t id : sighting_ids) {
      sqlite3_reset(q.get());
      sqlite3_bind_int64(q.get(), 1, id);
      const int rc = sqlite3_step(q.get());
      if (rc == SQLITE_DONE) {
        return absl::NotFoundError(
            absl::StrFormat("sighting %s does not exist (deleted with its person or by retention)",
                            SightingIdString(id)));
      }
      if (rc != SQLITE_ROW) return Error("reading a sighting");
      const std::string sighting_classroom = ColText(q.get(), 1);
      if (sighting_classroom != classroom) {
        return absl::InvalidArgumentError(
            absl::StrFormat("sighting %s is from classroom \"%s\", not \"%s\"",
                            SightingIdString(id), sighting_classroom, classroom));
      }
      if (sqlite3_column_type(q.get(), 0) != SQLITE_NULL) {
        return absl::FailedPreconditionError(absl::StrFormat(
            "sighting %s is already labelled as %s; list the clusters again (or use Relabel)",
            SightingIdString(id), PersonIdString(sqlite3_column_int64(q.get(), 0))));
      }
      if (sqlite3_column_type(q.get(), 3) != SQLITE_NULL && ColText(q.get(), 2) == pipeline) {
        descriptors.push_back(ColFloats(q.get(), 3));
      }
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
    Bound q(Stmt("insert_person"));
    q.Text(1, classroom);
    q.Text(2, target.name);
    q.Text(3, target.role);
    q.Int(4, Micros(now));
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
    Query d(db_, "SELECT COUNT(*) FROM unknown_faces WHERE sighting_id = ?1");
    if (!d.ok()) return Error("counting descriptors");
    for (int64_t id : sighting_ids) {
      sqlite3_reset(d.get());
      sqlite3_bind_int64(d.get(), 1, id);
      if (sqlite3_step(d.get()) != SQLITE_ROW) return Error("counting descriptors");
      out.descriptors_deleted += sqlite3_column_int64(d.get(), 0);
      // The unknown_faces_named trigger deletes the descriptor row.
      Bound r(Stmt("relabel"));
      r.Int(1, id);
      r.Int(2, person_id);
      if (r.Step() != SQLITE_DONE) return Error("relabelling a sighting");
      out.relabelled += sqlite3_changes(db_) > 0 ? 1 : 0;
    }
  }
  // Spread over the list (ordered as the teacher's cluster, usually by time) rather than the
  // first few, for more varied poses.
  std::vector<std::vector<float>> chosen;
  const size_t n = descriptors.size(), k = std::min(n, static_cast<size_t>(max_features));
  for (size_t i = 0; i < k; ++i) chosen.push_back(descriptors[i * n / k]);
  if (absl::Status s = InsertFeaturesLocked(person_id, pipeline, chosen, now); !s.ok()) return s;
  out.features_added = static_cast<int64_t>(chosen.size());
  auto person = GetPersonLocked(person_id);
  if (!person.ok()) return person.status();
  out.person = *std::move(person);
  if (!txn.Commit()) return Error("committing a cluster's labels");
  return out;
}

}  // namespace rubi::server
