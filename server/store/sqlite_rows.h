// Rows of the SQLite store, read the same way by every statement that
// selects them (sqlite_store*.cc). Internal to server/store.
#ifndef RUBI_SERVER_STORE_SQLITE_ROWS_H_
#define RUBI_SERVER_STORE_SQLITE_ROWS_H_

#include "models/analytics/records.h"
#include "server/store/records.h"
#include "server/store/sqlite_statement.h"

namespace rubi::server::sqlite {

inline constexpr char kActivityColumns[] =
    "SELECT id, classroom, robot, name, kind, start_time, end_time FROM activities ";

// A row that starts with kActivityColumns' columns.
inline analytics::Activity ReadActivity(const Stmt& q) {
  analytics::Activity a;
  a.id = ActivityIdString(q.ColInt(0));
  a.classroom = q.ColText(1);
  a.robot = q.ColText(2);
  a.name = q.ColText(3);
  a.kind = static_cast<analytics::ActivityKind>(q.ColInt(4));
  a.start = absl::FromUnixMicros(q.ColInt(5));
  a.end = q.ColNull(6) ? absl::InfiniteFuture() : absl::FromUnixMicros(q.ColInt(6));
  return a;
}

// The sighting columns person_id, classroom, robot, camera, capture_time,
// activity_id, box_x..box_h, identity_confidence, the seven expressions,
// pipeline, feature, thumbnail, starting at column `first`.
inline SightingRecord ReadSighting(const Stmt& q, int first) {
  SightingRecord r;
  if (!q.ColNull(first)) r.person_id = q.ColInt(first);
  r.classroom = q.ColText(first + 1);
  r.robot = q.ColText(first + 2);
  r.camera = q.ColText(first + 3);
  r.capture_time = absl::FromUnixMicros(q.ColInt(first + 4));
  r.activity_id = q.ColText(first + 5);
  for (int i = 0; i < 4; ++i) r.box[i] = static_cast<float>(q.ColReal(first + 6 + i));
  r.identity_confidence = static_cast<float>(q.ColReal(first + 10));
  for (int i = 0; i < 7; ++i) r.expressions[i] = static_cast<float>(q.ColReal(first + 11 + i));
  r.pipeline = q.ColText(first + 18);
  r.feature = q.ColFloats(first + 19);
  r.thumbnail = q.ColBlob(first + 20);
  return r;
}

}  // namespace rubi::server::sqlite

#endif  // RUBI_SERVER_STORE_SQLITE_ROWS_H_
