#include "server/presence_query.h"

#include "server/sql_util.h"

namespace rubi::server {
absl::Status MarkPresence(sqlite3* db, const std::string& classroom, int64_t lo, int64_t hi,
                          const absl::flat_hash_map<std::string, size_t>& rows,
                          const absl::flat_hash_map<int64_t, size_t>& people,
                          analytics::PresenceTable* table, PresenceSource source) {
  if (source == PresenceSource::kSightings) {
    sql::Stmt q(db,
                "SELECT activity_id, person_id FROM sightings WHERE classroom = ?1 AND "
                "activity_id != '' AND person_id IS NOT NULL AND capture_time >= ?2 AND "
                "capture_time < ?3 GROUP BY activity_id, person_id");
    if (!q.ok()) return q.Error("preparing the presence query");
    q.Text(1, classroom);
    q.Int(2, lo);
    q.Int(3, hi);
    int rc;
    while ((rc = q.Step()) == SQLITE_ROW) {
      auto r = rows.find(q.ColText(0));
      auto p = people.find(q.ColInt(1));
      if (r == rows.end() || p == people.end()) continue;
      if (auto s = table->MarkSeen(r->second, p->second); !s.ok()) return s;
    }
    if (rc != SQLITE_DONE) return q.Error("reading who was seen in each activity");
    return absl::OkStatus();
  }

  sql::Stmt q(db,
              "SELECT activity_id, person_id, first_time, last_time FROM sighting_presence "
              "WHERE classroom = ?1");
  if (!q.ok()) return q.Error("preparing the presence query");
  q.Text(1, classroom);
  sql::Stmt probe(db,
                  "SELECT 1 FROM sightings WHERE classroom = ?1 AND activity_id = ?2 AND "
                  "person_id = ?3 AND capture_time >= ?4 AND capture_time < ?5 LIMIT 1");
  if (!probe.ok()) return probe.Error("preparing the presence probe");
  int rc;
  while ((rc = q.Step()) == SQLITE_ROW) {
    auto r = rows.find(q.ColView(0));
    if (r == rows.end()) continue;
    const int64_t person = q.ColInt(1);
    auto p = people.find(person);
    if (p == people.end()) continue;
    const int64_t first = q.ColInt(2), last = q.ColInt(3);
    if (last < lo || first >= hi) continue;
    bool seen = first >= lo && last < hi;
    if (!seen) {
      probe.Text(1, classroom);
      probe.Text(2, r->first);
      probe.Int(3, person);
      probe.Int(4, lo);
      probe.Int(5, hi);
      const int prc = probe.Step();
      if (prc != SQLITE_ROW && prc != SQLITE_DONE) {
        return probe.Error("probing for a sighting at the edge of the range");
      }
      seen = prc == SQLITE_ROW;
      probe.Reset();
    }
    if (seen) {
      if (auto s = table->MarkSeen(r->second, p->second); !s.ok()) return s;
    }
  }
  if (rc != SQLITE_DONE) return q.Error("reading who was seen in each activity");
  return absl::OkStatus();
}

}  // namespace rubi::server
