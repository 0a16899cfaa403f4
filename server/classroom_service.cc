#include "server/classroom_service.h"

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "server/sql_util.h"
#include "server/status.h"

namespace rubi::server {
namespace {

using analytics::Activity;

constexpr char kActivityColumns[] =
    "SELECT id, classroom, robot, name, kind, start_time, end_time FROM activities ";

Activity ReadActivity(const sql::Stmt& q) {
  Activity a;
  a.id = absl::StrCat("a_", q.ColInt(0));
  a.classroom = q.ColText(1);
  a.robot = q.ColText(2);
  a.name = q.ColText(3);
  a.kind = static_cast<analytics::ActivityKind>(q.ColInt(4));
  a.start = absl::FromUnixMicros(q.ColInt(5));
  a.end = q.ColNull(6) ? absl::InfiniteFuture() : absl::FromUnixMicros(q.ColInt(6));
  return a;
}

int64_t Bound(absl::Time t) {
  if (t == absl::InfinitePast()) return -(int64_t{1} << 62);  // far past, safely inside int64
  if (t == absl::InfiniteFuture()) return int64_t{1} << 62;
  return absl::ToUnixMicros(t);
}

void ToProto(const Activity& a, uint64_t sightings, v1::Activity* out) {
  out->set_activity_id(a.id);
  out->set_classroom_id(a.classroom);
  out->set_robot_id(a.robot);
  out->set_name(a.name);
  out->set_kind(static_cast<v1::ActivityKind>(a.kind));
  FromTime(a.start, out->mutable_start_time());
  if (a.ended()) FromTime(a.end, out->mutable_end_time());
  out->set_num_sightings(sightings);
}

uint64_t CountSightings(sqlite3* db, const std::string& id) {
  sql::Stmt q(db, "SELECT COUNT(*) FROM sightings WHERE activity_id = ?1");
  q.Text(1, id);
  return q.Step() == SQLITE_ROW ? static_cast<uint64_t>(q.ColInt(0)) : 0;
}

}  // namespace

absl::Time ToTime(const google::protobuf::Timestamp& ts) {
  return absl::FromUnixSeconds(ts.seconds()) + absl::Nanoseconds(ts.nanos());
}

void FromTime(absl::Time t, google::protobuf::Timestamp* ts) {
  const int64_t s = absl::ToUnixSeconds(t);
  ts->set_seconds(s);
  ts->set_nanos(static_cast<int32_t>(absl::ToInt64Nanoseconds(t - absl::FromUnixSeconds(s))));
}

absl::StatusOr<analytics::TimeRange> ToRange(const v1::TimeRange& range) {
  analytics::TimeRange r;
  if (range.has_start_time()) r.from = ToTime(range.start_time());
  if (range.has_end_time()) r.to = ToTime(range.end_time());
  if (auto s = analytics::ValidateTimeRange(r); !s.ok()) return s;
  return r;
}

absl::StatusOr<int64_t> ParseActivityId(const std::string& id) {
  int64_t n = 0;
  if (id.size() < 3 || id.rfind("a_", 0) != 0 || !absl::SimpleAtoi(id.substr(2), &n) || n <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("activity_id '", id, "' is not an activity id (a_<n>)"));
  }
  return n;
}

