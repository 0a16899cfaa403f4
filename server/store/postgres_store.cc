// PostgresStore: connection, pool, error mapping, migrations, people and
// features. Sightings and unknown faces: postgres_store_sightings.cc;
// classrooms, activities and analytics reads: postgres_store_activities.cc.
#include "server/store/postgres_store.h"

#include <libpq-fe.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <random>
#include <system_error>
#include <thread>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "absl/time/clock.h"
#include "server/store/postgres_store_internal.h"

namespace rubi::server {
namespace pg {
namespace {

// Where libpq looks when no host is given (Debian's socket directory).
constexpr char kDefaultSocketDir[] = "/var/run/postgresql";
// Session settings every connection starts with: exact float output
// (shortest round-trip text) and no NOTICEs ("already exists, skipping").
constexpr char kSessionOptions[] = "-c extra_float_digits=3 -c client_min_messages=warning";

// libpq's quoting: single quotes around the value, backslash before ' and \.
std::string QuoteConnValue(absl::string_view v) {
  std::string out = "'";
  for (char c : v) {
    if (c == '\'' || c == '\\') out.push_back('\\');
    out.push_back(c);
  }
  out.push_back('\'');
  return out;
}

// The statements every connection registers (libpqxx prepares each on its
// first use on that connection). The sighting inserts are prepared per row
// count by the writer (postgres_store_sightings.cc).
const std::map<std::string, std::string>& Statements() {
  static const auto* stmts = new std::map<std::string, std::string>{
      {"insert_person",
       "INSERT INTO people (classroom, name, role, enrolled_at) VALUES ($1, $2, $3, $4) "
       "RETURNING id"},
      {"insert_feature",
       "INSERT INTO features (person_id, pipeline, feature, created_at) VALUES ($1, $2, $3, $4)"},
      {"get_person",
       "SELECT p.id, p.classroom, p.name, p.role, p.enrolled_at, "
       "(SELECT COUNT(*) FROM features f WHERE f.person_id = p.id) FROM people p WHERE p.id = $1"},
      // The same, holding the person against a concurrent deletion until the
      // transaction ends (a deletion takes FOR UPDATE first).
      {"get_person_share",
       "SELECT p.id, p.classroom, p.name, p.role, p.enrolled_at, "
       "(SELECT COUNT(*) FROM features f WHERE f.person_id = p.id) FROM people p WHERE p.id = $1 "
       "FOR KEY SHARE OF p"},
      {"lock_person", "SELECT classroom FROM people WHERE id = $1 FOR UPDATE"},
      {"find_person",
       "SELECT p.id, p.classroom, p.name, p.role, p.enrolled_at, "
       "(SELECT COUNT(*) FROM features f WHERE f.person_id = p.id) FROM people p "
       "WHERE p.classroom = $1 AND p.name = $2"},
      {"list_people",
       "SELECT p.id, p.classroom, p.name, p.role, p.enrolled_at, "
       "(SELECT COUNT(*) FROM features f WHERE f.person_id = p.id) FROM people p "
       "WHERE $1::text = '' OR p.classroom = $1::text ORDER BY p.classroom, p.id"},
      {"count_people", "SELECT COUNT(*) FROM people"},
      {"delete_features", "DELETE FROM features WHERE person_id = $1"},
      {"delete_sightings", "DELETE FROM sightings WHERE person_id = $1"},
      {"delete_person", "DELETE FROM people WHERE id = $1"},
      {"classroom_features",
       "SELECT f.person_id, f.feature FROM features f JOIN people p ON p.id = f.person_id "
       "WHERE p.classroom = $1 AND f.pipeline = $2 ORDER BY f.person_id, f.id"},
      {"bump_enrolment",
       "INSERT INTO enrolment_versions AS e (classroom, version) VALUES ($1, 1) "
       "ON CONFLICT (classroom) DO UPDATE SET version = e.version + 1"},
      {"get_sighting",
       "SELECT person_id, classroom, robot, camera, capture_time, activity_id, box_x, box_y, "
       "box_w, box_h, identity_confidence, anger, disgust, fear, joy, sadness, surprise, "
       "neutral, pipeline, feature, thumbnail, age_years, track_id FROM sightings WHERE id = $1"},
      {"lock_sighting", "SELECT person_id, classroom FROM sightings WHERE id = $1 FOR UPDATE"},
      {"count_sightings", "SELECT COUNT(*) FROM sightings"},
      {"relabel", "UPDATE sightings SET person_id = $2 WHERE id = $1"},
      {"purge_unknown_faces", "DELETE FROM unknown_faces WHERE capture_time < $1"},
      {"insert_audit",
       "INSERT INTO audit_log (time, actor, action, target, details) VALUES ($1, $2, $3, $4, $5) "
       "RETURNING id"},
      {"presence_probe",
       "SELECT 1 FROM sightings WHERE classroom = $1 AND activity_id = $2 AND person_id = $3 "
       "AND capture_time >= $4 AND capture_time < $5 LIMIT 1"},
  };
  return *stmts;
}

bool IsAuthFailure(absl::string_view m) {
  for (absl::string_view needle :
       {"authentication failed", "no password supplied", "password is required", "pg_hba.conf",
        "permission denied", "not permitted to log in", "SCRAM", "must have CONNECT privilege"}) {
    if (absl::StrContains(m, needle)) return true;
  }
  return absl::StrContains(m, "role \"") && absl::StrContains(m, "does not exist");
}

}  // namespace

absl::StatusOr<ConnInfo> ParseConnInfo(const std::string& dsn, const std::string& password_file,
                                       absl::Duration connect_timeout) {
  ConnInfo info;
  std::optional<std::string> password;
  if (!password_file.empty()) {
    std::ifstream in(password_file);
    std::string line;
    if (!in || !std::getline(in, line)) {
      const int err = errno;
      return absl::UnavailableError(absl::StrFormat(
          "cannot read the PostgreSQL password file %s (store.postgres.password_file): %s",
          password_file, err != 0 ? std::strerror(err) : "it is empty"));
    }
    if (!line.empty() && line.back() == '\r') line.pop_back();
    password = line;
    if (!line.empty()) info.secrets.push_back(line);
  }
  char* error = nullptr;
  PQconninfoOption* parsed = PQconninfoParse(dsn.c_str(), &error);
  if (parsed == nullptr) {
    std::string msg = error != nullptr ? error : "out of memory";
    if (error != nullptr) PQfreemem(error);
    return absl::InvalidArgumentError(absl::StrFormat(
        "store.postgres.dsn is not a libpq connection string or postgresql:// URI: %s",
        CleanMessage(msg, info)));
  }
  std::map<std::string, std::string> given;
  for (const PQconninfoOption* o = parsed; o->keyword != nullptr; ++o) {
    if (o->val != nullptr && o->val[0] != '\0') given[o->keyword] = o->val;
  }
  PQconninfoFree(parsed);
  if (auto it = given.find("password"); it != given.end()) {
    info.secrets.push_back(it->second);  // a password inline in the DSN
    if (password) given.erase(it);
  }
  if (password) given["password"] = *password;
  given.erase("connect_timeout");
  const int64_t timeout_s = static_cast<int64_t>(std::ceil(absl::ToDoubleSeconds(connect_timeout)));
  if (timeout_s > 0) given["connect_timeout"] = absl::StrCat(std::max<int64_t>(timeout_s, 2));
  given["options"] = given.count("options") != 0
                         ? absl::StrCat(kSessionOptions, " ", given["options"])
                         : kSessionOptions;
  if (given.count("application_name") == 0 && given.count("fallback_application_name") == 0) {
    given["fallback_application_name"] = "rubid";
  }
  for (const auto& [key, value] : given) {
    absl::StrAppend(&info.conninfo, info.conninfo.empty() ? "" : " ", key, "=",
                    QuoteConnValue(value));
  }

  // What the messages and Describe() name: the DSN's values, else libpq's
  // defaults (PGHOST, PGPORT, PGUSER, PGDATABASE, the OS user).
  std::map<std::string, std::string> defaults;
  if (PQconninfoOption* d = PQconndefaults(); d != nullptr) {
    for (const PQconninfoOption* o = d; o->keyword != nullptr; ++o) {
      if (o->val != nullptr && o->val[0] != '\0') defaults[o->keyword] = o->val;
    }
    PQconninfoFree(d);
  }
  auto value = [&](const char* key) -> std::string {
    if (auto it = given.find(key); it != given.end()) return it->second;
    if (auto it = defaults.find(key); it != defaults.end()) return it->second;
    return "";
  };
  info.host = value("host");
  if (info.host.empty()) info.host = value("hostaddr");
  if (info.host.empty()) info.host = kDefaultSocketDir;
  info.port = value("port");
  if (info.port.empty()) info.port = "5432";
  info.user = value("user");
  info.dbname = value("dbname");
  if (info.dbname.empty()) info.dbname = info.user;
  return info;
}

std::string CleanMessage(absl::string_view message, const ConnInfo& info) {
  std::string m(message);
  for (const std::string& secret : info.secrets) {
    if (!secret.empty()) absl::StrReplaceAll({{secret, "********"}}, &m);
  }
  // The first line that says something: DETAIL may quote a row (a name).
  std::string line;
  for (absl::string_view l : absl::StrSplit(m, '\n')) {
    l = absl::StripAsciiWhitespace(l);
    if (!l.empty()) {
      line = std::string(l);
      break;
    }
  }
  absl::string_view v = line;
  if (absl::StartsWith(v, "connection to server ")) {
    if (size_t at = v.find(" failed: "); at != absl::string_view::npos) {
      v.remove_prefix(at + std::strlen(" failed: "));
    }
  }
  for (absl::string_view prefix : {"ERROR:", "FATAL:", "PANIC:"}) {
    if (absl::ConsumePrefix(&v, prefix)) break;
  }
  v = absl::StripAsciiWhitespace(v);
  return v.empty() ? "no message from PostgreSQL" : std::string(v);
}

std::unique_ptr<Conn> Conn::Connect(const ConnInfo& info, std::string* error) {
  try {
    std::unique_ptr<Conn> c(new Conn(info.conninfo));
    {
      // Durability: a session never runs with synchronous_commit = off
      // (local and the remote levels are left as configured).
      pqxx::nontransaction t(c->conn_);
      t.exec(
          "SELECT set_config('synchronous_commit', 'on', false) "
          "WHERE current_setting('synchronous_commit') = 'off'");
    }
    for (const auto& [name, sql] : Statements()) c->Prepared(name, sql);
    return c;
  } catch (const std::exception& e) {
    *error = CleanMessage(e.what(), info);
  } catch (...) {
    *error = "unknown error";
  }
  return nullptr;
}

std::string Conn::Prepared(std::string name, const std::string& sql) {
  if (prepared_.count(name) == 0) {
    conn_.prepare(name, sql);
    prepared_.insert(name);
  }
  return name;
}

Pool::Pool(const ConnInfo* info, int size) : info_(info) {
  absl::MutexLock lock(&mu_);
  idle_.reserve(static_cast<size_t>(std::max(size, 1)));
}

void Pool::Add(std::unique_ptr<Conn> conn) {
  absl::MutexLock lock(&mu_);
  idle_.push_back(std::move(conn));
  free_.Signal();
}

void Pool::Return(std::unique_ptr<Conn> conn) {
  if (conn != nullptr && conn->broken()) conn.reset();  // reconnected by the next Acquire
  absl::MutexLock lock(&mu_);
  idle_.push_back(std::move(conn));
  free_.Signal();
}

absl::StatusOr<Pool::Lease> Pool::Acquire() {
  std::unique_ptr<Conn> conn;
  {
    absl::MutexLock lock(&mu_);
    while (idle_.empty()) free_.Wait(&mu_);
    conn = std::move(idle_.back());
    idle_.pop_back();
  }
  if (conn == nullptr) {
    std::string error;
    conn = Conn::Connect(*info_, &error);
    if (conn == nullptr) {
      Return(nullptr);
      return Unreachable(*info_, error);
    }
  }
  return Lease(this, std::move(conn));
}

absl::Status Unreachable(const ConnInfo& info, absl::string_view cause) {
  return absl::UnavailableError(
      absl::StrFormat("PostgreSQL at %s is unreachable: %s; retry", info.where(), cause));
}

absl::Status FromCurrentException(absl::string_view what, const ConnInfo& info, Conn& conn,
                                  bool* retry) {
  *retry = false;
  try {
    throw;
  } catch (const pqxx::broken_connection& e) {
    conn.MarkBroken();
    std::string cause = CleanMessage(e.what(), info);
    // libpqxx's words for a connection libpq already found closed.
    if (absl::StrContains(cause, "not connected")) {
      cause = "the connection was closed (PostgreSQL restarted, or the network failed)";
    }
    return Unreachable(info, cause);
  } catch (const pqxx::in_doubt_error& e) {
    conn.MarkBroken();
    return absl::UnavailableError(absl::StrFormat(
        "PostgreSQL at %s: the connection was lost during the commit (%s), which may or may not "
        "have been applied: %s",
        info.where(), what, CleanMessage(e.what(), info)));
  } catch (const pqxx::transaction_rollback& e) {
    *retry = true;
    return absl::UnavailableError(absl::StrFormat(
        "store: %s: %s (a conflict with a concurrent transaction, rolled back); retry", what,
        CleanMessage(e.what(), info)));
  } catch (const pqxx::sql_error& e) {
    const std::string& state = e.sqlstate();
    const std::string msg = CleanMessage(e.what(), info);
    if (absl::StartsWith(state, "08") || state == "57P01" || state == "57P02" || state == "57P03" ||
        !conn.get().is_open()) {
      conn.MarkBroken();
      return Unreachable(info, msg);
    }
    if (state == "40001" || state == "40P01") {
      *retry = true;
      return absl::UnavailableError(absl::StrFormat(
          "store: %s: %s (a conflict with a concurrent transaction, rolled back); retry", what,
          msg));
    }
    const std::string text = absl::StrFormat("store: %s: %s", what, msg);
    if (state == "23505") return absl::AlreadyExistsError(text);
    if (state == "23503") return absl::FailedPreconditionError(text);
    if (absl::StartsWith(state, "22")) return absl::InvalidArgumentError(text);
    return absl::InternalError(text);
  } catch (const std::exception& e) {
    if (!conn.get().is_open()) {
      conn.MarkBroken();
      return Unreachable(info, CleanMessage(e.what(), info));
    }
    return absl::InternalError(
        absl::StrFormat("store: %s: %s", what, CleanMessage(e.what(), info)));
  } catch (...) {
    return absl::InternalError(absl::StrFormat("store: %s: unknown exception", what));
  }
}

float Float(const pqxx::field& f) {
  if (f.is_null()) return 0.0f;
  const char* begin = f.c_str();
  float v = 0.0f;
  std::from_chars(begin, begin + f.size(), v);
  return v;
}

std::string Bytes(const pqxx::field& f) {
  if (f.is_null()) return "";
  return pqxx::binarystring(f).str();
}

std::vector<float> Floats(const pqxx::field& f) {
  if (f.is_null()) return {};
  const pqxx::binarystring b(f);
  std::vector<float> v(b.size() / sizeof(float));
  if (!v.empty()) std::memcpy(v.data(), b.data(), v.size() * sizeof(float));
  return v;
}

std::string Int8Array(const std::vector<int64_t>& values) {
  std::string out = "{";
  for (size_t i = 0; i < values.size(); ++i) absl::StrAppend(&out, i ? "," : "", values[i]);
  out.push_back('}');
  return out;
}

}  // namespace pg

namespace {

using pg::Int;
using pg::Text;

// Deadlocks and serialisation failures rerun the transaction this often.
constexpr int kMaxAttempts = 4;

// Transaction advisory lock serialising migrations across replicas.
constexpr char kMigrationLock[] =
    "SELECT pg_advisory_xact_lock(hashtextextended('rubi.store.migrations', 0))";

// Append-only: migration i brings the schema to version i + 1. The same
// logical schema as the SQLite backend's v1..v6 (sqlite_store.cc), in
// PostgreSQL's types: BIGSERIAL ids (never reused), BIGINT unix
// microseconds, REAL floats, BYTEA blobs of little-endian float32, and the
// "C" collation on text so ordering and uniqueness are bytewise as in SQLite.
constexpr const char* kMigrations[] = {
    // v1: people, their identity features, and face sightings.
    R"sql(
CREATE TABLE people (
  id BIGSERIAL PRIMARY KEY,
  classroom TEXT COLLATE "C" NOT NULL,
  name TEXT COLLATE "C" NOT NULL,
  role TEXT COLLATE "C" NOT NULL,
  enrolled_at BIGINT NOT NULL,
  UNIQUE (classroom, name));
CREATE TABLE features (
  id BIGSERIAL PRIMARY KEY,
  person_id BIGINT NOT NULL REFERENCES people(id),
  pipeline TEXT COLLATE "C" NOT NULL,
  feature BYTEA NOT NULL,
  created_at BIGINT NOT NULL);
CREATE INDEX features_by_person ON features(person_id);
CREATE TABLE sightings (
  id BIGSERIAL PRIMARY KEY,
  person_id BIGINT REFERENCES people(id),
  classroom TEXT COLLATE "C" NOT NULL,
  robot TEXT COLLATE "C" NOT NULL,
  camera TEXT COLLATE "C" NOT NULL,
  capture_time BIGINT NOT NULL,
  activity_id TEXT COLLATE "C" NOT NULL,
  box_x REAL NOT NULL, box_y REAL NOT NULL, box_w REAL NOT NULL, box_h REAL NOT NULL,
  identity_confidence REAL NOT NULL,
  anger REAL NOT NULL, disgust REAL NOT NULL, fear REAL NOT NULL, joy REAL NOT NULL,
  sadness REAL NOT NULL, surprise REAL NOT NULL, neutral REAL NOT NULL,
  pipeline TEXT COLLATE "C" NOT NULL,
  feature BYTEA,
  thumbnail BYTEA);
CREATE INDEX sightings_by_person ON sightings(person_id);
CREATE INDEX sightings_by_classroom_time ON sightings(classroom, capture_time);
)sql",
    // v2: classroom activities (end_time NULL = open) and the index the
    // analytics queries and the presence probe use.
    R"sql(
CREATE TABLE activities (
  id BIGSERIAL PRIMARY KEY,
  classroom TEXT COLLATE "C" NOT NULL,
  robot TEXT COLLATE "C" NOT NULL,
  name TEXT COLLATE "C" NOT NULL,
  kind INTEGER NOT NULL,
  start_time BIGINT NOT NULL,
  end_time BIGINT);
CREATE INDEX activities_by_robot ON activities(robot, start_time);
CREATE INDEX activities_by_classroom ON activities(classroom, start_time);
CREATE INDEX sightings_by_activity ON sightings(classroom, activity_id, person_id, capture_time);
)sql",
    // v3: who was seen in which activity (known people in an activity only),
    // kept exact by triggers on sightings. Inserts and deletions are handled
    // per statement (transition tables: one upsert per key and statement,
    // keys in order so concurrent writers lock them in the same order); an
    // update of the key columns or the time per row. Removing sightings locks
    // the aggregate row first, so the MIN/MAX recomputed from
    // sightings_by_activity (a new snapshot) sees every committed sighting.
    R"sql(
CREATE TABLE sighting_presence (
  classroom TEXT COLLATE "C" NOT NULL,
  activity_id TEXT COLLATE "C" NOT NULL,
  person_id BIGINT NOT NULL,
  sightings BIGINT NOT NULL,
  first_time BIGINT NOT NULL,
  last_time BIGINT NOT NULL,
  PRIMARY KEY (classroom, activity_id, person_id));
INSERT INTO sighting_presence
  SELECT classroom, activity_id, person_id, COUNT(*), MIN(capture_time), MAX(capture_time)
  FROM sightings WHERE person_id IS NOT NULL AND activity_id <> ''
  GROUP BY classroom, activity_id, person_id;

CREATE FUNCTION sighting_presence_inserted() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
  INSERT INTO sighting_presence AS p
      (classroom, activity_id, person_id, sightings, first_time, last_time)
    SELECT n.classroom, n.activity_id, n.person_id, COUNT(*), MIN(n.capture_time),
           MAX(n.capture_time)
    FROM inserted n WHERE n.person_id IS NOT NULL AND n.activity_id <> ''
    GROUP BY n.classroom, n.activity_id, n.person_id
    ORDER BY n.classroom, n.activity_id, n.person_id
  ON CONFLICT (classroom, activity_id, person_id) DO UPDATE SET
    sightings = p.sightings + excluded.sightings,
    first_time = LEAST(p.first_time, excluded.first_time),
    last_time = GREATEST(p.last_time, excluded.last_time);
  RETURN NULL;
END $$;
CREATE TRIGGER sighting_presence_insert AFTER INSERT ON sightings
  REFERENCING NEW TABLE AS inserted
  FOR EACH STATEMENT EXECUTE FUNCTION sighting_presence_inserted();

CREATE FUNCTION sighting_presence_deleted() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
  PERFORM 1 FROM sighting_presence p
    WHERE (p.classroom, p.activity_id, p.person_id) IN
      (SELECT r.classroom, r.activity_id, r.person_id FROM removed r
       WHERE r.person_id IS NOT NULL AND r.activity_id <> '')
    ORDER BY p.classroom, p.activity_id, p.person_id
    FOR UPDATE;
  UPDATE sighting_presence p SET
    sightings = p.sightings - d.n,
    first_time = COALESCE((SELECT MIN(s.capture_time) FROM sightings s
      WHERE s.classroom = p.classroom AND s.activity_id = p.activity_id
        AND s.person_id = p.person_id), p.first_time),
    last_time = COALESCE((SELECT MAX(s.capture_time) FROM sightings s
      WHERE s.classroom = p.classroom AND s.activity_id = p.activity_id
        AND s.person_id = p.person_id), p.last_time)
  FROM (SELECT r.classroom, r.activity_id, r.person_id, COUNT(*) AS n FROM removed r
        WHERE r.person_id IS NOT NULL AND r.activity_id <> ''
        GROUP BY r.classroom, r.activity_id, r.person_id) d
  WHERE p.classroom = d.classroom AND p.activity_id = d.activity_id
    AND p.person_id = d.person_id;
  DELETE FROM sighting_presence p WHERE p.sightings <= 0 AND
    (p.classroom, p.activity_id, p.person_id) IN
      (SELECT r.classroom, r.activity_id, r.person_id FROM removed r);
  RETURN NULL;
END $$;
CREATE TRIGGER sighting_presence_delete AFTER DELETE ON sightings
  REFERENCING OLD TABLE AS removed
  FOR EACH STATEMENT EXECUTE FUNCTION sighting_presence_deleted();

CREATE FUNCTION sighting_presence_updated() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
  IF OLD.person_id IS NOT NULL AND OLD.activity_id <> '' THEN
    PERFORM 1 FROM sighting_presence p
      WHERE p.classroom = OLD.classroom AND p.activity_id = OLD.activity_id
        AND p.person_id = OLD.person_id
      FOR UPDATE;
    UPDATE sighting_presence p SET
      sightings = p.sightings - 1,
      first_time = COALESCE((SELECT MIN(s.capture_time) FROM sightings s
        WHERE s.classroom = OLD.classroom AND s.activity_id = OLD.activity_id
          AND s.person_id = OLD.person_id), p.first_time),
      last_time = COALESCE((SELECT MAX(s.capture_time) FROM sightings s
        WHERE s.classroom = OLD.classroom AND s.activity_id = OLD.activity_id
          AND s.person_id = OLD.person_id), p.last_time)
    WHERE p.classroom = OLD.classroom AND p.activity_id = OLD.activity_id
      AND p.person_id = OLD.person_id;
    DELETE FROM sighting_presence p
      WHERE p.classroom = OLD.classroom AND p.activity_id = OLD.activity_id
        AND p.person_id = OLD.person_id AND p.sightings <= 0;
  END IF;
  IF NEW.person_id IS NOT NULL AND NEW.activity_id <> '' THEN
    INSERT INTO sighting_presence AS p VALUES
      (NEW.classroom, NEW.activity_id, NEW.person_id, 1, NEW.capture_time, NEW.capture_time)
    ON CONFLICT (classroom, activity_id, person_id) DO UPDATE SET
      sightings = p.sightings + 1,
      first_time = LEAST(p.first_time, excluded.first_time),
      last_time = GREATEST(p.last_time, excluded.last_time);
  END IF;
  RETURN NULL;
END $$;
CREATE TRIGGER sighting_presence_update
  AFTER UPDATE OF person_id, classroom, activity_id, capture_time ON sightings
  FOR EACH ROW WHEN (OLD.person_id IS DISTINCT FROM NEW.person_id
    OR OLD.classroom IS DISTINCT FROM NEW.classroom
    OR OLD.activity_id IS DISTINCT FROM NEW.activity_id
    OR OLD.capture_time IS DISTINCT FROM NEW.capture_time)
  EXECUTE FUNCTION sighting_presence_updated();
)sql",
    // v4: descriptors of unknown faces kept for clustering
    // (faces.cluster_unknown), written in their sighting's savepoint;
    // frame_key = the frame's first sighting id. They go with their sighting
    // (CASCADE) and when the sighting gets a person (trigger).
    R"sql(
