#include "server/store/sqlite_store.h"

#include <sqlite3.h>

#include <filesystem>

#include "absl/strings/str_format.h"
#include "server/store/sqlite_statement.h"

namespace rubi::server {
namespace {

using sqlite::Stmt;
using sqlite::Txn;

// Append-only: migration i brings the schema to version i + 1.
constexpr const char* kMigrations[] = {
    // v1: people, their identity features, and face sightings.
    R"sql(
CREATE TABLE people (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  classroom TEXT NOT NULL,
  name TEXT NOT NULL,
  role TEXT NOT NULL,
  enrolled_at INTEGER NOT NULL,  -- unix microseconds
  UNIQUE (classroom, name));
CREATE TABLE features (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  person_id INTEGER NOT NULL REFERENCES people(id),
  pipeline TEXT NOT NULL,
  feature BLOB NOT NULL,         -- little-endian float32
  created_at INTEGER NOT NULL);
CREATE INDEX features_by_person ON features(person_id);
CREATE TABLE sightings (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  person_id INTEGER REFERENCES people(id),  -- NULL = unknown
  classroom TEXT NOT NULL,
  robot TEXT NOT NULL,
  camera TEXT NOT NULL,
  capture_time INTEGER NOT NULL,
  activity_id TEXT NOT NULL,
  box_x REAL NOT NULL, box_y REAL NOT NULL, box_w REAL NOT NULL, box_h REAL NOT NULL,
  identity_confidence REAL NOT NULL,
  anger REAL NOT NULL, disgust REAL NOT NULL, fear REAL NOT NULL, joy REAL NOT NULL,
  sadness REAL NOT NULL, surprise REAL NOT NULL, neutral REAL NOT NULL,
  pipeline TEXT NOT NULL,
  feature BLOB,
  thumbnail BLOB);
CREATE INDEX sightings_by_person ON sightings(person_id);
CREATE INDEX sightings_by_classroom_time ON sightings(classroom, capture_time);
)sql",
    // v2: classroom activities (Classroom service) and the indexes the
    // analytics queries use (docs/analytics.md). end_time NULL = open.
    R"sql(
CREATE TABLE activities (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  classroom TEXT NOT NULL,
  robot TEXT NOT NULL,
  name TEXT NOT NULL,
  kind INTEGER NOT NULL,
  start_time INTEGER NOT NULL,   -- unix microseconds
  end_time INTEGER);
CREATE INDEX activities_by_robot ON activities(robot, start_time);
CREATE INDEX activities_by_classroom ON activities(classroom, start_time);
CREATE INDEX sightings_by_activity ON sightings(classroom, activity_id, person_id, capture_time);
)sql",
    // v3: who was seen in which activity, kept exact by triggers, so the
    // RUBIGram reads ~people-per-activity rows instead of grouping every
    // sighting (docs/analytics.md). Only known people in an activity count.
    // first/last_time let a time range that clips an activity be decided
    // without the raw rows except at the boundary (Presence, sqlite_store_activities.cc).
    // Removing a row recomputes first/last from sightings_by_activity (an
    // index seek each), so deletions and relabels keep them tight.
    R"sql(
CREATE TABLE sighting_presence (
  classroom TEXT NOT NULL,
  activity_id TEXT NOT NULL,
  person_id INTEGER NOT NULL,
  sightings INTEGER NOT NULL,
  first_time INTEGER NOT NULL,
  last_time INTEGER NOT NULL,
  PRIMARY KEY (classroom, activity_id, person_id)) WITHOUT ROWID;
INSERT INTO sighting_presence
  SELECT classroom, activity_id, person_id, COUNT(*), MIN(capture_time), MAX(capture_time)
  FROM sightings WHERE person_id IS NOT NULL AND activity_id != ''
  GROUP BY classroom, activity_id, person_id;
CREATE TRIGGER sighting_presence_insert AFTER INSERT ON sightings
WHEN new.person_id IS NOT NULL AND new.activity_id != ''
BEGIN
  INSERT INTO sighting_presence VALUES
    (new.classroom, new.activity_id, new.person_id, 1, new.capture_time, new.capture_time)
  ON CONFLICT (classroom, activity_id, person_id) DO UPDATE SET
    sightings = sightings + 1, first_time = MIN(first_time, excluded.first_time),
    last_time = MAX(last_time, excluded.last_time);
END;
CREATE TRIGGER sighting_presence_delete AFTER DELETE ON sightings
WHEN old.person_id IS NOT NULL AND old.activity_id != ''
BEGIN
  UPDATE sighting_presence SET sightings = sightings - 1,
    first_time = COALESCE((SELECT MIN(capture_time) FROM sightings WHERE
      classroom = old.classroom AND activity_id = old.activity_id AND person_id = old.person_id),
      first_time),
    last_time = COALESCE((SELECT MAX(capture_time) FROM sightings WHERE
      classroom = old.classroom AND activity_id = old.activity_id AND person_id = old.person_id),
      last_time)
  WHERE classroom = old.classroom AND activity_id = old.activity_id AND person_id = old.person_id;
  DELETE FROM sighting_presence WHERE classroom = old.classroom AND
    activity_id = old.activity_id AND person_id = old.person_id AND sightings <= 0;
END;
CREATE TRIGGER sighting_presence_update
AFTER UPDATE OF person_id, classroom, activity_id, capture_time ON sightings
BEGIN
  UPDATE sighting_presence SET sightings = sightings - 1,
    first_time = COALESCE((SELECT MIN(capture_time) FROM sightings WHERE
      classroom = old.classroom AND activity_id = old.activity_id AND person_id = old.person_id),
      first_time),
    last_time = COALESCE((SELECT MAX(capture_time) FROM sightings WHERE
      classroom = old.classroom AND activity_id = old.activity_id AND person_id = old.person_id),
      last_time)
  WHERE classroom = old.classroom AND activity_id = old.activity_id AND person_id = old.person_id;
  DELETE FROM sighting_presence WHERE classroom = old.classroom AND
    activity_id = old.activity_id AND person_id = old.person_id AND sightings <= 0;
  INSERT INTO sighting_presence
    SELECT new.classroom, new.activity_id, new.person_id, 1, new.capture_time, new.capture_time
    WHERE new.person_id IS NOT NULL AND new.activity_id != ''
  ON CONFLICT (classroom, activity_id, person_id) DO UPDATE SET
    sightings = sightings + 1, first_time = MIN(first_time, excluded.first_time),
    last_time = MAX(last_time, excluded.last_time);
END;
)sql",
    // v4: descriptors of unknown faces kept for clustering (faces.cluster_unknown,
    // docs/faces.md "Naming unknown faces"); written only when that key is on, in
    // the same savepoint as their sighting. frame_key = the frame's first sighting
    // id (two faces of one frame are two people). The rows go with their sighting
    // (CASCADE: person deletion, retention) and when the sighting gets a person.
    R"sql(
