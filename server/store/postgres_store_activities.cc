// PostgresStore's classrooms, activities and the analytics reads (presence,
// expression counts, timelines). docs/analytics.md has the definitions.
#include <algorithm>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "server/store/postgres_store.h"
#include "server/store/postgres_store_internal.h"

namespace rubi::server {
namespace {

using analytics::Activity;
using pg::Int;
using pg::kActivityColumns;
using pg::ReadActivity;
using pg::Text;

// Key space of the per-robot transaction advisory locks ("rubi"), apart
// from the migrations' single-key lock.
constexpr int kRobotLockSpace = 0x72756269;

bool ClassroomKnownIn(pqxx::transaction_base& txn, const std::string& classroom, KnownBy by) {
  const pqxx::row r = txn.exec_params1(
      by == KnownBy::kAnyRecord ? "SELECT EXISTS(SELECT 1 FROM people WHERE classroom = $1) OR "
                                  "EXISTS(SELECT 1 FROM activities WHERE classroom = $1) OR "
                                  "EXISTS(SELECT 1 FROM sightings WHERE classroom = $1)"
                                : "SELECT EXISTS(SELECT 1 FROM people WHERE classroom = $1) OR "
                                  "EXISTS(SELECT 1 FROM activities WHERE classroom = $1)",
      pg::Str(classroom));
  return r[0].as<bool>();
}

// Within the activity's classroom: a range of sightings_by_activity
// (classroom, activity_id, ...).
uint64_t CountActivitySightingsIn(pqxx::transaction_base& txn, const analytics::Activity& a) {
  return static_cast<uint64_t>(Int(
      txn.exec_params1("SELECT COUNT(*) FROM sightings WHERE classroom = $1 AND activity_id = $2",
                       pg::Str(a.classroom), pg::Str(a.id))[0]));
}

}  // namespace

absl::StatusOr<bool> PostgresStore::ClassroomKnown(const std::string& classroom, KnownBy by) {
  return Call(Mode::kStatement, "looking up a classroom",
              [&](pqxx::transaction_base& txn) -> absl::StatusOr<bool> {
                return ClassroomKnownIn(txn, classroom, by);
              });
}

absl::StatusOr<Activity> PostgresStore::StartActivity(const Activity& activity) {
  if (activity.classroom.empty() || activity.robot.empty() || activity.name.empty()) {
    // The validator names the empty field.
    if (absl::Status s = analytics::ValidateNewActivity(activity, {}); !s.ok()) return s;
  }
  return Call(Mode::kWrite, "starting an activity",
              [&](pqxx::transaction_base& txn) -> absl::StatusOr<Activity> {
                // One robot's StartActivity at a time across every replica: the
                // overlap check and the insert cannot interleave with another's.
                txn.exec_params("SELECT pg_advisory_xact_lock($1::int4, hashtext($2))",
                                kRobotLockSpace, pg::Str(activity.robot));
                if (!ClassroomKnownIn(txn, activity.classroom, KnownBy::kPeopleOrActivities)) {
                  return UnknownClassroomError(activity.classroom);
                }
                std::vector<Activity> mine;
                for (const pqxx::row& q : txn.exec_params(
                         absl::StrCat(kActivityColumns, "WHERE robot = $1 ORDER BY start_time, id"),
                         pg::Str(activity.robot))) {
                  mine.push_back(ReadActivity(q));
                }
                if (absl::Status s = analytics::ValidateNewActivity(activity, mine); !s.ok()) {
                  return s;
                }
                const pqxx::row id = txn.exec_params1(
                    "INSERT INTO activities (classroom, robot, name, kind, start_time) "
                    "VALUES ($1, $2, $3, $4, $5) RETURNING id",
                    pg::Str(activity.classroom), pg::Str(activity.robot), pg::Str(activity.name),
                    static_cast<int>(activity.kind), absl::ToUnixMicros(activity.start));
                Activity out = activity;
                out.id = ActivityIdString(Int(id[0]));
                out.end = absl::InfiniteFuture();
                return out;
              });
}

absl::StatusOr<Activity> PostgresStore::GetActivity(int64_t activity_id) {
  return Call(Mode::kStatement, "reading an activity",
              [&](pqxx::transaction_base& txn) -> absl::StatusOr<Activity> {
                const pqxx::result r =
                    txn.exec_params(absl::StrCat(kActivityColumns, "WHERE id = $1"), activity_id);
                if (r.empty()) {
                  return absl::NotFoundError(
                      absl::StrCat("activity '", ActivityIdString(activity_id), "' not found"));
                }
                return ReadActivity(r[0]);
              });
}

absl::StatusOr<ActivityRecord> PostgresStore::EndActivity(int64_t activity_id, absl::Time end) {
  return Call(Mode::kWrite, "ending an activity",
              [&](pqxx::transaction_base& txn) -> absl::StatusOr<ActivityRecord> {
                const pqxx::result r = txn.exec_params(
                    absl::StrCat(kActivityColumns, "WHERE id = $1 FOR UPDATE"), activity_id);
                if (r.empty()) {
                  return absl::NotFoundError(
                      absl::StrCat("activity '", ActivityIdString(activity_id), "' not found"));
                }
                ActivityRecord out;
                out.activity = ReadActivity(r[0]);
                if (absl::Status s = analytics::ValidateEndActivity(out.activity, end); !s.ok()) {
                  return s;
                }
                txn.exec_params("UPDATE activities SET end_time = $2 WHERE id = $1", activity_id,
                                absl::ToUnixMicros(end));
                out.activity.end = end;
                out.sightings = CountActivitySightingsIn(txn, out.activity);
                return out;
              });
}

absl::StatusOr<std::vector<ActivityRecord>> PostgresStore::ListActivities(
    const std::string& classroom, const analytics::TimeRange& range, const std::string& name,
    bool count_sightings) {
  return Call(
      Mode::kStatement, "listing activities",
      [&](pqxx::transaction_base& txn) -> absl::StatusOr<std::vector<ActivityRecord>> {
        // Overlap of [start, end) with [from, to); a zero-length activity
        // counts when its start is in the range. The counts come from the
        // same statement (one snapshot).
        const std::string sql = absl::StrCat(
            "SELECT a.id, a.classroom, a.robot, a.name, a.kind, a.start_time, a.end_time",
            count_sightings
                ? ", (SELECT COUNT(*) FROM sightings s WHERE s.classroom = a.classroom AND "
                  "s.activity_id = 'a_' || a.id)"
                : "",
            " FROM activities a WHERE a.classroom = $1 AND a.start_time < $3 AND "
            "(a.end_time IS NULL OR a.end_time > $2 OR (a.end_time = a.start_time AND "
            "a.start_time >= $2)) AND ($4::text = '' OR a.name = $4::text) "
            "ORDER BY a.start_time, a.id");
        std::vector<ActivityRecord> out;
        for (const pqxx::row& q : txn.exec_params(sql, pg::Str(classroom), StoreMicros(range.from),
                                                  StoreMicros(range.to), pg::Str(name))) {
          ActivityRecord a{ReadActivity(q), 0};
          if (count_sightings) a.sightings = static_cast<uint64_t>(Int(q[7]));
          out.push_back(std::move(a));
        }
        return out;
      });
}

absl::StatusOr<std::vector<PersonName>> PostgresStore::ClassroomPeople(
    const std::string& classroom) {
  return Call(Mode::kStatement, "reading the classroom's people",
              [&](pqxx::transaction_base& txn) -> absl::StatusOr<std::vector<PersonName>> {
                std::vector<PersonName> out;
                for (const pqxx::row& q :
                     txn.exec_params("SELECT id, name FROM people WHERE classroom = $1 ORDER BY id",
                                     pg::Str(classroom))) {
                  out.push_back({Int(q[0]), Text(q[1])});
                }
                return out;
              });
}

// kAggregate reads sighting_presence (about people-per-activity rows instead
// of every sighting). A row whose [first_time, last_time] lies inside
// [lo, hi) is present, one outside it is absent; only a row straddling a
// bound of the range (an activity clipped by the range) is decided by an
// index probe (sightings_by_activity) for one sighting in [lo, hi). The
// aggregate and the probes read one snapshot.
absl::StatusOr<std::vector<std::pair<std::string, int64_t>>> PostgresStore::Presence(
    const std::string& classroom, const analytics::TimeRange& range, PresenceSource source) {
  const int64_t lo = StoreMicros(range.from), hi = StoreMicros(range.to);
  using Cells = std::vector<std::pair<std::string, int64_t>>;
  if (source == PresenceSource::kSightings) {
    return Call(Mode::kStatement, "reading who was seen in each activity",
                [&](pqxx::transaction_base& txn) -> absl::StatusOr<Cells> {
                  Cells out;
                  for (const pqxx::row& q : txn.exec_params(
                           "SELECT activity_id, person_id FROM sightings WHERE classroom = $1 "
                           "AND activity_id <> '' AND person_id IS NOT NULL AND "
                           "capture_time >= $2 AND capture_time < $3 "
                           "GROUP BY activity_id, person_id ORDER BY activity_id, person_id",
                           pg::Str(classroom), lo, hi)) {
                    out.emplace_back(Text(q[0]), Int(q[1]));
                  }
                  return out;
                });
  }
  return Call(Mode::kSnapshot, "reading who was seen in each activity",
              [&](pqxx::transaction_base& txn) -> absl::StatusOr<Cells> {
                Cells out;
                const pqxx::result rows = txn.exec_params(
                    "SELECT activity_id, person_id, first_time, last_time FROM "
                    "sighting_presence WHERE classroom = $1 ORDER BY activity_id, person_id",
                    pg::Str(classroom));
                for (const pqxx::row& q : rows) {
                  const int64_t person = Int(q[1]);
                  const int64_t first = Int(q[2]), last = Int(q[3]);
                  if (last < lo || first >= hi) continue;
                  bool seen = first >= lo && last < hi;
                  if (!seen) {
                    seen = !txn.exec_prepared("presence_probe", pg::Str(classroom),
                                              pg::Str(Text(q[0])), person, lo, hi)
                                .empty();
                  }
                  if (seen) out.emplace_back(Text(q[0]), person);
                }
                return out;
              });
}

absl::StatusOr<std::vector<PresenceRow>> PostgresStore::PresenceAggregate(
    const std::string& classroom) {
  return Call(Mode::kStatement, "reading the presence aggregate",
              [&](pqxx::transaction_base& txn) -> absl::StatusOr<std::vector<PresenceRow>> {
                std::vector<PresenceRow> out;
                for (const pqxx::row& q : txn.exec_params(
                         "SELECT activity_id, person_id, sightings, first_time, last_time FROM "
                         "sighting_presence WHERE classroom = $1 ORDER BY activity_id, person_id",
                         pg::Str(classroom))) {
                  out.push_back({Text(q[0]), Int(q[1]), Int(q[2]), Int(q[3]), Int(q[4])});
                }
                return out;
              });
}

namespace {

// The rows a SightingFilter keeps and the key a presence groups by
// (records.h), over `sightings s LEFT JOIN people p ON p.id = s.person_id`;
// the SQLite backend has the same expressions. $5: include adults; $6: the
// presence bin in microseconds (0: every sighting is its own presence); $7:
// the adult age.
constexpr char kFilterWhere[] =
    "($5::bool OR CASE WHEN s.person_id IS NOT NULL THEN p.role NOT IN ('adult', 'teacher') "
    "ELSE s.age_years IS NULL OR s.age_years < $7::float8 END)";
constexpr char kPresenceKey[] =
    "s.person_id, CASE WHEN s.person_id IS NULL THEN s.track_id END, "
    "CASE WHEN $6::int8 = 0 OR (s.person_id IS NULL AND s.track_id IS NULL) THEN s.id END, "
    "s.capture_time / GREATEST($6::int8, 1)";

int64_t BinMicros(const SightingFilter& f) {
  return std::max<int64_t>(0, absl::ToInt64Microseconds(f.presence_bin));
}

}  // namespace

absl::StatusOr<std::vector<ActivityExpressionCounts>> PostgresStore::ExpressionCounts(
    const std::string& classroom, const analytics::TimeRange& range, double threshold,
    const SightingFilter& filter) {
  return Call(
      Mode::kStatement, "counting sightings per activity",
      [&](pqxx::transaction_base& txn) -> absl::StatusOr<std::vector<ActivityExpressionCounts>> {
        // REAL channels averaged per presence (AVG of REAL is DOUBLE
        // PRECISION, as SQLite's doubles) and compared with a DOUBLE
        // PRECISION threshold: the float is widened, never the threshold
        // rounded.
        std::string inner = "SELECT s.activity_id AS activity_id";
        for (analytics::Channel c : analytics::kAllChannels) {
          absl::StrAppend(&inner, ", AVG(s.", analytics::ChannelName(c), "::float8) AS ",
                          analytics::ChannelName(c));
        }
        absl::StrAppend(&inner,
                        " FROM sightings s LEFT JOIN people p ON p.id = s.person_id WHERE "
                        "s.classroom = $1 AND s.activity_id <> '' AND s.capture_time >= $2 AND "
                        "s.capture_time < $3 AND ",
                        kFilterWhere, " GROUP BY s.activity_id, ", kPresenceKey);
        std::string sql = "SELECT activity_id, COUNT(*)";
        for (analytics::Channel c : analytics::kAllChannels) {
          absl::StrAppend(&sql, ", COUNT(*) FILTER (WHERE ", analytics::ChannelName(c),
                          " > $4::float8)");
        }
        absl::StrAppend(&sql, " FROM (", inner,
                        ") AS presences GROUP BY activity_id ORDER BY activity_id");
        std::vector<ActivityExpressionCounts> out;
        for (const pqxx::row& q : txn.exec_params(
                 sql, pg::Str(classroom), StoreMicros(range.from), StoreMicros(range.to),
                 absl::StrFormat("%.17g", threshold), filter.include_adults, BinMicros(filter),
                 static_cast<double>(kAdultAgeYears))) {
          ActivityExpressionCounts c;
          c.activity_id = Text(q[0]);
          c.faces = static_cast<uint64_t>(Int(q[1]));
          for (int i = 0; i < analytics::kNumChannels; ++i) {
            c.above[i] = static_cast<uint64_t>(Int(q[2 + i]));
          }
          out.push_back(std::move(c));
        }
        return out;
      });
}

absl::StatusOr<std::vector<ChannelSample>> PostgresStore::ChannelSamples(
    const std::string& classroom, const std::string& activity_id, analytics::Channel channel,
    const analytics::TimeRange& range, const SightingFilter& filter) {
  return Call(
      Mode::kStatement, "reading the timeline",
      [&](pqxx::transaction_base& txn) -> absl::StatusOr<std::vector<ChannelSample>> {
        // The channel name is one of seven fixed column names, never
        // user text.
        const std::string sql = absl::StrCat(
            "SELECT MIN(s.capture_time) AS t, AVG(s.", analytics::ChannelName(channel),
            "::float8) FROM sightings s LEFT JOIN people p ON p.id = s.person_id WHERE "
            "s.classroom = $1 AND s.activity_id = $2 AND s.capture_time >= $3 AND "
            "s.capture_time < $4 AND ",
            kFilterWhere, " GROUP BY ", kPresenceKey, " ORDER BY t, MIN(s.id)");
        std::vector<ChannelSample> out;
        for (const pqxx::row& q :
             txn.exec_params(sql, pg::Str(classroom), pg::Str(activity_id), StoreMicros(range.from),
                             StoreMicros(range.to), filter.include_adults, BinMicros(filter),
                             static_cast<double>(kAdultAgeYears))) {
          out.push_back({absl::FromUnixMicros(Int(q[0])), static_cast<float>(q[1].as<double>())});
        }
        return out;
      });
}

analytics::Activity pg::ReadActivity(const pqxx::row& q) {
  analytics::Activity a;
  a.id = ActivityIdString(Int(q[0]));
  a.classroom = Text(q[1]);
  a.robot = Text(q[2]);
  a.name = Text(q[3]);
  a.kind = static_cast<analytics::ActivityKind>(Int(q[4]));
  a.start = absl::FromUnixMicros(Int(q[5]));
  a.end = q[6].is_null() ? absl::InfiniteFuture() : absl::FromUnixMicros(Int(q[6]));
  return a;
}

}  // namespace rubi::server