CREATE TABLE unknown_faces (
  sighting_id BIGINT PRIMARY KEY REFERENCES sightings(id) ON DELETE CASCADE,
  classroom TEXT COLLATE "C" NOT NULL,
  frame_key BIGINT NOT NULL,
  pipeline TEXT COLLATE "C" NOT NULL,
  capture_time BIGINT NOT NULL,
  descriptor BYTEA NOT NULL);
CREATE INDEX unknown_faces_by_classroom ON unknown_faces(classroom, pipeline, sighting_id);
CREATE INDEX unknown_faces_by_time ON unknown_faces(capture_time);
CREATE FUNCTION unknown_faces_named() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
  DELETE FROM unknown_faces WHERE sighting_id = NEW.id;
  RETURN NULL;
END $$;
CREATE TRIGGER unknown_faces_named AFTER UPDATE OF person_id ON sightings
  FOR EACH ROW WHEN (NEW.person_id IS NOT NULL) EXECUTE FUNCTION unknown_faces_named();
UPDATE sightings SET feature = NULL WHERE person_id IS NULL AND feature IS NOT NULL;
)sql",
    // v5: a version per classroom, bumped by every change to its people or
    // features in the same transaction (identity caches of other replicas
    // poll it); and the index behind an activity's sighting count.
    R"sql(