CREATE TABLE unknown_faces (
  sighting_id INTEGER PRIMARY KEY REFERENCES sightings(id) ON DELETE CASCADE,
  classroom TEXT NOT NULL,
  frame_key INTEGER NOT NULL,
  pipeline TEXT NOT NULL,
  capture_time INTEGER NOT NULL,
  descriptor BLOB NOT NULL);
CREATE INDEX unknown_faces_by_classroom ON unknown_faces(classroom, pipeline, sighting_id);
CREATE INDEX unknown_faces_by_time ON unknown_faces(capture_time);
CREATE TRIGGER unknown_faces_named AFTER UPDATE OF person_id ON sightings
WHEN new.person_id IS NOT NULL
BEGIN
  DELETE FROM unknown_faces WHERE sighting_id = new.id;
END;
UPDATE sightings SET feature = NULL WHERE person_id IS NULL AND feature IS NOT NULL;
)sql",
    // v5: a version per classroom, bumped by every change to its people or
    // features (in the same transaction), so identity caches of other rubid
    // processes sharing the database learn of enrolments (store.h).
    R"sql(
CREATE TABLE enrolment_versions (
  classroom TEXT PRIMARY KEY,
  version INTEGER NOT NULL) WITHOUT ROWID;
)sql",
    // v6: the audit log (docs/data-lifecycle.md): who deleted, relabelled,
    // exported or purged what, and when; written in the transaction of the
    // change it records. And the descriptors a relabel to unknown used to
    // leave in sightings (an unknown face keeps none there).
    R"sql(
