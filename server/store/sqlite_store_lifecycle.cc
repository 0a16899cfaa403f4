// SqliteStore's data lifecycle (docs/data-lifecycle.md): the retention
// purge, a classroom's purge, a person's export and the audit log (v6).
#include <sqlite3.h>

#include <set>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "server/store/sqlite_rows.h"
#include "server/store/sqlite_store.h"

namespace rubi::server {
namespace {

using sqlite::Stmt;
using sqlite::Txn;

constexpr char kAuditColumns[] = "SELECT id, time, actor, action, target, details FROM audit_log ";

AuditEntry ReadAudit(const Stmt& q) {
  AuditEntry e;
  e.id = q.ColInt(0);
  e.time = absl::FromUnixMicros(q.ColInt(1));
  e.actor = q.ColText(2);
  e.action = q.ColText(3);
  e.target = q.ColText(4);
  e.details = q.ColText(5);
  return e;
}

}  // namespace

absl::StatusOr<PurgeCounts> SqliteStore::PurgeExpired(const RetentionCutoffs& cutoffs,
                                                      const AuditEntry* audit) {
  absl::MutexLock lock(&mu_);
  Txn txn(db_);
  if (!txn.begun()) return Error("beginning a transaction");
  PurgeCounts counts;
  // Runs `sql` with ?1 = `before`; returns the rows it changed.
  auto run = [&](const char* sql, absl::Time before, const char* what) -> absl::StatusOr<int64_t> {
    Stmt q(db_, sql);
    if (!q.ok()) return q.Error(what);
    q.Int(1, StoreMicros(before));
    if (q.Step() != SQLITE_DONE) return Error(what);
    return static_cast<int64_t>(sqlite3_changes(db_));
  };
  auto presence_rows = [&]() -> absl::StatusOr<int64_t> {
    Stmt q(db_, "SELECT COUNT(*) FROM sighting_presence");
    if (!q.ok() || q.Step() != SQLITE_ROW) return q.Error("counting presence rows");
    return q.ColInt(0);
  };
  if (cutoffs.sightings_before) {
    auto presence_before = presence_rows();
    if (!presence_before.ok()) return presence_before.status();
    // The descriptors first, so they are counted (the cascade would not be).
    auto u =
        run("DELETE FROM unknown_faces WHERE sighting_id IN "
            "(SELECT id FROM sightings WHERE capture_time < ?1)",
            *cutoffs.sightings_before, "purging the descriptors of expired sightings");
    if (!u.ok()) return u.status();
    counts.unknown_faces += *u;
    auto n = run("DELETE FROM sightings WHERE capture_time < ?1", *cutoffs.sightings_before,
                 "purging expired sightings");
    if (!n.ok()) return n.status();
    counts.sightings = *n;
    auto presence_after = presence_rows();
    if (!presence_after.ok()) return presence_after.status();
    counts.presence_rows = *presence_before - *presence_after;
  }
  if (cutoffs.thumbnails_before) {
    auto n = run(
        "UPDATE sightings SET thumbnail = NULL WHERE thumbnail IS NOT NULL AND capture_time < ?1",
        *cutoffs.thumbnails_before, "purging expired thumbnails");
    if (!n.ok()) return n.status();
    counts.thumbnails = *n;
  }
  if (cutoffs.unknown_before) {
    auto n = run("DELETE FROM unknown_faces WHERE capture_time < ?1", *cutoffs.unknown_before,
                 "purging expired unknown-face descriptors");
    if (!n.ok()) return n.status();
    counts.unknown_faces += *n;
  }
  const bool purged = counts.sightings + counts.thumbnails + counts.unknown_faces > 0;
  if (audit != nullptr && (purged || cutoffs.audit_when_nothing_purged)) {
    AuditEntry entry = *audit;
    entry.details = AppendPurgeCounts(entry.details, counts);
    if (absl::Status s = InsertAuditLocked(&entry); !s.ok()) return s;
  }
  if (absl::Status s = txn.Commit("the retention purge"); !s.ok()) return s;
  if (purged) {
    if (absl::Status s = TruncateWalLocked("expired rows were purged"); !s.ok()) return s;
  }
  return counts;
}

absl::StatusOr<PurgeCounts> SqliteStore::PurgeClassroom(const std::string& classroom,
                                                        const AuditEntry* audit) {
  absl::MutexLock lock(&mu_);
  Txn txn(db_);
  if (!txn.begun()) return Error("beginning a transaction");
  {
    Stmt q(db_,
           "SELECT EXISTS(SELECT 1 FROM people WHERE classroom = ?1) OR "
           "EXISTS(SELECT 1 FROM activities WHERE classroom = ?1) OR "
           "EXISTS(SELECT 1 FROM sightings WHERE classroom = ?1) OR "
           "EXISTS(SELECT 1 FROM enrolment_versions WHERE classroom = ?1)");
    if (!q.ok()) return q.Error("looking up the classroom");
    q.Text(1, classroom);
    if (q.Step() != SQLITE_ROW) return q.Error("looking up the classroom");
    if (q.ColInt(0) == 0) return NothingStoredAboutClassroomError(classroom);
  }
  PurgeCounts counts;
  // In this order: the aggregate first (the sightings' delete trigger then
  // finds no row to update), descriptors before their sightings (counted),
  // sightings before the people they name, features before their people.
  struct Step {
    const char* sql;
    int64_t* count;
  };
  const Step steps[] = {
      {"DELETE FROM sighting_presence WHERE classroom = ?1", &counts.presence_rows},
      {"DELETE FROM unknown_faces WHERE classroom = ?1 OR sighting_id IN (SELECT s.id FROM "
       "sightings s JOIN people p ON p.id = s.person_id WHERE p.classroom = ?1)",
       &counts.unknown_faces},
      {"DELETE FROM sightings WHERE classroom = ?1 OR person_id IN (SELECT id FROM people "
       "WHERE classroom = ?1)",
       &counts.sightings},
      {"DELETE FROM features WHERE person_id IN (SELECT id FROM people WHERE classroom = ?1)",
       &counts.features},
      {"DELETE FROM people WHERE classroom = ?1", &counts.people},
      {"DELETE FROM activities WHERE classroom = ?1", &counts.activities},
      {"DELETE FROM enrolment_versions WHERE classroom = ?1", nullptr},
  };
  for (const Step& step : steps) {
    Stmt q(db_, step.sql);
    if (!q.ok()) return q.Error("purging the classroom");
    q.Text(1, classroom);
    if (q.Step() != SQLITE_DONE) return Error("purging the classroom");
    if (step.count != nullptr) *step.count = sqlite3_changes(db_);
  }
  if (audit != nullptr) {
    AuditEntry entry = *audit;
    entry.details = AppendPurgeCounts(entry.details, counts);
    if (absl::Status s = InsertAuditLocked(&entry); !s.ok()) return s;
  }
  if (absl::Status s = txn.Commit("the classroom's purge"); !s.ok()) return s;
  if (absl::Status s = TruncateWalLocked("the classroom was purged"); !s.ok()) return s;
  return counts;
}

absl::StatusOr<PersonExport> SqliteStore::ExportPerson(int64_t person_id, int64_t after_sighting_id,
                                                       int max_sightings) {
  // One connection under one mutex: every read below sees the same state.
  absl::MutexLock lock(&mu_);
  PersonExport out;
  auto person = GetPersonLocked(person_id);
  if (!person.ok()) return person.status();
  out.person = *std::move(person);
  {
    Stmt q(db_, "SELECT version FROM enrolment_versions WHERE classroom = ?1");
    if (!q.ok()) return q.Error("reading the enrolment version");
    q.Text(1, out.person.classroom);
    const int rc = q.Step();
    if (rc == SQLITE_ROW) out.enrolment_version = q.ColInt(0);
    if (rc != SQLITE_ROW && rc != SQLITE_DONE) return q.Error("reading the enrolment version");
  }
  {
    Stmt q(db_,
           "SELECT id, pipeline, created_at, feature FROM features WHERE person_id = ?1 "
           "ORDER BY id");
    if (!q.ok()) return q.Error("reading the features");
    q.Int(1, person_id);
    int rc;
    while ((rc = q.Step()) == SQLITE_ROW) {
      out.features.push_back(
          {q.ColInt(0), q.ColText(1), absl::FromUnixMicros(q.ColInt(2)), q.ColFloats(3)});
    }
    if (rc != SQLITE_DONE) return q.Error("reading the features");
  }
  std::set<int64_t> activity_ids;
  {
    Stmt q(db_,
           "SELECT id, person_id, classroom, robot, camera, capture_time, activity_id, box_x, "
           "box_y, box_w, box_h, identity_confidence, anger, disgust, fear, joy, sadness, "
           "surprise, neutral, pipeline, feature, thumbnail FROM sightings "
           "WHERE person_id = ?1 AND id > ?2 ORDER BY id LIMIT ?3");
    if (!q.ok()) return q.Error("reading the sightings");
    q.Int(1, person_id);
    q.Int(2, after_sighting_id);
    q.Int(3, static_cast<int64_t>(max_sightings) + 1);
    int rc;
    while ((rc = q.Step()) == SQLITE_ROW) {
      if (static_cast<int>(out.sightings.size()) == max_sightings) {
        out.more_sightings = true;
        break;
      }
      ExportedSighting e;
      e.id = q.ColInt(0);
      e.record = sqlite::ReadSighting(q, 1);
      if (auto a = ParseActivityId(e.record.activity_id); a.ok()) activity_ids.insert(*a);
      out.sightings.push_back(std::move(e));
    }
    if (rc != SQLITE_DONE && rc != SQLITE_ROW) return q.Error("reading the sightings");
  }
  {
    Stmt q(db_, absl::StrCat(sqlite::kActivityColumns, "WHERE id = ?1"));
    if (!q.ok()) return q.Error("reading the activities");
    for (int64_t id : activity_ids) {
      q.Reset();
      q.Int(1, id);
      const int rc = q.Step();
      if (rc == SQLITE_DONE) continue;
      if (rc != SQLITE_ROW) return q.Error("reading the activities");
      out.activities.push_back(sqlite::ReadActivity(q));
    }
  }
  {
    Stmt q(db_, absl::StrCat(kAuditColumns,
                             "WHERE target = ?1 OR instr(details || ' ', '=' || ?1 || ' ') > 0 "
                             "ORDER BY id LIMIT ?2"));
    if (!q.ok()) return q.Error("reading the audit log");
    q.Text(1, PersonIdString(person_id));
    q.Int(2, kMaxExportAuditEntries);
    int rc;
    while ((rc = q.Step()) == SQLITE_ROW) out.audit.push_back(ReadAudit(q));
    if (rc != SQLITE_DONE) return q.Error("reading the audit log");
  }
  return out;
}

absl::StatusOr<int64_t> SqliteStore::AppendAudit(const AuditEntry& entry) {
  absl::MutexLock lock(&mu_);
  if (absl::Status s = InsertAuditLocked(&entry); !s.ok()) return s;
  return static_cast<int64_t>(sqlite3_last_insert_rowid(db_));
}

absl::StatusOr<std::vector<AuditEntry>> SqliteStore::ListAudit(absl::Time since, int64_t after_id,
                                                               int limit) {
  absl::MutexLock lock(&mu_);
  Stmt q(db_, absl::StrCat(kAuditColumns, "WHERE time >= ?1 AND id > ?2 ORDER BY id LIMIT ?3"));
  if (!q.ok()) return q.Error("reading the audit log");
  q.Int(1, StoreMicros(since));
  q.Int(2, after_id);
  q.Int(3, limit);
  std::vector<AuditEntry> out;
  int rc;
  while ((rc = q.Step()) == SQLITE_ROW) out.push_back(ReadAudit(q));
  if (rc != SQLITE_DONE) return q.Error("reading the audit log");
  return out;
}

}  // namespace rubi::server