CREATE TABLE enrolment_versions (
  classroom TEXT COLLATE "C" PRIMARY KEY,
  version BIGINT NOT NULL);
INSERT INTO enrolment_versions SELECT DISTINCT classroom, 1 FROM people;
CREATE INDEX sightings_by_activity_id ON sightings(activity_id);
)sql",
    // v6: the audit log (docs/data-lifecycle.md), written in the transaction
    // of the change it records; and descriptors that relabels to unknown
    // left in sightings.
    R"sql(
CREATE TABLE audit_log (
  id BIGSERIAL PRIMARY KEY,
  time BIGINT NOT NULL,
  actor TEXT COLLATE "C" NOT NULL,
  action TEXT COLLATE "C" NOT NULL,
  target TEXT COLLATE "C" NOT NULL,
  details TEXT COLLATE "C" NOT NULL);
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
ALTER TABLE sightings ADD COLUMN track_id BIGINT;
CREATE INDEX sightings_by_track ON sightings(track_id) WHERE track_id IS NOT NULL;
)sql",
};
constexpr int kSchemaVersion = static_cast<int>(std::size(kMigrations));

PersonRecord ReadPerson(const pqxx::row& r) {
  PersonRecord p;
  p.id = Int(r[0]);
  p.classroom = Text(r[1]);
  p.name = Text(r[2]);
  p.role = Text(r[3]);
  p.enrolled_at = absl::FromUnixMicros(Int(r[4]));
  p.num_features = Int(r[5]);
  return p;
}