CREATE TABLE audit_log (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  time INTEGER NOT NULL,          -- unix microseconds
  actor TEXT NOT NULL,            -- credential name
  action TEXT NOT NULL,
  target TEXT NOT NULL,
  details TEXT NOT NULL);
CREATE INDEX audit_log_by_time ON audit_log(time);
UPDATE sightings SET feature = NULL WHERE person_id IS NULL AND feature IS NOT NULL;
)sql",
    // v7: face-api's age estimate of an unknown face (NULL for known faces
    // and rows written before), so analytics can leave out unknown adults.
    R"sql(
ALTER TABLE sightings ADD COLUMN age_years REAL;
)sql",
    // v8: the face's track (FaceAnalysis.track_id; NULL when untracked and
    // for rows written before), so a track's sightings are relabelled
    // together and analytics count an unknown face's track once per moment.
    R"sql(
ALTER TABLE sightings ADD COLUMN track_id INTEGER;
CREATE INDEX sightings_by_track ON sightings(track_id) WHERE track_id IS NOT NULL;
)sql",
};
constexpr int kSchemaVersion = static_cast<int>(std::size(kMigrations));

const std::map<std::string, const char*>& Statements() {
  static const auto* stmts = new std::map<std::string, const char*>{
      {"insert_person",
       "INSERT INTO people (classroom, name, role, enrolled_at) VALUES (?1, ?2, ?3, ?4)"},
      {"insert_feature",
       "INSERT INTO features (person_id, pipeline, feature, created_at) VALUES (?1, ?2, ?3, ?4)"},
      {"get_person",
       "SELECT p.id, p.classroom, p.name, p.role, p.enrolled_at, "
       "(SELECT COUNT(*) FROM features f WHERE f.person_id = p.id) FROM people p WHERE p.id = ?1"},
      {"find_person",
       "SELECT p.id, p.classroom, p.name, p.role, p.enrolled_at, "
       "(SELECT COUNT(*) FROM features f WHERE f.person_id = p.id) FROM people p "
       "WHERE p.classroom = ?1 AND p.name = ?2"},
      {"list_people",
       "SELECT p.id, p.classroom, p.name, p.role, p.enrolled_at, "
       "(SELECT COUNT(*) FROM features f WHERE f.person_id = p.id) FROM people p "
       "WHERE ?1 = '' OR p.classroom = ?1 ORDER BY p.classroom, p.id"},
      {"count_people", "SELECT COUNT(*) FROM people"},
      {"delete_features", "DELETE FROM features WHERE person_id = ?1"},
      {"delete_sightings", "DELETE FROM sightings WHERE person_id = ?1"},
      {"delete_person", "DELETE FROM people WHERE id = ?1"},
      {"classroom_features",
       "SELECT f.person_id, f.feature FROM features f JOIN people p ON p.id = f.person_id "
       "WHERE p.classroom = ?1 AND f.pipeline = ?2 ORDER BY f.person_id, f.id"},
      {"activity_at",
       "SELECT id FROM activities WHERE robot = ?1 AND classroom = ?2 AND start_time <= ?3 AND "
       "(end_time IS NULL OR end_time > ?3) ORDER BY start_time DESC LIMIT 1"},
      {"insert_sighting",
       "INSERT INTO sightings (person_id, classroom, robot, camera, capture_time, activity_id, "
       "box_x, box_y, box_w, box_h, identity_confidence, anger, disgust, fear, joy, sadness, "
       "surprise, neutral, pipeline, feature, thumbnail, age_years, track_id) VALUES (?1, ?2, ?3, "
       "?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, ?17, ?18, ?19, ?20, ?21, ?22, "
       "?23)"},
      {"get_sighting",
       "SELECT person_id, classroom, robot, camera, capture_time, activity_id, box_x, box_y, "
       "box_w, box_h, identity_confidence, anger, disgust, fear, joy, sadness, surprise, "
       "neutral, pipeline, feature, thumbnail, age_years, track_id FROM sightings WHERE id = ?1"},
      {"count_sightings", "SELECT COUNT(*) FROM sightings"},
      {"relabel", "UPDATE sightings SET person_id = ?2 WHERE id = ?1"},
      {"insert_unknown_face",
       "INSERT INTO unknown_faces (sighting_id, classroom, frame_key, pipeline, capture_time, "
       "descriptor) VALUES (?1, ?2, ?3, ?4, ?5, ?6)"},
      {"purge_unknown_faces", "DELETE FROM unknown_faces WHERE capture_time < ?1"},
      {"insert_audit",
       "INSERT INTO audit_log (time, actor, action, target, details) VALUES (?1, ?2, ?3, ?4, ?5)"},
      {"bump_enrolment",
       "INSERT INTO enrolment_versions (classroom, version) VALUES (?1, 1) "
       "ON CONFLICT (classroom) DO UPDATE SET version = version + 1"},
  };
  return *stmts;
}

