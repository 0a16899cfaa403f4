// PostgresStore's data lifecycle (docs/data-lifecycle.md): the retention
// purge, a classroom's purge, a person's export and the audit log (v6).
#include <set>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "server/store/postgres_store.h"
#include "server/store/postgres_store_internal.h"

namespace rubi::server {
namespace {

using pg::Int;
using pg::Text;

constexpr char kAuditColumns[] = "SELECT id, time, actor, action, target, details FROM audit_log ";
constexpr char kTouchedTables[] =
    "sightings, unknown_faces, sighting_presence, people, features, activities, "
    "enrolment_versions";

AuditEntry ReadAudit(const pqxx::row& r) {
  AuditEntry e;
  e.id = Int(r[0]);
  e.time = absl::FromUnixMicros(Int(r[1]));
  e.actor = Text(r[2]);
  e.action = Text(r[3]);
  e.target = Text(r[4]);
  e.details = Text(r[5]);
  return e;
}

}  // namespace

absl::StatusOr<PurgeCounts> PostgresStore::PurgeExpired(const RetentionCutoffs& cutoffs,
                                                        const AuditEntry* audit) {
  auto purged = Call(
      Mode::kWrite, "the retention purge",
      [&](pqxx::transaction_base& txn) -> absl::StatusOr<PurgeCounts> {
        PurgeCounts counts;
        auto run = [&](const char* sql, absl::Time before) {
          return static_cast<int64_t>(txn.exec_params(sql, StoreMicros(before)).affected_rows());
        };
        if (cutoffs.sightings_before) {
          const int64_t presence_before =
              Int(txn.exec("SELECT COUNT(*) FROM sighting_presence")[0][0]);
          // The descriptors first, so they are counted (the cascade would not be).
          counts.unknown_faces +=
              run("DELETE FROM unknown_faces WHERE sighting_id IN "
                  "(SELECT id FROM sightings WHERE capture_time < $1)",
                  *cutoffs.sightings_before);
          counts.sightings =
              run("DELETE FROM sightings WHERE capture_time < $1", *cutoffs.sightings_before);
          counts.presence_rows =
              presence_before - Int(txn.exec("SELECT COUNT(*) FROM sighting_presence")[0][0]);
        }
        if (cutoffs.thumbnails_before) {
          counts.thumbnails =
              run("UPDATE sightings SET thumbnail = NULL WHERE thumbnail IS NOT NULL AND "
                  "capture_time < $1",
                  *cutoffs.thumbnails_before);
        }
        if (cutoffs.unknown_before) {
          counts.unknown_faces +=
              run("DELETE FROM unknown_faces WHERE capture_time < $1", *cutoffs.unknown_before);
        }
        const bool any = counts.sightings + counts.thumbnails + counts.unknown_faces > 0;
        if (audit != nullptr && (any || cutoffs.audit_when_nothing_purged)) {
          AuditEntry entry = *audit;
          entry.details = AppendPurgeCounts(entry.details, counts);
          pg::InsertAuditIn(txn, &entry);
        }
        return counts;
      });
  if (!purged.ok()) return purged;
  if (purged->sightings + purged->thumbnails + purged->unknown_faces > 0) {
    if (absl::Status s = VacuumAfterDeletion("expired rows were purged",
                                             "sightings, unknown_faces, sighting_presence");
        !s.ok()) {
      return s;
    }
  }
  return purged;
}

absl::StatusOr<PurgeCounts> PostgresStore::PurgeClassroom(const std::string& classroom,
                                                          const AuditEntry* audit) {
  auto purged = Call(
      Mode::kWrite, "purging a classroom",
      [&](pqxx::transaction_base& txn) -> absl::StatusOr<PurgeCounts> {
        const bool known = txn.exec_params1(
                                  "SELECT EXISTS(SELECT 1 FROM people WHERE classroom = $1) OR "
                                  "EXISTS(SELECT 1 FROM activities WHERE classroom = $1) OR "
                                  "EXISTS(SELECT 1 FROM sightings WHERE classroom = $1) OR "
                                  "EXISTS(SELECT 1 FROM enrolment_versions WHERE classroom = $1)",
                                  pg::Str(classroom))[0]
                               .as<bool>();
        if (!known) return NothingStoredAboutClassroomError(classroom);
        // The people first, locked against concurrent frames and labelling
        // (a frame naming one of them then fails its foreign key alone).
        txn.exec_params("SELECT id FROM people WHERE classroom = $1 ORDER BY id FOR UPDATE",
                        pg::Str(classroom));
        PurgeCounts counts;
        auto run = [&](const char* sql) {
          return static_cast<int64_t>(txn.exec_params(sql, pg::Str(classroom)).affected_rows());
        };
        // The aggregate first (the sightings' delete trigger then finds
        // nothing to update), descriptors before their sightings (counted),
        // sightings before the people they name, features before people.
        counts.presence_rows = run("DELETE FROM sighting_presence WHERE classroom = $1");
        counts.unknown_faces = run(
            "DELETE FROM unknown_faces WHERE classroom = $1 OR sighting_id IN (SELECT s.id FROM "
            "sightings s JOIN people p ON p.id = s.person_id WHERE p.classroom = $1)");
        counts.sightings =
            run("DELETE FROM sightings WHERE classroom = $1 OR person_id IN (SELECT id FROM people "
                "WHERE classroom = $1)");
        counts.features =
            run("DELETE FROM features WHERE person_id IN (SELECT id FROM people WHERE classroom = "
                "$1)");
        counts.people = run("DELETE FROM people WHERE classroom = $1");
        counts.activities = run("DELETE FROM activities WHERE classroom = $1");
        run("DELETE FROM enrolment_versions WHERE classroom = $1");
        if (audit != nullptr) {
          AuditEntry entry = *audit;
          entry.details = AppendPurgeCounts(entry.details, counts);
          pg::InsertAuditIn(txn, &entry);
        }
        return counts;
      });
  if (!purged.ok()) return purged;
  if (absl::Status s = VacuumAfterDeletion("the classroom was purged", kTouchedTables); !s.ok()) {
    return s;
  }
  return purged;
}

absl::StatusOr<PersonExport> PostgresStore::ExportPerson(int64_t person_id,
                                                         int64_t after_sighting_id,
                                                         int max_sightings) {
  return Call(
      Mode::kSnapshot, "exporting a person",
      [&](pqxx::transaction_base& txn) -> absl::StatusOr<PersonExport> {
        PersonExport out;
        auto person = pg::GetPersonIn(txn, person_id, false);
        if (!person.ok()) return person.status();
        out.person = *std::move(person);
        const pqxx::result v =
            txn.exec_params("SELECT version FROM enrolment_versions WHERE classroom = $1",
                            pg::Str(out.person.classroom));
        if (!v.empty()) out.enrolment_version = Int(v[0][0]);
        for (const pqxx::row& r : txn.exec_params(
                 "SELECT id, pipeline, created_at, feature FROM features WHERE person_id = $1 "
                 "ORDER BY id",
                 person_id)) {
          out.features.push_back(
              {Int(r[0]), Text(r[1]), absl::FromUnixMicros(Int(r[2])), pg::Floats(r[3])});
        }
        std::set<int64_t> activity_ids;
        const pqxx::result rows = txn.exec_params(
            "SELECT id, person_id, classroom, robot, camera, capture_time, activity_id, box_x, "
            "box_y, box_w, box_h, identity_confidence, anger, disgust, fear, joy, sadness, "
            "surprise, neutral, pipeline, feature, thumbnail FROM sightings "
            "WHERE person_id = $1 AND id > $2 ORDER BY id LIMIT $3",
            person_id, after_sighting_id, static_cast<int64_t>(max_sightings) + 1);
        for (const pqxx::row& q : rows) {
          if (static_cast<int>(out.sightings.size()) == max_sightings) {
            out.more_sightings = true;
            break;
          }
          ExportedSighting e;
          e.id = Int(q[0]);
          e.record = pg::ReadSighting(q, 1);
          if (auto a = ParseActivityId(e.record.activity_id); a.ok()) activity_ids.insert(*a);
          out.sightings.push_back(std::move(e));
        }
        if (!activity_ids.empty()) {
          for (const pqxx::row& q : txn.exec_params(
                   absl::StrCat(pg::kActivityColumns, "WHERE id = ANY($1::int8[]) ORDER BY id"),
                   pg::Int8Array({activity_ids.begin(), activity_ids.end()}))) {
            out.activities.push_back(pg::ReadActivity(q));
          }
        }
        for (const pqxx::row& r : txn.exec_params(
                 absl::StrCat(kAuditColumns,
                              "WHERE target = $1 OR strpos(details || ' ', '=' || $1 || ' ') > 0 "
                              "ORDER BY id LIMIT $2"),
                 pg::Str(PersonIdString(person_id)), kMaxExportAuditEntries)) {
          out.audit.push_back(ReadAudit(r));
        }
        return out;
      });
}

absl::StatusOr<int64_t> PostgresStore::AppendAudit(const AuditEntry& entry) {
  return Call(Mode::kStatement, "writing an audit entry",
              [&](pqxx::transaction_base& txn) -> absl::StatusOr<int64_t> {
                return pg::InsertAuditIn(txn, &entry);
              });
}

absl::StatusOr<std::vector<AuditEntry>> PostgresStore::ListAudit(absl::Time since, int64_t after_id,
                                                                 int limit) {
  return Call(
      Mode::kStatement, "reading the audit log",
      [&](pqxx::transaction_base& txn) -> absl::StatusOr<std::vector<AuditEntry>> {
        std::vector<AuditEntry> out;
        for (const pqxx::row& r : txn.exec_params(
                 absl::StrCat(kAuditColumns, "WHERE time >= $1 AND id > $2 ORDER BY id LIMIT $3"),
                 StoreMicros(since), after_id, limit)) {
          out.push_back(ReadAudit(r));
        }
        return out;
      });
}

}  // namespace rubi::server