// A short random pause before rerunning a transaction that lost a deadlock,
// so the two sides do not collide again in lockstep.
void Backoff(int attempt) {
  thread_local std::minstd_rand rng(
      static_cast<unsigned>(std::hash<std::thread::id>()(std::this_thread::get_id())));
  std::uniform_int_distribution<int> ms(1, 5 * attempt);
  absl::SleepFor(absl::Milliseconds(ms(rng)));
}

absl::Status OpenError(const pg::ConnInfo& info, const std::string& cause) {
  if (pg::IsAuthFailure(cause)) {
    return absl::PermissionDeniedError(
        absl::StrFormat("PostgreSQL at %s refused user \"%s\" (store.postgres.dsn / "
                        "store.postgres.password_file): %s",
                        info.where(), info.user, cause));
  }
  return absl::UnavailableError(absl::StrFormat(
      "cannot connect to PostgreSQL at %s (store.postgres.dsn): %s", info.where(), cause));
}

}  // namespace

namespace pg {

absl::Status PersonNotEnrolled(int64_t person_id) {
  return absl::NotFoundError(
      absl::StrFormat("person %s is not enrolled", PersonIdString(person_id)));
}

absl::StatusOr<PersonRecord> GetPersonIn(pqxx::transaction_base& txn, int64_t person_id,
                                         bool share_lock) {
  const pqxx::result r =
      txn.exec_prepared(share_lock ? "get_person_share" : "get_person", person_id);
  if (r.empty()) return PersonNotEnrolled(person_id);
  return ReadPerson(r[0]);
}

void InsertFeaturesIn(pqxx::transaction_base& txn, int64_t person_id, const std::string& pipeline,
                      const std::vector<std::vector<float>>& features, absl::Time now) {
  for (const auto& f : features) {
    txn.exec_prepared("insert_feature", person_id, pg::Str(pipeline), pg::FloatsParam(f),
                      absl::ToUnixMicros(now));
  }
}

void BumpEnrolmentIn(pqxx::transaction_base& txn, const std::string& classroom) {
  txn.exec_prepared("bump_enrolment", pg::Str(classroom));
}

int64_t InsertAuditIn(pqxx::transaction_base& txn, const AuditEntry* entry) {
  if (entry == nullptr) return 0;
  return Int(txn.exec_prepared1("insert_audit", absl::ToUnixMicros(entry->time),
                                pg::Str(entry->actor), pg::Str(entry->action),
                                pg::Str(entry->target), pg::Str(entry->details))[0]);
}

}  // namespace pg