PersonRecord ReadPerson(const Stmt& q) {
  PersonRecord p;
  p.id = q.ColInt(0);
  p.classroom = q.ColText(1);
  p.name = q.ColText(2);
  p.role = q.ColText(3);
  p.enrolled_at = absl::FromUnixMicros(q.ColInt(4));
  p.num_features = q.ColInt(5);
  return p;
}

}  // namespace

int SqliteStore::latest_schema_version() { return kSchemaVersion; }

absl::StatusOr<std::unique_ptr<Store>> SqliteStore::OpenFile(const std::string& path) {
  StoreOptions options;
  options.sqlite_path = path;
  return Open(options);
}

absl::StatusOr<std::unique_ptr<Store>> SqliteStore::Open(const StoreOptions& options) {
  const std::string& path = options.sqlite_path;
  if (path != ":memory:") {
    // A first run from a fresh checkout has no var/ yet.
    std::filesystem::path parent = std::filesystem::path(path).parent_path();
    std::error_code ec;
    if (!parent.empty() && !std::filesystem::exists(parent, ec)) {
      std::filesystem::create_directories(parent, ec);
      if (ec) {
        return absl::UnavailableError(absl::StrFormat(
            "cannot create the directory %s of the store (store.path / --store): %s",
            parent.string(), ec.message()));
      }
      // Only rubid's user may list, create or remove the store's files
      // (including the -wal and -journal that hold deleted pages a while).
      std::filesystem::permissions(parent, std::filesystem::perms::owner_all,
                                   std::filesystem::perm_options::replace, ec);
      if (ec) {
        return absl::UnavailableError(
            absl::StrFormat("cannot restrict the store's directory %s to its owner (chmod 700): %s",
                            parent.string(), ec.message()));
      }
    }
  }
  sqlite3* db = nullptr;
  int rc =
      sqlite3_open_v2(path.c_str(), &db,
                      SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_FULLMUTEX, nullptr);
  if (rc != SQLITE_OK) {
    std::string msg = db ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
    sqlite3_close(db);
    return absl::UnavailableError(
        absl::StrFormat("cannot open the store %s (store.path / --store): %s", path, msg));
  }
  auto store = std::unique_ptr<SqliteStore>(new SqliteStore(db, path));
  if (path != ":memory:") {
    // Children's data: readable by rubid's user alone. SQLite gives the -wal
    // and -shm files the database file's mode.
    std::error_code ec;
    std::filesystem::permissions(
        path, std::filesystem::perms::owner_read | std::filesystem::perms::owner_write,
        std::filesystem::perm_options::replace, ec);
    if (ec) {
      return absl::UnavailableError(absl::StrFormat(
          "cannot restrict the store %s to its owner (chmod 600): %s", path, ec.message()));
    }
  }
  sqlite3_busy_timeout(db, 5000);
  // secure_delete: a deleted person's rows are overwritten with zeros in the
  // file, not just unlinked from the b-tree.
  for (const char* pragma : {"PRAGMA journal_mode=WAL", "PRAGMA synchronous=FULL",
                             "PRAGMA foreign_keys=ON", "PRAGMA secure_delete=ON"}) {
    if (absl::Status s = sqlite::Exec(db, pragma); !s.ok()) {
      return absl::UnavailableError(absl::StrFormat("store %s: %s", path, s.message()));
    }
  }
  if (absl::Status s = store->Migrate(); !s.ok()) return s;
  if (absl::Status s = store->Prepare(); !s.ok()) return s;
  SqliteStore* raw = store.get();
  store->StartWriter(
      [raw](std::span<const std::vector<SightingRecord>* const> batch) {
        return raw->WriteSightingBatch(batch);
      },
      options.writer);
  return store;
}

