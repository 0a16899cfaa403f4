// SqliteStore's sightings: group-committed inserts, reads and relabels.
#include <sqlite3.h>

#include "absl/strings/str_format.h"
#include "server/store/sqlite_rows.h"
#include "server/store/sqlite_store.h"

namespace rubi::server {
using sqlite::Stmt;
using sqlite::Txn;

// A frame without an activity id belongs to its robot's activity whose
// [start, end) (open: to the future) contains the capture time, if any.
std::string SqliteStore::OpenActivityAtLocked(const SightingRecord& r) {
  if (r.robot.empty()) return "";
  Stmt q(db_, Prepared("activity_at"));
  q.Text(1, r.robot);
  q.Text(2, r.classroom);
  q.Int(3, absl::ToUnixMicros(r.capture_time));
  if (q.Step() != SQLITE_ROW) return "";
  return ActivityIdString(q.ColInt(0));
}

absl::StatusOr<std::vector<int64_t>> SqliteStore::InsertSightingsLocked(
    const std::vector<SightingRecord>& rows) {
  std::vector<int64_t> ids;
  ids.reserve(rows.size());
  // The faces of one frame share robot, classroom and time: one lookup.
  const SightingRecord* looked_up = nullptr;
  std::string open_activity;
  for (const SightingRecord& r : rows) {
    if (r.activity_id.empty() &&
        (looked_up == nullptr || looked_up->robot != r.robot ||
         looked_up->classroom != r.classroom || looked_up->capture_time != r.capture_time)) {
      open_activity = OpenActivityAtLocked(r);
      looked_up = &r;
    }
    Stmt q(db_, Prepared("insert_sighting"));
    if (r.person_id) q.Int(1, *r.person_id);
    q.Text(2, r.classroom);
    q.Text(3, r.robot);
    q.Text(4, r.camera);
    q.Int(5, absl::ToUnixMicros(r.capture_time));
    q.Text(6, r.activity_id.empty() ? open_activity : r.activity_id);
    for (int i = 0; i < 4; ++i) q.Real(7 + i, r.box[i]);
    q.Real(11, r.identity_confidence);
    for (int i = 0; i < 7; ++i) q.Real(12 + i, r.expressions[i]);
    q.Text(19, r.pipeline);
    // An unknown face's descriptor is a biometric template of someone never
    // enrolled (a parent, a visitor): not in sightings, only in unknown_faces
    // when faces.cluster_unknown keeps it, under its retention.
    q.Floats(20, r.person_id ? r.feature : std::vector<float>{});
    q.Blob(21, r.thumbnail);
    if (!r.person_id && r.age_years) q.Real(22, *r.age_years);
    if (r.track_id) q.Int(23, *r.track_id);
    const int rc = q.Step();
    if (rc == SQLITE_CONSTRAINT && r.person_id) {
      // The only constraint a sighting can break: its person was deleted
      // after the frame was classified.
      return PersonDeletedMeanwhileError(*r.person_id);
    }
    if (rc != SQLITE_DONE) return Error("inserting a sighting");
    ids.push_back(sqlite3_last_insert_rowid(db_));
    if (r.keep_unknown_descriptor && !r.person_id && !r.feature.empty()) {
      Stmt u(db_, Prepared("insert_unknown_face"));
      u.Int(1, ids.back());
      u.Text(2, r.classroom);
      u.Int(3, ids.front());  // the frame's first sighting: the cannot-link key
      u.Text(4, r.pipeline);
      u.Int(5, absl::ToUnixMicros(r.capture_time));
      u.Floats(6, r.feature);
      if (u.Step() != SQLITE_DONE) return Error("inserting an unknown face's descriptor");
    }
  }
  return ids;
}

std::vector<SightingWriter::Ids> SqliteStore::WriteSightingBatch(
    std::span<const std::vector<SightingRecord>* const> batch) {
  std::vector<SightingWriter::Ids> results;
  results.reserve(batch.size());
  size_t rows = 0;
  for (const auto* b : batch) rows += b->size();
  auto fail_all = [&](const absl::Status& s) {
    results.assign(batch.size(), s);
    return results;
  };
  absl::MutexLock lock(&mu_);
  Txn txn(db_);
  if (!txn.begun()) return fail_all(Error("beginning a transaction for sightings"));
  bool any_ok = false;
  bool any_descriptor = false;
  for (const auto* frame : batch) {
    // A savepoint per frame: one frame's failure must not cost the others.
    if (!sqlite::Exec(db_, "SAVEPOINT frame").ok()) {
      return fail_all(Error("opening a savepoint for a frame's sightings"));
    }
    auto ids = InsertSightingsLocked(*frame);
    if (!ids.ok()) {
      if (!sqlite::Exec(db_, "ROLLBACK TO frame").ok()) {
        return fail_all(Error("rolling back a frame's sightings"));
      }
    } else {
      any_ok = true;
      for (const SightingRecord& r : *frame) any_descriptor |= r.keep_unknown_descriptor;
    }
    if (!sqlite::Exec(db_, "RELEASE frame").ok()) {
      return fail_all(Error("releasing a frame's savepoint"));
    }
    results.push_back(std::move(ids));
  }
  if (!any_ok) return results;  // the transaction rolls back: nothing to keep
  if (any_descriptor) {
    // A failed purge must not cost the frames: it is retried in a later batch.
    MaybePurgeUnknownLocked().IgnoreError();
  }
  if (absl::Status c = txn.Commit("sightings"); !c.ok()) {
    const absl::Status s = absl::InternalError(absl::StrFormat(
        "store: committing %d sighting(s) of %d frame(s) failed, none was stored: %s", rows,
        batch.size(), sqlite3_errmsg(db_)));
    for (auto& r : results) {
      if (r.ok()) r = s;
    }
  }
  return results;
}

absl::StatusOr<SightingRecord> SqliteStore::GetSighting(int64_t sighting_id) {
  absl::MutexLock lock(&mu_);
  Stmt q(db_, Prepared("get_sighting"));
  q.Int(1, sighting_id);
  int rc = q.Step();
  if (rc == SQLITE_DONE) return SightingNotFoundError(sighting_id);
  if (rc != SQLITE_ROW) return Error("reading a sighting");
  SightingRecord r = sqlite::ReadSighting(q, 0);
  if (!q.ColNull(21)) r.age_years = static_cast<float>(q.ColReal(21));
  if (!q.ColNull(22)) r.track_id = q.ColInt(22);
  return r;
}

absl::StatusOr<TrackRecord> SqliteStore::GetTrack(int64_t track_id) {
  absl::MutexLock lock(&mu_);
  return GetTrackLocked(track_id);
}

absl::StatusOr<TrackRecord> SqliteStore::GetTrackLocked(int64_t track_id) {
  TrackRecord out;
  out.track_id = track_id;
  {
    Stmt q(db_, "SELECT classroom, COUNT(*), MIN(id) FROM sightings WHERE track_id = ?1");
    if (!q.ok()) return q.Error("reading a track");
    q.Int(1, track_id);
    if (q.Step() != SQLITE_ROW) return Error("reading a track");
    if (q.ColInt(1) == 0) return TrackNotFoundError(track_id);
    out.classroom = q.ColText(0);
    out.sightings = q.ColInt(1);
    out.first_sighting = q.ColInt(2);
  }
  Stmt q(db_,
         "SELECT person_id FROM sightings WHERE track_id = ?1 GROUP BY person_id "
         "ORDER BY COUNT(*) DESC, MIN(id) LIMIT 1");
  if (!q.ok()) return q.Error("reading a track");
  q.Int(1, track_id);
  if (q.Step() != SQLITE_ROW) return Error("reading a track");
  if (!q.ColNull(0)) out.majority = q.ColInt(0);
  return out;
}

absl::StatusOr<int64_t> SqliteStore::RelabelTrack(int64_t track_id,
                                                  std::optional<int64_t> person_id,
                                                  const AuditEntry* audit) {
  absl::MutexLock lock(&mu_);
  Txn txn(db_);
  if (!txn.begun()) return Error("beginning a transaction");
  auto track = GetTrackLocked(track_id);
  if (!track.ok()) return track.status();
  if (person_id) {
    auto person = GetPersonLocked(*person_id);
    if (!person.ok()) return person.status();
    if (person->classroom != track->classroom) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "person %s is enrolled in classroom \"%s\" but track %s is from classroom \"%s\"",
          PersonIdString(*person_id), person->classroom, TrackIdString(track_id),
          track->classroom));
    }
  }
  // Marked unknown, a sighting keeps no descriptor (as Relabel).
  Stmt q(db_,
         "UPDATE sightings SET person_id = ?2, feature = CASE WHEN ?2 IS NULL THEN NULL ELSE "
         "feature END WHERE track_id = ?1 AND person_id IS NOT ?2");
  if (!q.ok()) return q.Error("relabelling a track");
  q.Int(1, track_id);
  if (person_id) q.Int(2, *person_id);
  if (q.Step() != SQLITE_DONE) return Error("relabelling a track");
  const int64_t changed = sqlite3_changes(db_);
  if (absl::Status s = InsertAuditLocked(audit); !s.ok()) return s;
  if (absl::Status s = txn.Commit("a track relabel"); !s.ok()) return s;
  return changed;
}