int PostgresStore::latest_schema_version() { return kSchemaVersion; }

PostgresStore::PostgresStore(std::unique_ptr<pg::ConnInfo> info) : info_(std::move(info)) {}

PostgresStore::~PostgresStore() {
  StopWriter();  // commits what is queued while the connections are open
  writer_conn_.reset();
  pool_.reset();
}

std::string PostgresStore::Describe() const {
  return absl::StrCat("postgres ", info_->where(), "/", info_->dbname);
}

absl::StatusOr<std::unique_ptr<Store>> PostgresStore::Open(const StoreOptions& options) {
  auto parsed = pg::ParseConnInfo(options.postgres_dsn, options.postgres_password_file,
                                  options.postgres_connect_timeout);
  if (!parsed.ok()) return parsed.status();
  auto info = std::make_unique<pg::ConnInfo>(*std::move(parsed));
  std::string error;
  std::unique_ptr<pg::Conn> first = pg::Conn::Connect(*info, &error);
  if (first == nullptr) return OpenError(*info, error);
  std::unique_ptr<PostgresStore> store(new PostgresStore(std::move(info)));
  if (absl::Status s = store->Migrate(*first); !s.ok()) return s;
  const int size = std::max(options.postgres_pool_size, 1);
  store->pool_ = std::make_unique<pg::Pool>(store->info_.get(), size);
  store->pool_->Add(std::move(first));
  for (int i = 1; i <= size; ++i) {
    std::unique_ptr<pg::Conn> conn = pg::Conn::Connect(*store->info_, &error);
    if (conn == nullptr) return OpenError(*store->info_, error);
    if (i < size) {
      store->pool_->Add(std::move(conn));
    } else {
      store->writer_conn_ = std::move(conn);
    }
  }
  PostgresStore* raw = store.get();
  store->StartWriter(
      [raw](std::span<const std::vector<SightingRecord>* const> batch) {
        return raw->WriteSightingBatch(batch);
      },
      options.writer);
  return store;
}