SqliteStore::~SqliteStore() {
  StopWriter();
  absl::MutexLock lock(&mu_);
  for (auto& [name, stmt] : prepared_) sqlite3_finalize(stmt);
  prepared_.clear();
  sqlite3_close(db_);
}

absl::Status SqliteStore::Error(absl::string_view what) const {
  return absl::InternalError(absl::StrFormat("store: %s: %s", what, sqlite3_errmsg(db_)));
}

absl::Status SqliteStore::Migrate() {
  absl::MutexLock lock(&mu_);
  if (absl::Status s = sqlite::Exec(db_,
                                    "CREATE TABLE IF NOT EXISTS schema_migrations (version "
                                    "INTEGER PRIMARY KEY, applied_at INTEGER NOT NULL)");
      !s.ok()) {
    return s;
  }
  int version = 0;
  {
    Stmt q(db_, "SELECT COALESCE(MAX(version), 0) FROM schema_migrations");
    if (!q.ok() || q.Step() != SQLITE_ROW) return q.Error("reading schema_migrations");
    version = static_cast<int>(q.ColInt(0));
  }
  if (version > kSchemaVersion) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "the store has schema version %d but this rubid knows only up to %d; it was written by "
        "a newer rubid",
        version, kSchemaVersion));
  }
  for (int v = version; v < kSchemaVersion; ++v) {
    std::string sql = absl::StrFormat(
        "BEGIN IMMEDIATE; %s INSERT INTO schema_migrations (version, applied_at) VALUES (%d, "
        "%d); COMMIT;",
        kMigrations[v], v + 1, absl::ToUnixMicros(absl::Now()));
    if (absl::Status s = sqlite::Exec(db_, sql); !s.ok()) {
      sqlite::Exec(db_, "ROLLBACK").IgnoreError();
      return absl::InternalError(
          absl::StrFormat("store: migration to schema version %d failed: %s", v + 1, s.message()));
    }
  }
  schema_version_ = kSchemaVersion;
  return absl::OkStatus();
}

absl::Status SqliteStore::Prepare() {
  absl::MutexLock lock(&mu_);
  for (const auto& [name, sql] : Statements()) {
    sqlite3_stmt* stmt = nullptr;
    if (sqlite3_prepare_v3(db_, sql, -1, SQLITE_PREPARE_PERSISTENT, &stmt, nullptr) != SQLITE_OK) {
      return Error(name);
    }
    prepared_[name] = stmt;
  }
  return absl::OkStatus();
}

sqlite3_stmt* SqliteStore::Prepared(const char* name) { return prepared_.at(name); }

absl::StatusOr<PersonRecord> SqliteStore::GetPersonLocked(int64_t person_id) {
  Stmt q(db_, Prepared("get_person"));
  q.Int(1, person_id);
  int rc = q.Step();
  if (rc == SQLITE_ROW) return ReadPerson(q);
  if (rc == SQLITE_DONE) {
    return absl::NotFoundError(
        absl::StrFormat("person %s is not enrolled", PersonIdString(person_id)));
  }
  return Error("reading a person");
}

