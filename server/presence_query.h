// Who was seen in which activity, for the RUBIGram: fills the cells of an
// analytics::PresenceTable from the store.
//
// kAggregate (what rubid uses) reads sighting_presence (migration v3: one
// row per classroom, activity and known person, kept exact by triggers) -
// about people-per-activity rows instead of every sighting. A row whose
// [first_time, last_time] lies inside [lo, hi) is present, one outside it is
// absent; only a row straddling a bound of the range (an activity clipped by
// the range) is decided by an index probe into sightings for one sighting in
// [lo, hi). kSightings is the straightforward GROUP BY over the raw
// sightings; both give the same cells (tests/server/sighting_store_test.cc).
//
// `rows` maps an activity id ("a_<n>") to its table row, `people` a person's
// key to its column; sightings of other activities or people are ignored.
// Times are unix microseconds, [lo, hi) half-open. Runs on the caller's
// connection (inside FaceStore::WithDatabase). Errors: INTERNAL with
// SQLite's message.
#ifndef RUBI_SERVER_PRESENCE_QUERY_H_
#define RUBI_SERVER_PRESENCE_QUERY_H_

#include <sqlite3.h>

#include <cstdint>
#include <string>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "models/analytics/rubigram.h"

namespace rubi::server {

enum class PresenceSource { kAggregate, kSightings };

absl::Status MarkPresence(sqlite3* db, const std::string& classroom, int64_t lo, int64_t hi,
                          const absl::flat_hash_map<std::string, size_t>& rows,
                          const absl::flat_hash_map<int64_t, size_t>& people,
                          analytics::PresenceTable* table,
                          PresenceSource source = PresenceSource::kAggregate);

}  // namespace rubi::server

#endif  // RUBI_SERVER_PRESENCE_QUERY_H_