absl::Status PostgresStore::Migrate(pg::Conn& conn) {
  for (int conflicts = 0;;) {
    int applied = 0;  // the version this attempt applies, once known
    try {
      pqxx::work txn(conn.get());
      // Under the lock: create the table, read the version, apply the next
      // migration. A replica that waited finds it applied and moves on.
      txn.exec(kMigrationLock);
      txn.exec(
          "CREATE TABLE IF NOT EXISTS schema_migrations (version INTEGER PRIMARY KEY, "
          "applied_at BIGINT NOT NULL)");
      const int version =
          txn.exec1("SELECT COALESCE(MAX(version), 0) FROM schema_migrations")[0].as<int>();
      if (version > kSchemaVersion) {
        return absl::FailedPreconditionError(absl::StrFormat(
            "the store has schema version %d but this rubid knows only up to %d; it was "
            "written by a newer rubid",
            version, kSchemaVersion));
      }
      if (version == kSchemaVersion) {
        txn.commit();
        break;
      }
      applied = version + 1;
      txn.exec(kMigrations[version]);
      txn.exec_params("INSERT INTO schema_migrations (version, applied_at) VALUES ($1, $2)",
                      applied, absl::ToUnixMicros(absl::Now()));
      txn.commit();
    } catch (...) {
      bool retry = false;
      const absl::Status s = pg::FromCurrentException(
          applied > 0 ? absl::StrFormat("migration to schema version %d failed", applied)
                      : std::string("reading schema_migrations"),
          *info_, conn, &retry);
      if (retry && ++conflicts < kMaxAttempts) continue;  // lost a deadlock: again
      if (conn.broken()) {
        return absl::UnavailableError(
            absl::StrFormat("cannot connect to PostgreSQL at %s (store.postgres.dsn): %s",
                            info_->where(), s.message()));
      }
      if (absl::IsUnavailable(s)) return s;  // still conflicting after the reruns
      return absl::InternalError(s.message());
    }
  }
  schema_version_ = kSchemaVersion;
  return absl::OkStatus();
}