absl::Status SqliteStore::InsertFeaturesLocked(int64_t person_id, const std::string& pipeline,
                                               const std::vector<std::vector<float>>& features,
                                               absl::Time now) {
  for (const auto& f : features) {
    Stmt q(db_, Prepared("insert_feature"));
    q.Int(1, person_id);
    q.Text(2, pipeline);
    q.Floats(3, f);
    q.Int(4, absl::ToUnixMicros(now));
    if (q.Step() != SQLITE_DONE) return Error("inserting a feature");
  }
  return absl::OkStatus();
}

absl::Status SqliteStore::BumpEnrolmentLocked(const std::string& classroom) {
  Stmt q(db_, Prepared("bump_enrolment"));
  q.Text(1, classroom);
  if (q.Step() != SQLITE_DONE) return Error("bumping the classroom's enrolment version");
  return absl::OkStatus();
}

absl::StatusOr<PersonRecord> SqliteStore::AddPerson(
    const std::string& classroom, const std::string& name, const std::string& role,
    const std::string& pipeline, const std::vector<std::vector<float>>& features, absl::Time now) {
  absl::MutexLock lock(&mu_);
  Txn txn(db_);
  if (!txn.begun()) return Error("beginning a transaction");
  int64_t id = 0;
  {
    Stmt q(db_, Prepared("insert_person"));
    q.Text(1, classroom);
    q.Text(2, name);
    q.Text(3, role);
    q.Int(4, absl::ToUnixMicros(now));
    int rc = q.Step();
    if (rc == SQLITE_CONSTRAINT) {
      return absl::AlreadyExistsError(absl::StrFormat(
          "a person with that name is already enrolled in classroom \"%s\"; use AddImages to add "
          "images, or choose another name",
          classroom));
    }
    if (rc != SQLITE_DONE) return Error("inserting a person");
    id = sqlite3_last_insert_rowid(db_);
  }
  if (absl::Status s = InsertFeaturesLocked(id, pipeline, features, now); !s.ok()) return s;
  if (absl::Status s = BumpEnrolmentLocked(classroom); !s.ok()) return s;
  auto person = GetPersonLocked(id);
  if (!person.ok()) return person.status();
  if (absl::Status s = txn.Commit("an enrolment"); !s.ok()) return s;
  return person;
}

absl::StatusOr<PersonRecord> SqliteStore::AddFeatures(
    int64_t person_id, const std::string& pipeline, const std::vector<std::vector<float>>& features,
    absl::Time now) {
  absl::MutexLock lock(&mu_);
  Txn txn(db_);
  if (!txn.begun()) return Error("beginning a transaction");
  auto before = GetPersonLocked(person_id);
  if (!before.ok()) return before.status();
  if (absl::Status s = InsertFeaturesLocked(person_id, pipeline, features, now); !s.ok()) return s;
  if (absl::Status s = BumpEnrolmentLocked(before->classroom); !s.ok()) return s;
  auto person = GetPersonLocked(person_id);
  if (!person.ok()) return person.status();
  if (absl::Status s = txn.Commit("added images"); !s.ok()) return s;
  return person;
}

absl::StatusOr<PersonRecord> SqliteStore::GetPerson(int64_t person_id) {
  absl::MutexLock lock(&mu_);
  return GetPersonLocked(person_id);
}

absl::StatusOr<std::optional<PersonRecord>> SqliteStore::FindPerson(const std::string& classroom,
                                                                    const std::string& name) {
  absl::MutexLock lock(&mu_);
  Stmt q(db_, Prepared("find_person"));
  q.Text(1, classroom);
  q.Text(2, name);
  int rc = q.Step();
  if (rc == SQLITE_ROW) return std::optional<PersonRecord>(ReadPerson(q));
  if (rc == SQLITE_DONE) return std::optional<PersonRecord>();
  return Error("finding a person");
}