absl::Status CheckClassroomKnown(sqlite3* db, const std::string& classroom) {
  if (classroom.empty()) return absl::InvalidArgumentError("classroom_id is empty");
  sql::Stmt q(db,
              "SELECT EXISTS(SELECT 1 FROM people WHERE classroom = ?1) OR "
              "EXISTS(SELECT 1 FROM activities WHERE classroom = ?1)");
  q.Text(1, classroom);
  if (q.Step() != SQLITE_ROW) return q.Error("looking up the classroom");
  if (q.ColInt(0) == 0) {
    return absl::NotFoundError(absl::StrCat("classroom '", classroom,
                                            "' is unknown: nobody is enrolled and no activity "
                                            "was recorded there"));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::vector<Activity>> LoadActivities(sqlite3* db, const std::string& classroom,
                                                     const analytics::TimeRange& range,
                                                     const std::string& name) {
  // Overlap of [start, end) with [from, to); a zero-length activity counts
  // when its start is in the range.
  sql::Stmt q(db, (std::string(kActivityColumns) +
                   "WHERE classroom = ?1 AND start_time < ?3 AND "
                   "(end_time IS NULL OR end_time > ?2 OR (end_time = start_time AND "
                   "start_time >= ?2)) AND (?4 = '' OR name = ?4) ORDER BY start_time, id")
                      .c_str());
  q.Text(1, classroom);
  q.Int(2, Bound(range.from));
  q.Int(3, Bound(range.to));
  q.Text(4, name);
  std::vector<Activity> out;
  int rc;
  while ((rc = q.Step()) == SQLITE_ROW) out.push_back(ReadActivity(q));
  if (rc != SQLITE_DONE) return q.Error("listing activities");
  return out;
}

grpc::Status ClassroomService::StartActivity(grpc::ServerContext* ctx,
                                             const v1::StartActivityRequest* req,
                                             v1::StartActivityResponse* resp) {
  if (grpc::Status a = Authorize(*auth_, *ctx, Audience::kRobot, "rubi.v1.Classroom/StartActivity");
      !a.ok()) {
    return a;
  }
  if (req->kind() < v1::ACTIVITY_KIND_SONG || req->kind() > v1::ACTIVITY_KIND_IDLE) {
    return ToGrpcStatus(absl::InvalidArgumentError(absl::StrCat(
        "kind = ", req->kind(), " is not one of song, game, give_and_take, idle (1-4)")));
  }
  if (!req->has_start_time()) {
    return ToGrpcStatus(absl::InvalidArgumentError("start_time is missing"));
  }
  Activity a;
  a.classroom = req->classroom_id();
  a.robot = req->robot_id();
  a.name = req->name();
  a.kind = static_cast<analytics::ActivityKind>(req->kind());
  a.start = ToTime(req->start_time());
  absl::Status st = store_->WithDatabase([&](sqlite3* db) -> absl::Status {
    if (a.classroom.empty() || a.robot.empty() || a.name.empty()) {
      return analytics::ValidateNewActivity(a, {});
    }
    sql::Txn txn(db);
    if (!txn.begun()) return absl::InternalError("store: cannot begin a transaction");
    if (auto s = CheckClassroomKnown(db, a.classroom); !s.ok()) return s;
    std::vector<Activity> mine;
    {
      sql::Stmt q(db,
                  (std::string(kActivityColumns) + "WHERE robot = ?1 ORDER BY start_time").c_str());
      q.Text(1, a.robot);
      int rc;
      while ((rc = q.Step()) == SQLITE_ROW) mine.push_back(ReadActivity(q));
      if (rc != SQLITE_DONE) return q.Error("reading the robot's activities");
    }
    if (auto s = analytics::ValidateNewActivity(a, mine); !s.ok()) return s;
    sql::Stmt ins(db,
                  "INSERT INTO activities (classroom, robot, name, kind, start_time) "
                  "VALUES (?1, ?2, ?3, ?4, ?5)");
    ins.Text(1, a.classroom);
    ins.Text(2, a.robot);
    ins.Text(3, a.name);
    ins.Int(4, static_cast<int64_t>(a.kind));
    ins.Int(5, absl::ToUnixMicros(a.start));
    if (ins.Step() != SQLITE_DONE) return ins.Error("inserting the activity");
    a.id = absl::StrCat("a_", sqlite3_last_insert_rowid(db));
    if (!txn.Commit()) return absl::InternalError("store: cannot commit the activity");
    return absl::OkStatus();
  });
  if (!st.ok()) return ToGrpcStatus(st);
  resp->set_activity_id(a.id);
  return grpc::Status::OK;
}

grpc::Status ClassroomService::EndActivity(grpc::ServerContext* ctx,
                                           const v1::EndActivityRequest* req,
                                           v1::EndActivityResponse* resp) {
  if (grpc::Status a = Authorize(*auth_, *ctx, Audience::kRobot, "rubi.v1.Classroom/EndActivity");
      !a.ok()) {
    return a;
  }
  auto id = ParseActivityId(req->activity_id());
  if (!id.ok()) return ToGrpcStatus(id.status());
  if (!req->has_end_time()) return ToGrpcStatus(absl::InvalidArgumentError("end_time is missing"));
  const absl::Time end = ToTime(req->end_time());
  absl::Status st = store_->WithDatabase([&](sqlite3* db) -> absl::Status {
    sql::Txn txn(db);
    if (!txn.begun()) return absl::InternalError("store: cannot begin a transaction");
    Activity a;
    {
      sql::Stmt q(db, (std::string(kActivityColumns) + "WHERE id = ?1").c_str());
      q.Int(1, *id);
      if (q.Step() != SQLITE_ROW) {
        return absl::NotFoundError(absl::StrCat("activity '", req->activity_id(), "' not found"));
      }
      a = ReadActivity(q);
    }
    if (auto s = analytics::ValidateEndActivity(a, end); !s.ok()) return s;
    sql::Stmt up(db, "UPDATE activities SET end_time = ?2 WHERE id = ?1");
    up.Int(1, *id);
    up.Int(2, absl::ToUnixMicros(end));
    if (up.Step() != SQLITE_DONE) return up.Error("ending the activity");
    if (!txn.Commit()) return absl::InternalError("store: cannot commit the activity's end");
    a.end = end;
    ToProto(a, CountSightings(db, a.id), resp->mutable_activity());
    return absl::OkStatus();
  });
  return ToGrpcStatus(st);
}

grpc::Status ClassroomService::ListActivities(grpc::ServerContext* ctx,
                                              const v1::ListActivitiesRequest* req,
                                              v1::ListActivitiesResponse* resp) {
  if (grpc::Status a =
          Authorize(*auth_, *ctx, Audience::kAnyRole, "rubi.v1.Classroom/ListActivities");
      !a.ok()) {
    return a;
  }
  auto range = ToRange(req->range());
  if (!range.ok()) return ToGrpcStatus(range.status());
  absl::Status st = store_->WithDatabase([&](sqlite3* db) -> absl::Status {
    if (auto s = CheckClassroomKnown(db, req->classroom_id()); !s.ok()) return s;
    auto acts = LoadActivities(db, req->classroom_id(), *range, req->name());
    if (!acts.ok()) return acts.status();
    for (const Activity& a : *acts) ToProto(a, CountSightings(db, a.id), resp->add_activities());
    return absl::OkStatus();
  });
  return ToGrpcStatus(st);
}

}  // namespace rubi::server