absl::Status PostgresStore::Run(Mode mode, absl::string_view what,
                                absl::FunctionRef<absl::Status(pqxx::transaction_base&)> body) {
  absl::Status failure;
  for (int attempt = 1; attempt <= kMaxAttempts; ++attempt) {
    if (attempt > 1) Backoff(attempt);
    auto lease = pool_->Acquire();
    if (!lease.ok()) return lease.status();
    bool retry = false;
    try {
      pqxx::connection& conn = lease->conn().get();
      switch (mode) {
        case Mode::kStatement: {
          pqxx::nontransaction txn(conn);
          return body(txn);
        }
        case Mode::kWrite: {
          pqxx::work txn(conn);
          absl::Status s = body(txn);
          if (s.ok()) txn.commit();
          return s;
        }
        case Mode::kSnapshot: {
          pqxx::transaction<pqxx::repeatable_read> txn(conn);
          absl::Status s = body(txn);
          if (s.ok()) txn.commit();
          return s;
        }
      }
      return absl::InternalError("store: unknown transaction mode");
    } catch (...) {
      failure = pg::FromCurrentException(what, *info_, lease->conn(), &retry);
    }
    if (!retry) return failure;
  }
  return failure;
}

// ---- people and features ----

absl::StatusOr<PersonRecord> PostgresStore::AddPerson(
    const std::string& classroom, const std::string& name, const std::string& role,
    const std::string& pipeline, const std::vector<std::vector<float>>& features, absl::Time now) {
  return Call(Mode::kWrite, "enrolling a person",
              [&](pqxx::transaction_base& txn) -> absl::StatusOr<PersonRecord> {
                int64_t id = 0;
                try {
                  id = Int(txn.exec_prepared1("insert_person", pg::Str(classroom), pg::Str(name),
                                              pg::Str(role), absl::ToUnixMicros(now))[0]);
                } catch (const pqxx::unique_violation&) {
                  return absl::AlreadyExistsError(absl::StrFormat(
                      "a person with that name is already enrolled in classroom \"%s\"; use "
                      "AddImages to add images, or choose another name",
                      classroom));
                }
                pg::InsertFeaturesIn(txn, id, pipeline, features, now);
                pg::BumpEnrolmentIn(txn, classroom);
                return pg::GetPersonIn(txn, id, false);
              });
}