absl::StatusOr<std::vector<PersonRecord>> SqliteStore::ListPeople(const std::string& classroom) {
  absl::MutexLock lock(&mu_);
  Stmt q(db_, Prepared("list_people"));
  q.Text(1, classroom);
  std::vector<PersonRecord> out;
  int rc;
  while ((rc = q.Step()) == SQLITE_ROW) out.push_back(ReadPerson(q));
  if (rc != SQLITE_DONE) return Error("listing people");
  return out;
}

absl::StatusOr<int64_t> SqliteStore::CountPeople() {
  absl::MutexLock lock(&mu_);
  Stmt q(db_, Prepared("count_people"));
  if (q.Step() != SQLITE_ROW) return Error("counting people");
  return q.ColInt(0);
}

absl::StatusOr<DeleteCounts> SqliteStore::DeletePerson(int64_t person_id, const AuditEntry* audit) {
  absl::MutexLock lock(&mu_);
  Txn txn(db_);
  if (!txn.begun()) return Error("beginning a transaction");
  auto person = GetPersonLocked(person_id);
  if (!person.ok()) return person.status();
  DeleteCounts counts;
  for (const char* name : {"delete_features", "delete_sightings", "delete_person"}) {
    Stmt q(db_, Prepared(name));
    q.Int(1, person_id);
    if (q.Step() != SQLITE_DONE) return Error(name);
    const int64_t changed = sqlite3_changes(db_);
    if (std::string_view(name) == "delete_features") counts.features = changed;
    if (std::string_view(name) == "delete_sightings") counts.sightings = changed;
  }
  if (absl::Status s = BumpEnrolmentLocked(person->classroom); !s.ok()) return s;
  if (absl::Status s = InsertAuditLocked(audit); !s.ok()) return s;
  if (absl::Status s = txn.Commit("a deletion"); !s.ok()) return s;
  if (absl::Status s = TruncateWalLocked("the person was deleted"); !s.ok()) return s;
  return counts;
}

absl::Status SqliteStore::InsertAuditLocked(const AuditEntry* entry) {
  if (entry == nullptr) return absl::OkStatus();
  Stmt q(db_, Prepared("insert_audit"));
  q.Int(1, absl::ToUnixMicros(entry->time));
  q.Text(2, entry->actor);
  q.Text(3, entry->action);
  q.Text(4, entry->target);
  q.Text(5, entry->details);
  if (q.Step() != SQLITE_DONE) return Error("writing the audit entry");
  return absl::OkStatus();
}

absl::Status SqliteStore::TruncateWalLocked(absl::string_view what) {
  if (path_ == ":memory:") return absl::OkStatus();
  // The WAL still holds the pages as they were before the deletion (names,
  // features): copy the zeroed pages back and empty it. A reader holding an
  // older snapshot can make this partial; the next deletion retries.
  if (absl::Status s = sqlite::Exec(db_, "PRAGMA wal_checkpoint(TRUNCATE)"); !s.ok()) {
    return absl::InternalError(absl::StrFormat(
        "store: %s but the write-ahead log was not emptied: %s", what, s.message()));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::vector<StoredFeature>> SqliteStore::ClassroomFeatures(
    const std::string& classroom, const std::string& pipeline) {
  absl::MutexLock lock(&mu_);
  Stmt q(db_, Prepared("classroom_features"));
  q.Text(1, classroom);
  q.Text(2, pipeline);
  std::vector<StoredFeature> out;
  int rc;
  while ((rc = q.Step()) == SQLITE_ROW) out.push_back({q.ColInt(0), q.ColFloats(1)});
  if (rc != SQLITE_DONE) return Error("reading features");
  return out;
}

absl::StatusOr<std::map<std::string, int64_t>> SqliteStore::EnrolmentVersions() {
  absl::MutexLock lock(&mu_);
  Stmt q(db_, "SELECT classroom, version FROM enrolment_versions");
  if (!q.ok()) return q.Error("reading enrolment versions");
  std::map<std::string, int64_t> out;
  int rc;
  while ((rc = q.Step()) == SQLITE_ROW) out[q.ColText(0)] = q.ColInt(1);
  if (rc != SQLITE_DONE) return q.Error("reading enrolment versions");
  return out;
}

}  // namespace rubi::server