absl::StatusOr<int64_t> SqliteStore::CountSightings() {
  absl::MutexLock lock(&mu_);
  Stmt q(db_, Prepared("count_sightings"));
  if (q.Step() != SQLITE_ROW) return Error("counting sightings");
  return q.ColInt(0);
}

absl::StatusOr<RelabelOutcome> SqliteStore::Relabel(int64_t sighting_id,
                                                    std::optional<int64_t> person_id,
                                                    const RelabelOptions& options) {
  absl::MutexLock lock(&mu_);
  Txn txn(db_);
  if (!txn.begun()) return Error("beginning a transaction");
  RelabelOutcome out;
  std::vector<float> feature;
  std::string pipeline;
  int64_t capture_time = 0;
  {
    Stmt q(db_, Prepared("get_sighting"));
    q.Int(1, sighting_id);
    int rc = q.Step();
    if (rc == SQLITE_DONE) return SightingNotFoundError(sighting_id);
    if (rc != SQLITE_ROW) return Error("reading a sighting");
    if (!q.ColNull(0)) out.previous = q.ColInt(0);
    out.classroom = q.ColText(1);
    capture_time = q.ColInt(4);
    pipeline = q.ColText(18);
    feature = q.ColFloats(19);
  }
  if (person_id) {
    auto person = GetPersonLocked(*person_id);
    if (!person.ok()) return person.status();
    if (person->classroom != out.classroom) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "person %s is enrolled in classroom \"%s\" but sighting %s is from classroom \"%s\"",
          PersonIdString(*person_id), person->classroom, SightingIdString(sighting_id),
          out.classroom));
    }
  }
  {
    Stmt q(db_, Prepared("relabel"));
    q.Int(1, sighting_id);
    if (person_id) q.Int(2, *person_id);
    if (q.Step() != SQLITE_DONE) return Error("relabelling a sighting");
  }
  const bool to_unknown = !person_id && !feature.empty();
  if (to_unknown) {
    // An unknown face keeps no descriptor in sightings; under
    // faces.cluster_unknown it joins the unknown faces (its own frame key:
    // the frame's other faces are not known any more).
    Stmt clear(db_, "UPDATE sightings SET feature = NULL WHERE id = ?1");
    if (!clear.ok()) return clear.Error("clearing a relabelled sighting's descriptor");
    clear.Int(1, sighting_id);
    if (clear.Step() != SQLITE_DONE) return Error("clearing a relabelled sighting's descriptor");
    if (options.keep_unknown_descriptor) {
      Stmt u(db_,
             "INSERT OR REPLACE INTO unknown_faces (sighting_id, classroom, frame_key, pipeline, "
             "capture_time, descriptor) VALUES (?1, ?2, ?1, ?3, ?4, ?5)");
      if (!u.ok()) return u.Error("keeping an unknown face's descriptor");
      u.Int(1, sighting_id);
      u.Text(2, out.classroom);
      u.Text(3, pipeline);
      u.Int(4, capture_time);
      u.Floats(5, feature);
      if (u.Step() != SQLITE_DONE) return Error("keeping an unknown face's descriptor");
    }
  }
  if (absl::Status s = InsertAuditLocked(options.audit); !s.ok()) return s;
  if (absl::Status s = txn.Commit("a relabel"); !s.ok()) return s;
  if (to_unknown && !options.keep_unknown_descriptor) {
    if (absl::Status s = TruncateWalLocked("the sighting was relabelled"); !s.ok()) return s;
  }
  return out;
}

}  // namespace rubi::server
