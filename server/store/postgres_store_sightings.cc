// PostgresStore's sightings (group-committed inserts, reads, relabels) and
// unknown-face descriptors (retention, clustering reads, labelling).
#include <algorithm>
#include <set>
#include <stdexcept>
#include <unordered_map>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/time/clock.h"
#include "server/store/postgres_store.h"
#include "server/store/postgres_store_internal.h"

namespace rubi::server {
namespace {

using pg::Int;
using pg::Text;

// Batches lost to a deadlock or serialisation failure are rerun this often.
constexpr int kMaxBatchAttempts = 4;

// Any number of sightings in one statement: one array per column, unnested
// in order (WITH ORDINALITY ... ORDER BY), so the ids are drawn in row order.
// An empty activity id becomes the robot's activity open at the capture time
// (the SQLite backend's per-frame lookup); an empty feature or thumbnail is
// stored as NULL.
constexpr char kInsertSightings[] =
    "INSERT INTO sightings (person_id, classroom, robot, camera, capture_time, activity_id, "
    "box_x, box_y, box_w, box_h, identity_confidence, anger, disgust, fear, joy, sadness, "
    "surprise, neutral, pipeline, feature, thumbnail, age_years, track_id) "
    "SELECT t.person_id, t.classroom, t.robot, t.camera, t.capture_time, "
    "CASE WHEN t.activity_id <> '' THEN t.activity_id ELSE COALESCE((SELECT 'a_' || a.id "
    "FROM activities a WHERE a.robot = t.robot AND a.classroom = t.classroom AND "
    "a.start_time <= t.capture_time AND (a.end_time IS NULL OR a.end_time > t.capture_time) "
    "ORDER BY a.start_time DESC LIMIT 1), '') END, "
    "t.box_x, t.box_y, t.box_w, t.box_h, t.identity_confidence, t.anger, t.disgust, t.fear, "
    "t.joy, t.sadness, t.surprise, t.neutral, t.pipeline, NULLIF(t.feature, ''::bytea), "
    "NULLIF(t.thumbnail, ''::bytea), t.age_years, t.track_id "
    "FROM unnest($1::int8[], $2::text[], $3::text[], $4::text[], $5::int8[], $6::text[], "
    "$7::float4[], $8::float4[], $9::float4[], $10::float4[], $11::float4[], $12::float4[], "
    "$13::float4[], $14::float4[], $15::float4[], $16::float4[], $17::float4[], $18::float4[], "
    "$19::text[], $20::bytea[], $21::bytea[], $22::float4[], $23::int8[]) WITH ORDINALITY AS "
    "t(person_id, "
    "classroom, robot, camera, capture_time, activity_id, box_x, box_y, box_w, box_h, "
    "identity_confidence, anger, disgust, fear, joy, sadness, surprise, neutral, pipeline, "
    "feature, thumbnail, age_years, track_id, ord) "
    "ORDER BY t.ord RETURNING id";

constexpr char kInsertUnknownFaces[] =
    "INSERT INTO unknown_faces (sighting_id, classroom, frame_key, pipeline, capture_time, "
    "descriptor) SELECT * FROM unnest($1::int8[], $2::text[], $3::int8[], $4::text[], "
    "$5::int8[], $6::bytea[])";

// Who of `people` is still enrolled, held (FOR KEY SHARE) until the batch
// commits: a deletion (FOR UPDATE first) waits for the batch, and a person
// deleted before it is missing here, so the batch's inserts cannot break
// their foreign key.
constexpr char kLockPeople[] =
    "SELECT id FROM people WHERE id = ANY($1::int8[]) ORDER BY id FOR KEY SHARE";

// A connection-level or retryable failure must end the batch, not the frame.
bool EndsTheBatch(const pqxx::sql_error& e) {
  const std::string& state = e.sqlstate();
  return state.rfind("08", 0) == 0 || state.rfind("57P", 0) == 0 || state == "40001" ||
         state == "40P01";
}

// Inserts the rows of `frames` (indexes into `batch`), in order, with one
// statement, and their unknown faces' descriptors with a second; returns
// each frame's ids. Throws what libpqxx throws.
std::vector<std::vector<int64_t>> InsertFrames(
    pqxx::transaction_base& txn, pg::Conn& conn,
    std::span<const std::vector<SightingRecord>* const> batch, const std::vector<size_t>& frames) {
  using pg::ArrayParam;
  std::vector<ArrayParam> cols;
  cols.reserve(23);
  for (uint32_t oid : {ArrayParam::kInt8, ArrayParam::kText, ArrayParam::kText, ArrayParam::kText,
                       ArrayParam::kInt8, ArrayParam::kText}) {
    cols.emplace_back(oid);
  }
  for (int i = 0; i < 12; ++i) cols.emplace_back(ArrayParam::kFloat4);
  for (uint32_t oid : {ArrayParam::kText, ArrayParam::kBytea, ArrayParam::kBytea,
                       ArrayParam::kFloat4, ArrayParam::kInt8}) {
    cols.emplace_back(oid);
  }
  size_t rows = 0;
  bool any_unknown = false;
  for (size_t f : frames) {
    for (const SightingRecord& r : *batch[f]) {
      ++rows;
      if (r.person_id) {
        cols[0].Int8(*r.person_id);
      } else {
        cols[0].Null();
      }
      cols[1].Bytes(r.classroom);
      cols[2].Bytes(r.robot);
      cols[3].Bytes(r.camera);
      cols[4].Int8(absl::ToUnixMicros(r.capture_time));
      cols[5].Bytes(r.activity_id);
      for (int i = 0; i < 4; ++i) cols[6 + i].Float4(r.box[i]);
      cols[10].Float4(r.identity_confidence);
      for (int i = 0; i < 7; ++i) cols[11 + i].Float4(r.expressions[i]);
      cols[18].Bytes(r.pipeline);
      // An unknown face's descriptor is a biometric template of someone
      // never enrolled: not in sightings, only in unknown_faces when
      // faces.cluster_unknown keeps it, under its retention.
      if (r.person_id) {
        cols[19].Floats(r.feature);
      } else {
        cols[19].Null();
      }
      cols[20].Bytes(r.thumbnail);
      if (!r.person_id && r.age_years) {
        cols[21].Float4(*r.age_years);
      } else {
        cols[21].Null();
      }
      if (r.track_id) {
        cols[22].Int8(*r.track_id);
      } else {
        cols[22].Null();
      }
      any_unknown |= r.keep_unknown_descriptor && !r.person_id && !r.feature.empty();
    }
  }
  std::vector<pqxx::binarystring> params;
  params.reserve(cols.size());
  for (const ArrayParam& c : cols) params.push_back(c.Finish());
  const pqxx::result res = txn.exec_prepared(conn.Prepared("insert_sightings", kInsertSightings),
                                             pqxx::prepare::make_dynamic_params(params));
  std::vector<int64_t> ids;
  ids.reserve(res.size());
  for (const pqxx::row& row : res) ids.push_back(Int(row[0]));
  if (ids.size() != rows) {
    throw std::runtime_error(
        absl::StrFormat("the insert returned %d id(s) for %d sighting(s)", ids.size(), rows));
  }
  // One statement draws its ids in row order: sorted = the rows' order.
  std::sort(ids.begin(), ids.end());
  std::vector<std::vector<int64_t>> out;
  out.reserve(frames.size());
  size_t next = 0;
  for (size_t f : frames) {
    out.emplace_back(ids.begin() + next, ids.begin() + next + batch[f]->size());
    next += batch[f]->size();
  }
  if (!any_unknown) return out;
  // Descriptors of unknown faces kept for clustering; frame_key = the
  // frame's first sighting (two faces of one frame are two people).
  std::vector<ArrayParam> u;
  for (uint32_t oid : {ArrayParam::kInt8, ArrayParam::kText, ArrayParam::kInt8, ArrayParam::kText,
                       ArrayParam::kInt8, ArrayParam::kBytea}) {
    u.emplace_back(oid);
  }
  for (size_t i = 0; i < frames.size(); ++i) {
    const std::vector<SightingRecord>& frame = *batch[frames[i]];
    for (size_t j = 0; j < frame.size(); ++j) {
      const SightingRecord& r = frame[j];
      if (!r.keep_unknown_descriptor || r.person_id || r.feature.empty()) continue;
      u[0].Int8(out[i][j]);
      u[1].Bytes(r.classroom);
      u[2].Int8(out[i].front());
      u[3].Bytes(r.pipeline);
      u[4].Int8(absl::ToUnixMicros(r.capture_time));
      u[5].Floats(r.feature);
    }
  }
  params.clear();
  for (const ArrayParam& c : u) params.push_back(c.Finish());
  txn.exec_prepared(conn.Prepared("insert_unknown_faces", kInsertUnknownFaces),
                    pqxx::prepare::make_dynamic_params(params));
  return out;
}

}  // namespace

std::vector<SightingWriter::Ids> PostgresStore::WriteSightingBatch(
    std::span<const std::vector<SightingRecord>* const> batch) {
  std::vector<SightingWriter::Ids> results;
  for (int attempt = 1; attempt <= kMaxBatchAttempts; ++attempt) {
    if (attempt > 1) absl::SleepFor(absl::Milliseconds(2 * attempt));
    bool retry = false;
    results = TryWriteSightingBatch(batch, &retry);
    if (!retry) break;
  }
  return results;
}

std::vector<SightingWriter::Ids> PostgresStore::TryWriteSightingBatch(
    std::span<const std::vector<SightingRecord>* const> batch, bool* retry) {
  *retry = false;
  std::vector<SightingWriter::Ids> results(batch.size(),
                                           absl::UnknownError("store: the frame was not written"));
  size_t rows = 0;
  for (const auto* b : batch) rows += b->size();
  auto fail_all = [&](const absl::Status& s) {
    results.assign(batch.size(), s);
    return results;
  };
  if (writer_conn_ == nullptr || writer_conn_->broken()) {
    writer_conn_.reset();
    std::string error;
    writer_conn_ = pg::Conn::Connect(*info_, &error);
    if (writer_conn_ == nullptr) return fail_all(pg::Unreachable(*info_, error));
  }
  pg::Conn& conn = *writer_conn_;
  bool committing = false;
  try {
    pqxx::work txn(conn.get());
    // A frame whose person was deleted after it was classified fails alone,
    // before anything is written.
    std::vector<int64_t> people;
    for (const auto* frame : batch) {
      for (const SightingRecord& r : *frame) {
        if (r.person_id) people.push_back(*r.person_id);
      }
    }
    std::sort(people.begin(), people.end());
    people.erase(std::unique(people.begin(), people.end()), people.end());
    std::set<int64_t> enrolled;
    if (!people.empty()) {
      for (const pqxx::row& row :
           txn.exec_prepared(conn.Prepared("lock_people", kLockPeople), pg::Int8Array(people))) {
        enrolled.insert(Int(row[0]));
      }
    }
    std::vector<size_t> todo;
    for (size_t f = 0; f < batch.size(); ++f) {
      const SightingRecord* gone = nullptr;
      for (const SightingRecord& r : *batch[f]) {
        if (r.person_id && enrolled.count(*r.person_id) == 0) {
          gone = &r;
          break;
        }
      }
      if (gone != nullptr) {
        results[f] = PersonDeletedMeanwhileError(*gone->person_id);
      } else {
        todo.push_back(f);
      }
    }
    if (todo.empty()) return results;  // rolled back: nothing to keep
    // All frames in one statement; should it fail, each frame again in its
    // own savepoint, so one frame's failure does not cost the others.
    txn.exec("SAVEPOINT batch");
    bool written = false;
    try {
      std::vector<std::vector<int64_t>> ids = InsertFrames(txn, conn, batch, todo);
      for (size_t i = 0; i < todo.size(); ++i) results[todo[i]] = std::move(ids[i]);
      written = true;
    } catch (const pqxx::sql_error& e) {
      if (EndsTheBatch(e)) throw;
      txn.exec("ROLLBACK TO SAVEPOINT batch");
    }
    if (!written) {
      for (size_t i = 0; i < todo.size(); ++i) {
        const size_t f = todo[i];
        txn.exec(i == 0 ? "SAVEPOINT frame" : "RELEASE SAVEPOINT frame; SAVEPOINT frame");
        try {
          results[f] = std::move(InsertFrames(txn, conn, batch, {f}).front());
        } catch (const pqxx::sql_error& e) {
          if (EndsTheBatch(e)) throw;
          txn.exec("ROLLBACK TO SAVEPOINT frame");
          const std::string msg = absl::StrFormat("store: inserting a frame's sightings: %s",
                                                  pg::CleanMessage(e.what(), *info_));
          // Invalid data (a NUL byte or invalid UTF-8 in a text field).
          results[f] = e.sqlstate().rfind("22", 0) == 0 ? absl::InvalidArgumentError(msg)
                                                        : absl::InternalError(msg);
        }
      }
    }
    bool any_ok = false, any_descriptor = false;
    for (size_t f = 0; f < batch.size(); ++f) {
      if (!results[f].ok()) continue;
      any_ok = true;
      for (const SightingRecord& r : *batch[f]) any_descriptor |= r.keep_unknown_descriptor;
    }
    if (!any_ok) return results;  // rolled back: nothing to keep
    if (any_descriptor) {
      const absl::Time now = absl::Now();
      if (std::optional<int64_t> cutoff = UnknownPurgeDue(now)) {
        // A failed purge must not cost the frames: a later batch retries it.
        txn.exec("SAVEPOINT purge");
        try {
          txn.exec_prepared("purge_unknown_faces", *cutoff);
          UnknownPurged(now);
        } catch (const pqxx::sql_error& e) {
          if (EndsTheBatch(e)) throw;
          txn.exec("ROLLBACK TO SAVEPOINT purge");
        }
      }
    }
    committing = true;
    txn.commit();
  } catch (...) {
    bool again = false;
    const absl::Status s = pg::FromCurrentException("writing sightings", *info_, conn, &again);
    if (again) {
      *retry = true;
      return fail_all(s);
    }
    // Unreachable (or the commit's outcome unknown): every frame of the
    // batch gets UNAVAILABLE; the next batch reconnects.
    if (conn.broken() || !committing) return fail_all(s);
    const absl::Status c = absl::InternalError(absl::StrFormat(
        "store: committing %d sighting(s) of %d frame(s) failed, none was stored: %s", rows,
        batch.size(), s.message()));
    for (auto& r : results) {
      if (r.ok()) r = c;
    }
  }
  return results;
}

std::optional<int64_t> PostgresStore::UnknownPurgeDue(absl::Time now) {
  absl::MutexLock lock(&purge_mu_);
  if (unknown_retention_ <= absl::ZeroDuration()) return std::nullopt;
  if (now - last_unknown_purge_ < absl::Minutes(1)) return std::nullopt;
  return absl::ToUnixMicros(now - unknown_retention_);
}

void PostgresStore::UnknownPurged(absl::Time now) {
  absl::MutexLock lock(&purge_mu_);
  last_unknown_purge_ = now;
}

absl::StatusOr<SightingRecord> PostgresStore::GetSighting(int64_t sighting_id) {
  return Call(Mode::kStatement, "reading a sighting",
              [&](pqxx::transaction_base& txn) -> absl::StatusOr<SightingRecord> {
                const pqxx::result res = txn.exec_prepared("get_sighting", sighting_id);
                if (res.empty()) return SightingNotFoundError(sighting_id);
                SightingRecord r = pg::ReadSighting(res[0], 0);
                if (!res[0][21].is_null()) r.age_years = res[0][21].as<float>();
                if (!res[0][22].is_null()) r.track_id = Int(res[0][22]);
                return r;
              });
}

namespace {

absl::StatusOr<TrackRecord> GetTrackIn(pqxx::transaction_base& txn, int64_t track_id) {
  TrackRecord out;
  out.track_id = track_id;
  const pqxx::row n = txn.exec_params1(
      "SELECT MIN(classroom), COUNT(*), MIN(id) FROM sightings WHERE track_id = $1", track_id);
  if (Int(n[1]) == 0) return TrackNotFoundError(track_id);
  out.classroom = Text(n[0]);
  out.sightings = Int(n[1]);
  out.first_sighting = Int(n[2]);
  const pqxx::row m = txn.exec_params1(
      "SELECT person_id FROM sightings WHERE track_id = $1 GROUP BY person_id "
      "ORDER BY COUNT(*) DESC, MIN(id) LIMIT 1",
      track_id);
  if (!m[0].is_null()) out.majority = Int(m[0]);
  return out;
}

}  // namespace

absl::StatusOr<TrackRecord> PostgresStore::GetTrack(int64_t track_id) {
  return Call(Mode::kStatement, "reading a track",
              [&](pqxx::transaction_base& txn) { return GetTrackIn(txn, track_id); });
}

absl::StatusOr<int64_t> PostgresStore::RelabelTrack(int64_t track_id,
                                                    std::optional<int64_t> person_id,
                                                    const AuditEntry* audit) {
  return Call(
      Mode::kWrite, "relabelling a track",
      [&](pqxx::transaction_base& txn) -> absl::StatusOr<int64_t> {
        auto track = GetTrackIn(txn, track_id);
        if (!track.ok()) return track.status();
        if (person_id) {
          auto person = pg::GetPersonIn(txn, *person_id, true);
          if (!person.ok()) return person.status();
          if (person->classroom != track->classroom) {
            return absl::InvalidArgumentError(absl::StrFormat(
                "person %s is enrolled in classroom \"%s\" but track %s is from classroom \"%s\"",
                PersonIdString(*person_id), person->classroom, TrackIdString(track_id),
                track->classroom));
          }
        }
        // Marked unknown, a sighting keeps no descriptor (as Relabel).
        const std::optional<int64_t> to = person_id;
        const int64_t changed = static_cast<int64_t>(
            txn.exec_params("UPDATE sightings SET person_id = $2, feature = CASE WHEN $2::int8 IS "
                            "NULL THEN NULL ELSE feature END WHERE track_id = $1 AND person_id IS "
                            "DISTINCT FROM $2::int8",
                            track_id, to)
                .affected_rows());
        pg::InsertAuditIn(txn, audit);
        return changed;
      });
}

absl::StatusOr<int64_t> PostgresStore::CountSightings() {
  return Call(Mode::kStatement, "counting sightings",
              [&](pqxx::transaction_base& txn) -> absl::StatusOr<int64_t> {
                return Int(txn.exec_prepared1("count_sightings")[0]);
              });
}

absl::StatusOr<RelabelOutcome> PostgresStore::Relabel(int64_t sighting_id,
                                                      std::optional<int64_t> person_id,
                                                      const RelabelOptions& options) {
  bool cleared = false;
  auto relabelled =
      Call(Mode::kWrite, "relabelling a sighting",
           [&](pqxx::transaction_base& txn) -> absl::StatusOr<RelabelOutcome> {
             RelabelOutcome out;
             cleared = false;
             const pqxx::result s = txn.exec_prepared("lock_sighting", sighting_id);
             if (s.empty()) return SightingNotFoundError(sighting_id);
             if (!s[0][0].is_null()) out.previous = Int(s[0][0]);
             out.classroom = Text(s[0][1]);
             if (person_id) {
               auto person = pg::GetPersonIn(txn, *person_id, true);
               if (!person.ok()) return person.status();
               if (person->classroom != out.classroom) {
                 return absl::InvalidArgumentError(absl::StrFormat(
                     "person %s is enrolled in classroom \"%s\" but sighting %s is from "
                     "classroom \"%s\"",
                     PersonIdString(*person_id), person->classroom, SightingIdString(sighting_id),
                     out.classroom));
               }
               txn.exec_prepared("relabel", sighting_id, *person_id);
             } else {
               txn.exec_prepared("relabel", sighting_id, nullptr);
               // An unknown face keeps no descriptor in sightings; under
               // faces.cluster_unknown it joins the unknown faces (its own frame
               // key: the frame's other faces are not known any more).
               if (options.keep_unknown_descriptor) {
                 txn.exec_params(
                     "INSERT INTO unknown_faces (sighting_id, classroom, frame_key, pipeline, "
                     "capture_time, descriptor) SELECT id, classroom, id, pipeline, capture_time, "
                     "feature FROM sightings WHERE id = $1 AND feature IS NOT NULL "
                     "ON CONFLICT (sighting_id) DO UPDATE SET descriptor = excluded.descriptor",
                     sighting_id);
               }
               cleared = txn.exec_params(
                                "UPDATE sightings SET feature = NULL WHERE id = $1 AND "
                                "feature IS NOT NULL",
                                sighting_id)
                             .affected_rows() > 0;
             }
             pg::InsertAuditIn(txn, options.audit);
             return out;
           });
  if (!relabelled.ok()) return relabelled;
  if (cleared && !options.keep_unknown_descriptor) {
    if (absl::Status s = VacuumAfterDeletion("the sighting was relabelled", "sightings"); !s.ok()) {
      return s;
    }
  }
  return relabelled;
}

// ---- unknown faces ----

absl::StatusOr<int64_t> PostgresStore::PurgeUnknownFaces(absl::Time before) {
  const int64_t cutoff = before == absl::InfiniteFuture() ? INT64_MAX : absl::ToUnixMicros(before);
  return Call(Mode::kStatement, "purging unknown-face descriptors",
              [&](pqxx::transaction_base& txn) -> absl::StatusOr<int64_t> {
                return static_cast<int64_t>(
                    txn.exec_prepared("purge_unknown_faces", cutoff).affected_rows());
              });
}

absl::StatusOr<int64_t> PostgresStore::CountUnknownFaces() {
  return Call(Mode::kStatement, "counting unknown faces",
              [&](pqxx::transaction_base& txn) -> absl::StatusOr<int64_t> {
                return Int(txn.exec1("SELECT COUNT(*) FROM unknown_faces")[0]);
              });
}

absl::StatusOr<std::vector<UnknownFaceRecord>> PostgresStore::UnknownFaces(
    const std::string& classroom, const std::string& pipeline, int max_faces) {
  return Call(
      Mode::kStatement, "reading unknown faces",
      [&](pqxx::transaction_base& txn) -> absl::StatusOr<std::vector<UnknownFaceRecord>> {
        constexpr char kSql[] =
            "SELECT u.sighting_id, u.frame_key, u.capture_time, s.activity_id, u.descriptor "
            "FROM unknown_faces u JOIN sightings s ON s.id = u.sighting_id "
            "WHERE u.classroom = $1 AND u.pipeline = $2 AND s.person_id IS NULL "
            "ORDER BY u.sighting_id DESC LIMIT $3";
        // A negative limit is no limit (as SQLite's LIMIT -1).
        const pqxx::result res =
            max_faces < 0 ? txn.exec_params(kSql, pg::Str(classroom), pg::Str(pipeline), nullptr)
                          : txn.exec_params(kSql, pg::Str(classroom), pg::Str(pipeline), max_faces);
        std::vector<UnknownFaceRecord> out;
        out.reserve(res.size());
        for (const pqxx::row& q : res) {
          UnknownFaceRecord r;
          r.sighting_id = Int(q[0]);
          r.frame_key = Int(q[1]);
          r.capture_time = absl::FromUnixMicros(Int(q[2]));
          r.activity_id = Text(q[3]);
          r.descriptor = pg::Floats(q[4]);
          out.push_back(std::move(r));
        }
        std::reverse(out.begin(), out.end());
        return out;
      });
}

absl::StatusOr<LabelOutcome> PostgresStore::LabelUnknownSightings(
    const std::string& classroom, const std::vector<int64_t>& sighting_ids,
    const LabelTarget& target, const std::string& pipeline, int max_features, absl::Time now,
    const AuditEntry* audit) {
  return Call(
      Mode::kWrite, "labelling a cluster",
      [&](pqxx::transaction_base& txn) -> absl::StatusOr<LabelOutcome> {
        // The sightings, locked against a concurrent labelling or relabel.
        struct Seen {
          std::optional<int64_t> person;
          std::string classroom;
          bool has_descriptor = false;
          std::string pipeline;
          std::vector<float> descriptor;
        };
        std::unordered_map<int64_t, Seen> seen;
        for (const pqxx::row& q :
             txn.exec_params("SELECT s.id, s.person_id, s.classroom, u.pipeline, u.descriptor "
                             "FROM sightings s LEFT JOIN unknown_faces u ON u.sighting_id = s.id "
                             "WHERE s.id = ANY($1::int8[]) ORDER BY s.id FOR UPDATE OF s",
                             pg::Int8Array(sighting_ids))) {
          Seen s;
          if (!q[1].is_null()) s.person = Int(q[1]);
          s.classroom = Text(q[2]);
          s.has_descriptor = !q[4].is_null();
          s.pipeline = Text(q[3]);
          if (s.has_descriptor) s.descriptor = pg::Floats(q[4]);
          seen.emplace(Int(q[0]), std::move(s));
        }
        // Every check before any change, so a refusal names the first bad
        // sighting of the list.
        std::vector<std::vector<float>> descriptors;
        for (int64_t id : sighting_ids) {
          auto it = seen.find(id);
          if (it == seen.end()) {
            return absl::NotFoundError(absl::StrFormat(
                "sighting %s does not exist (deleted with its person or by retention)",
                SightingIdString(id)));
          }
          const Seen& s = it->second;
          if (s.classroom != classroom) {
            return absl::InvalidArgumentError(
                absl::StrFormat("sighting %s is from classroom \"%s\", not \"%s\"",
                                SightingIdString(id), s.classroom, classroom));
          }
          if (s.person) {
            return absl::FailedPreconditionError(absl::StrFormat(
                "sighting %s is already labelled as %s; list the clusters again (or use "
                "Relabel)",
                SightingIdString(id), PersonIdString(*s.person)));
          }
          if (s.has_descriptor && s.pipeline == pipeline) descriptors.push_back(s.descriptor);
        }
        LabelOutcome out;
        int64_t person_id = 0;
        if (target.person_id) {
          auto person = pg::GetPersonIn(txn, *target.person_id, true);
          if (!person.ok()) return person.status();
          if (person->classroom != classroom) {
            return absl::InvalidArgumentError(
                absl::StrFormat("person %s is enrolled in classroom \"%s\", not \"%s\"",
                                PersonIdString(*target.person_id), person->classroom, classroom));
          }
          person_id = *target.person_id;
        } else {
          try {
            person_id =
                Int(txn.exec_prepared1("insert_person", pg::Str(classroom), pg::Str(target.name),
                                       pg::Str(target.role), absl::ToUnixMicros(now))[0]);
          } catch (const pqxx::unique_violation&) {
            return absl::AlreadyExistsError(absl::StrFormat(
                "a person with that name is already enrolled in classroom \"%s\"; label the "
                "cluster with their person_id instead",
                classroom));
          }
          out.created = true;
        }
        // Each descriptor row counts once (a repeated id finds it gone).
        for (const auto& [id, s] : seen) out.descriptors_deleted += s.has_descriptor ? 1 : 0;
        // The unknown_faces_named trigger deletes the descriptor rows.
        txn.exec_params("UPDATE sightings SET person_id = $2 WHERE id = ANY($1::int8[])",
                        pg::Int8Array(sighting_ids), person_id);
        out.relabelled = static_cast<int64_t>(sighting_ids.size());
        // Spread over the list (ordered as the teacher's cluster, usually by
        // time) rather than the first few, for more varied poses.
        std::vector<std::vector<float>> chosen;
        const size_t n = descriptors.size();
        const size_t k = std::min(n, static_cast<size_t>(max_features));
        for (size_t i = 0; i < k; ++i) chosen.push_back(descriptors[i * n / k]);
        pg::InsertFeaturesIn(txn, person_id, pipeline, chosen, now);
        pg::BumpEnrolmentIn(txn, classroom);
        out.features_added = static_cast<int64_t>(chosen.size());
        auto person = pg::GetPersonIn(txn, person_id, false);
        if (!person.ok()) return person.status();
        out.person = *std::move(person);
        if (audit != nullptr) {
          // The person's id is known only now.
          AuditEntry entry = *audit;
          if (entry.target.empty()) entry.target = PersonIdString(person_id);
          pg::InsertAuditIn(txn, &entry);
        }
        return out;
      });
}

SightingRecord pg::ReadSighting(const pqxx::row& q, int first) {
  auto col = [&](int i) { return q[first + i]; };
  SightingRecord r;
  if (!col(0).is_null()) r.person_id = pg::Int(col(0));
  r.classroom = pg::Text(col(1));
  r.robot = pg::Text(col(2));
  r.camera = pg::Text(col(3));
  r.capture_time = absl::FromUnixMicros(pg::Int(col(4)));
  r.activity_id = pg::Text(col(5));
  for (int i = 0; i < 4; ++i) r.box[i] = pg::Float(col(6 + i));
  r.identity_confidence = pg::Float(col(10));
  for (int i = 0; i < 7; ++i) r.expressions[i] = pg::Float(col(11 + i));
  r.pipeline = pg::Text(col(18));
  r.feature = pg::Floats(col(19));
  r.thumbnail = pg::Bytes(col(20));
  return r;
}

}  // namespace rubi::server
