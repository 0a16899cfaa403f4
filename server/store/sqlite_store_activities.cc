// SqliteStore's classrooms, activities and the analytics reads (presence,
// expression counts, timelines). docs/analytics.md has the definitions.
#include <sqlite3.h>

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "server/store/sqlite_rows.h"
#include "server/store/sqlite_store.h"

namespace rubi::server {
namespace {

using analytics::Activity;
using sqlite::kActivityColumns;
using sqlite::ReadActivity;
using sqlite::Stmt;
using sqlite::Txn;

}  // namespace

absl::Status SqliteStore::ClassroomKnownLocked(const std::string& classroom, KnownBy by,
                                               bool* known) {
  Stmt q(db_, by == KnownBy::kAnyRecord
                  ? "SELECT EXISTS(SELECT 1 FROM people WHERE classroom = ?1) OR "
                    "EXISTS(SELECT 1 FROM activities WHERE classroom = ?1) OR "
                    "EXISTS(SELECT 1 FROM sightings WHERE classroom = ?1)"
                  : "SELECT EXISTS(SELECT 1 FROM people WHERE classroom = ?1) OR "
                    "EXISTS(SELECT 1 FROM activities WHERE classroom = ?1)");
  if (!q.ok()) return q.Error("looking up a classroom");
  q.Text(1, classroom);
  if (q.Step() != SQLITE_ROW) return q.Error("looking up a classroom");
  *known = q.ColInt(0) != 0;
  return absl::OkStatus();
}

absl::StatusOr<bool> SqliteStore::ClassroomKnown(const std::string& classroom, KnownBy by) {
  absl::MutexLock lock(&mu_);
  bool known = false;
  if (absl::Status s = ClassroomKnownLocked(classroom, by, &known); !s.ok()) return s;
  return known;
}

// With the classroom, the count is a range of index sightings_by_activity
// (classroom, activity_id, ...) rather than a scan of every sighting.
absl::StatusOr<uint64_t> SqliteStore::CountActivitySightingsLocked(
    const analytics::Activity& activity) {
  Stmt q(db_, "SELECT COUNT(*) FROM sightings WHERE classroom = ?1 AND activity_id = ?2");
  if (!q.ok()) return q.Error("counting an activity's sightings");
  q.Text(1, activity.classroom);
  q.Text(2, activity.id);
  if (q.Step() != SQLITE_ROW) return q.Error("counting an activity's sightings");
  return static_cast<uint64_t>(q.ColInt(0));
}

absl::StatusOr<Activity> SqliteStore::StartActivity(const Activity& activity) {
  if (activity.classroom.empty() || activity.robot.empty() || activity.name.empty()) {
    // The validator names the empty field.
    if (absl::Status s = analytics::ValidateNewActivity(activity, {}); !s.ok()) return s;
  }
  absl::MutexLock lock(&mu_);
  Txn txn(db_);
  if (!txn.begun()) return Error("beginning a transaction");
  bool known = false;
  if (absl::Status s =
          ClassroomKnownLocked(activity.classroom, KnownBy::kPeopleOrActivities, &known);
      !s.ok()) {
    return s;
  }
  if (!known) return UnknownClassroomError(activity.classroom);
  std::vector<Activity> mine;
  {
    Stmt q(db_, absl::StrCat(kActivityColumns, "WHERE robot = ?1 ORDER BY start_time"));
    if (!q.ok()) return q.Error("reading the robot's activities");
    q.Text(1, activity.robot);
    int rc;
    while ((rc = q.Step()) == SQLITE_ROW) mine.push_back(ReadActivity(q));
    if (rc != SQLITE_DONE) return q.Error("reading the robot's activities");
  }
  if (absl::Status s = analytics::ValidateNewActivity(activity, mine); !s.ok()) return s;
  Stmt ins(db_,
           "INSERT INTO activities (classroom, robot, name, kind, start_time) "
           "VALUES (?1, ?2, ?3, ?4, ?5)");
  if (!ins.ok()) return ins.Error("inserting the activity");
  ins.Text(1, activity.classroom);
  ins.Text(2, activity.robot);
  ins.Text(3, activity.name);
  ins.Int(4, static_cast<int64_t>(activity.kind));
  ins.Int(5, absl::ToUnixMicros(activity.start));
  if (ins.Step() != SQLITE_DONE) return ins.Error("inserting the activity");
  Activity out = activity;
  out.id = ActivityIdString(sqlite3_last_insert_rowid(db_));
  out.end = absl::InfiniteFuture();
  if (absl::Status s = txn.Commit("the activity"); !s.ok()) return s;
  return out;
}

absl::StatusOr<Activity> SqliteStore::GetActivityLocked(int64_t activity_id) {
  Stmt q(db_, absl::StrCat(kActivityColumns, "WHERE id = ?1"));
  if (!q.ok()) return q.Error("reading the activity");
  q.Int(1, activity_id);
  const int rc = q.Step();
  if (rc == SQLITE_DONE) {
    return absl::NotFoundError(
        absl::StrCat("activity '", ActivityIdString(activity_id), "' not found"));
  }
  if (rc != SQLITE_ROW) return q.Error("reading the activity");
  return ReadActivity(q);
}

absl::StatusOr<Activity> SqliteStore::GetActivity(int64_t activity_id) {
  absl::MutexLock lock(&mu_);
  return GetActivityLocked(activity_id);
}

absl::StatusOr<ActivityRecord> SqliteStore::EndActivity(int64_t activity_id, absl::Time end) {
  absl::MutexLock lock(&mu_);
  Txn txn(db_);
  if (!txn.begun()) return Error("beginning a transaction");
  auto activity = GetActivityLocked(activity_id);
  if (!activity.ok()) return activity.status();
  ActivityRecord out{*std::move(activity), 0};
  if (absl::Status s = analytics::ValidateEndActivity(out.activity, end); !s.ok()) return s;
  {
    Stmt up(db_, "UPDATE activities SET end_time = ?2 WHERE id = ?1");
    if (!up.ok()) return up.Error("ending the activity");
    up.Int(1, activity_id);
    up.Int(2, absl::ToUnixMicros(end));
    if (up.Step() != SQLITE_DONE) return up.Error("ending the activity");
  }
  out.activity.end = end;
  auto n = CountActivitySightingsLocked(out.activity);
  if (!n.ok()) return n.status();
  out.sightings = *n;
  if (absl::Status s = txn.Commit("the activity's end"); !s.ok()) return s;
  return out;
}

absl::StatusOr<std::vector<ActivityRecord>> SqliteStore::ListActivities(
    const std::string& classroom, const analytics::TimeRange& range, const std::string& name,
    bool count_sightings) {
  absl::MutexLock lock(&mu_);
  // Overlap of [start, end) with [from, to); a zero-length activity counts
  // when its start is in the range.
  // The sighting counts in the same statement (column 7), each a range of
  // index sightings_by_activity, rather than a query per activity.
  Stmt q(db_,
         absl::StrCat("SELECT id, classroom, robot, name, kind, start_time, end_time",
                      count_sightings
                          ? ", (SELECT COUNT(*) FROM sightings s WHERE s.classroom = a.classroom "
                            "AND s.activity_id = 'a_' || a.id)"
                          : "",
                      " FROM activities a WHERE classroom = ?1 AND start_time < ?3 AND "
                      "(end_time IS NULL OR end_time > ?2 OR (end_time = start_time AND "
                      "start_time >= ?2)) AND (?4 = '' OR name = ?4) ORDER BY start_time, id"));
  if (!q.ok()) return q.Error("listing activities");
  q.Text(1, classroom);
  q.Int(2, StoreMicros(range.from));
  q.Int(3, StoreMicros(range.to));
  q.Text(4, name);
  std::vector<ActivityRecord> out;
  int rc;
  while ((rc = q.Step()) == SQLITE_ROW) {
    out.push_back({ReadActivity(q), count_sightings ? static_cast<uint64_t>(q.ColInt(7)) : 0});
  }
  if (rc != SQLITE_DONE) return q.Error("listing activities");
  return out;
}

absl::StatusOr<std::vector<PersonName>> SqliteStore::ClassroomPeople(const std::string& classroom) {
  absl::MutexLock lock(&mu_);
  Stmt q(db_, "SELECT id, name FROM people WHERE classroom = ?1 ORDER BY id");
  if (!q.ok()) return q.Error("reading the classroom's people");
  q.Text(1, classroom);
  std::vector<PersonName> out;
  int rc;
  while ((rc = q.Step()) == SQLITE_ROW) out.push_back({q.ColInt(0), q.ColText(1)});
  if (rc != SQLITE_DONE) return q.Error("reading the classroom's people");
  return out;
}

// kAggregate reads sighting_presence (about people-per-activity rows instead
// of every sighting). A row whose [first_time, last_time] lies inside
// [lo, hi) is present, one outside it is absent; only a row straddling a
// bound of the range (an activity clipped by the range) is decided by an
// index probe into sightings for one sighting in [lo, hi).
absl::StatusOr<std::vector<std::pair<std::string, int64_t>>> SqliteStore::Presence(
    const std::string& classroom, const analytics::TimeRange& range, PresenceSource source) {
  const int64_t lo = StoreMicros(range.from), hi = StoreMicros(range.to);
  absl::MutexLock lock(&mu_);
  std::vector<std::pair<std::string, int64_t>> out;
  if (source == PresenceSource::kSightings) {
    Stmt q(db_,
           "SELECT activity_id, person_id FROM sightings WHERE classroom = ?1 AND "
           "activity_id != '' AND person_id IS NOT NULL AND capture_time >= ?2 AND "
           "capture_time < ?3 GROUP BY activity_id, person_id");
    if (!q.ok()) return q.Error("preparing the presence query");
    q.Text(1, classroom);
    q.Int(2, lo);
    q.Int(3, hi);
    int rc;
    while ((rc = q.Step()) == SQLITE_ROW) out.emplace_back(q.ColText(0), q.ColInt(1));
    if (rc != SQLITE_DONE) return q.Error("reading who was seen in each activity");
    return out;
  }
  Stmt q(db_,
         "SELECT activity_id, person_id, first_time, last_time FROM sighting_presence "
         "WHERE classroom = ?1");
  if (!q.ok()) return q.Error("preparing the presence query");
  q.Text(1, classroom);
  Stmt probe(db_,
             "SELECT 1 FROM sightings WHERE classroom = ?1 AND activity_id = ?2 AND "
             "person_id = ?3 AND capture_time >= ?4 AND capture_time < ?5 LIMIT 1");
  if (!probe.ok()) return probe.Error("preparing the presence probe");
  int rc;
  while ((rc = q.Step()) == SQLITE_ROW) {
    const int64_t person = q.ColInt(1);
    const int64_t first = q.ColInt(2), last = q.ColInt(3);
    if (last < lo || first >= hi) continue;
    bool seen = first >= lo && last < hi;
    if (!seen) {
      probe.Text(1, classroom);
      probe.Text(2, q.ColView(0));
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
    if (seen) out.emplace_back(q.ColText(0), person);
  }
  if (rc != SQLITE_DONE) return q.Error("reading who was seen in each activity");
  return out;
}

absl::StatusOr<std::vector<PresenceRow>> SqliteStore::PresenceAggregate(
    const std::string& classroom) {
  absl::MutexLock lock(&mu_);
  Stmt q(db_,
         "SELECT activity_id, person_id, sightings, first_time, last_time FROM "
         "sighting_presence WHERE classroom = ?1 ORDER BY activity_id, person_id");
  if (!q.ok()) return q.Error("reading the presence aggregate");
  q.Text(1, classroom);
  std::vector<PresenceRow> out;
  int rc;
  while ((rc = q.Step()) == SQLITE_ROW) {
    out.push_back({q.ColText(0), q.ColInt(1), q.ColInt(2), q.ColInt(3), q.ColInt(4)});
  }
  if (rc != SQLITE_DONE) return q.Error("reading the presence aggregate");
  return out;
}

namespace {

// The rows a SightingFilter keeps and the key a presence groups by
// (records.h), over `sightings s LEFT JOIN people p ON p.id = s.person_id`.
// ?5: include adults (0/1); ?6: the presence bin in microseconds (0: every
// sighting is its own presence).
constexpr char kFilterWhere[] =
    "(?5 OR CASE WHEN s.person_id IS NOT NULL THEN p.role NOT IN ('adult', 'teacher') "
    "ELSE s.age_years IS NULL OR s.age_years < ?7 END)";
constexpr char kPresenceKey[] =
    "s.person_id, CASE WHEN s.person_id IS NULL THEN s.track_id END, "
    "CASE WHEN ?6 = 0 OR (s.person_id IS NULL AND s.track_id IS NULL) THEN s.id END, "
    "s.capture_time / MAX(?6, 1)";

void BindFilter(sqlite::Stmt& q, const SightingFilter& f) {
  q.Int(5, f.include_adults ? 1 : 0);
  q.Int(6, std::max<int64_t>(0, absl::ToInt64Microseconds(f.presence_bin)));
  q.Real(7, kAdultAgeYears);
}

}  // namespace

absl::StatusOr<std::vector<ActivityExpressionCounts>> SqliteStore::ExpressionCounts(
    const std::string& classroom, const analytics::TimeRange& range, double threshold,
    const SightingFilter& filter) {
  absl::MutexLock lock(&mu_);
  std::string inner = "SELECT s.activity_id AS activity_id";
  for (analytics::Channel c : analytics::kAllChannels) {
    absl::StrAppend(&inner, ", AVG(s.", analytics::ChannelName(c), ") AS ",
                    analytics::ChannelName(c));
  }
  absl::StrAppend(&inner,
                  " FROM sightings s LEFT JOIN people p ON p.id = s.person_id WHERE s.classroom = "
                  "?1 AND s.activity_id != '' AND s.capture_time >= ?2 AND s.capture_time < ?3 "
                  "AND ",
                  kFilterWhere, " GROUP BY s.activity_id, ", kPresenceKey);
  Stmt q(db_, absl::StrCat("SELECT activity_id, COUNT(*), SUM(anger > ?4), SUM(disgust > ?4), "
                           "SUM(fear > ?4), SUM(joy > ?4), SUM(sadness > ?4), SUM(surprise > ?4), "
                           "SUM(neutral > ?4) FROM (",
                           inner, ") GROUP BY activity_id"));
  if (!q.ok()) return q.Error("counting sightings per activity");
  q.Text(1, classroom);
  q.Int(2, StoreMicros(range.from));
  q.Int(3, StoreMicros(range.to));
  q.Real(4, threshold);
  BindFilter(q, filter);
  std::vector<ActivityExpressionCounts> out;
  int rc;
  while ((rc = q.Step()) == SQLITE_ROW) {
    ActivityExpressionCounts c;
    c.activity_id = q.ColText(0);
    c.faces = static_cast<uint64_t>(q.ColInt(1));
    for (int i = 0; i < analytics::kNumChannels; ++i) {
      c.above[i] = static_cast<uint64_t>(q.ColInt(2 + i));
    }
    out.push_back(std::move(c));
  }
  if (rc != SQLITE_DONE) return q.Error("counting sightings per activity");
  return out;
}

absl::StatusOr<std::vector<ChannelSample>> SqliteStore::ChannelSamples(
    const std::string& classroom, const std::string& activity_id, analytics::Channel channel,
    const analytics::TimeRange& range, const SightingFilter& filter) {
  absl::MutexLock lock(&mu_);
  // The channel name is one of seven fixed column names, never user text.
  Stmt q(db_,
         absl::StrCat("SELECT MIN(s.capture_time) AS t, AVG(s.", analytics::ChannelName(channel),
                      ") FROM sightings s LEFT JOIN people p ON p.id = s.person_id WHERE "
                      "s.classroom = ?1 AND s.activity_id = ?2 AND s.capture_time >= ?3 AND "
                      "s.capture_time < ?4 AND ",
                      kFilterWhere, " GROUP BY ", kPresenceKey, " ORDER BY t, MIN(s.id)"));
  if (!q.ok()) return q.Error("reading the timeline");
  q.Text(1, classroom);
  q.Text(2, activity_id);
  q.Int(3, StoreMicros(range.from));
  q.Int(4, StoreMicros(range.to));
  BindFilter(q, filter);
  std::vector<ChannelSample> out;
  int rc;
  while ((rc = q.Step()) == SQLITE_ROW) {
    out.push_back({absl::FromUnixMicros(q.ColInt(0)), static_cast<float>(q.ColReal(1))});
  }
  if (rc != SQLITE_DONE) return q.Error("reading the timeline");
  return out;
}

}  // namespace rubi::server