absl::StatusOr<PersonRecord> PostgresStore::AddFeatures(
    int64_t person_id, const std::string& pipeline, const std::vector<std::vector<float>>& features,
    absl::Time now) {
  return Call(Mode::kWrite, "adding images",
              [&](pqxx::transaction_base& txn) -> absl::StatusOr<PersonRecord> {
                auto before = pg::GetPersonIn(txn, person_id, true);
                if (!before.ok()) return before.status();
                pg::InsertFeaturesIn(txn, person_id, pipeline, features, now);
                pg::BumpEnrolmentIn(txn, before->classroom);
                return pg::GetPersonIn(txn, person_id, false);
              });
}

absl::StatusOr<PersonRecord> PostgresStore::GetPerson(int64_t person_id) {
  return Call(Mode::kStatement, "reading a person",
              [&](pqxx::transaction_base& txn) { return pg::GetPersonIn(txn, person_id, false); });
}

absl::StatusOr<std::optional<PersonRecord>> PostgresStore::FindPerson(const std::string& classroom,
                                                                      const std::string& name) {
  return Call(Mode::kStatement, "finding a person",
              [&](pqxx::transaction_base& txn) -> absl::StatusOr<std::optional<PersonRecord>> {
                const pqxx::result r =
                    txn.exec_prepared("find_person", pg::Str(classroom), pg::Str(name));
                if (r.empty()) return std::optional<PersonRecord>();
                return std::optional<PersonRecord>(ReadPerson(r[0]));
              });
}

absl::StatusOr<std::vector<PersonRecord>> PostgresStore::ListPeople(const std::string& classroom) {
  return Call(Mode::kStatement, "listing people",
              [&](pqxx::transaction_base& txn) -> absl::StatusOr<std::vector<PersonRecord>> {
                std::vector<PersonRecord> out;
                for (const pqxx::row& row : txn.exec_prepared("list_people", pg::Str(classroom))) {
                  out.push_back(ReadPerson(row));
                }
                return out;
              });
}

absl::StatusOr<int64_t> PostgresStore::CountPeople() {
  return Call(Mode::kStatement, "counting people",
              [&](pqxx::transaction_base& txn) -> absl::StatusOr<int64_t> {
                return Int(txn.exec_prepared1("count_people")[0]);
              });
}

absl::StatusOr<DeleteCounts> PostgresStore::DeletePerson(int64_t person_id,
                                                         const AuditEntry* audit) {
  auto deleted = Call(
      Mode::kWrite, "deleting a person",
      [&](pqxx::transaction_base& txn) -> absl::StatusOr<DeleteCounts> {
        // FOR UPDATE first: frames of this person being committed by
        // any replica finish before, later ones fail their foreign key.
        const pqxx::result who = txn.exec_prepared("lock_person", person_id);
        if (who.empty()) return pg::PersonNotEnrolled(person_id);
        DeleteCounts counts;
        counts.features =
            static_cast<int64_t>(txn.exec_prepared("delete_features", person_id).affected_rows());
        counts.sightings =
            static_cast<int64_t>(txn.exec_prepared("delete_sightings", person_id).affected_rows());
        txn.exec_prepared("delete_person", person_id);
        pg::BumpEnrolmentIn(txn, Text(who[0][0]));
        pg::InsertAuditIn(txn, audit);
        return counts;
      });
  if (!deleted.ok()) return deleted;
  if (absl::Status s = VacuumAfterDeletion("the person was deleted",
                                           "people, features, sightings, unknown_faces, "
                                           "sighting_presence");
      !s.ok()) {
    return s;
  }
  return deleted;
}

absl::Status PostgresStore::VacuumAfterDeletion(absl::string_view what, absl::string_view tables) {
  // VACUUM cannot run in a transaction: an autocommit statement. It removes
  // the dead row versions and their index entries so the space is reused;
  // PostgreSQL does not zero it, nor its WAL (docs/data-lifecycle.md).
  absl::Status s =
      Run(Mode::kStatement, "vacuuming after a deletion", [&](pqxx::transaction_base& txn) {
        txn.exec(absl::StrCat("VACUUM ", tables));
        return absl::OkStatus();
      });
  if (s.ok()) return s;
  return absl::Status(s.code(),
                      absl::StrFormat("store: %s but VACUUM failed: %s", what, s.message()));
}

absl::StatusOr<std::vector<StoredFeature>> PostgresStore::ClassroomFeatures(
    const std::string& classroom, const std::string& pipeline) {
  return Call(Mode::kStatement, "reading features",
              [&](pqxx::transaction_base& txn) -> absl::StatusOr<std::vector<StoredFeature>> {
                std::vector<StoredFeature> out;
                for (const pqxx::row& row : txn.exec_prepared(
                         "classroom_features", pg::Str(classroom), pg::Str(pipeline))) {
                  out.push_back({Int(row[0]), pg::Floats(row[1])});
                }
                return out;
              });
}

absl::StatusOr<std::map<std::string, int64_t>> PostgresStore::EnrolmentVersions() {
  return Call(
      Mode::kStatement, "reading enrolment versions",
      [&](pqxx::transaction_base& txn) -> absl::StatusOr<std::map<std::string, int64_t>> {
        std::map<std::string, int64_t> out;
        for (const pqxx::row& row : txn.exec("SELECT classroom, version FROM enrolment_versions")) {
          out[Text(row[0])] = Int(row[1]);
        }
        return out;
      });
}

void PostgresStore::SetUnknownFaceRetention(absl::Duration retention) {
  absl::MutexLock lock(&purge_mu_);
  unknown_retention_ = retention;
}

}  // namespace rubi::server
