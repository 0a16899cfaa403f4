// Internals of the PostgreSQL backend shared by its .cc files (one topic
// each); not part of PostgresStore's interface. The backend's one statement
// helper: connection info, a connection with its prepared statements, the
// pool, binary parameters for the hot insert, result readers and the
// mapping of libpqxx's exceptions to Status.
#ifndef RUBI_SERVER_STORE_POSTGRES_STORE_INTERNAL_H_
#define RUBI_SERVER_STORE_POSTGRES_STORE_INTERNAL_H_

#include <bit>
#include <cstdint>
#include <cstring>
#include <memory>
#include <optional>
#include <pqxx/pqxx>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "server/store/records.h"

namespace rubi::server::pg {

static_assert(std::endian::native == std::endian::little,
              "feature blobs are stored as little-endian float32 (memcpy)");

// Where and how to connect. `conninfo` holds the password: never log it.
struct ConnInfo {
  std::string conninfo;  // keyword=value form, password and connect_timeout included
  std::string host, port, dbname, user;
  std::vector<std::string> secrets;  // scrubbed from every message
  std::string where() const { return host + ":" + port; }
};

// Builds ConnInfo from the DSN and the password file. INVALID_ARGUMENT for
// a DSN libpq cannot parse, UNAVAILABLE for an unreadable password file.
absl::StatusOr<ConnInfo> ParseConnInfo(const std::string& dsn, const std::string& password_file,
                                       absl::Duration connect_timeout);

// One line without the secrets, the "ERROR:  " prefix or libpq's
// "connection to server at ... failed: " preamble; DETAIL/HINT dropped.
std::string CleanMessage(absl::string_view message, const ConnInfo& info);

// A live connection and the statements prepared on it.
class Conn {
 public:
  // Connects and configures the session; on failure returns libpq's message
  // (already cleaned) in *error.
  static std::unique_ptr<Conn> Connect(const ConnInfo& info, std::string* error);
  pqxx::connection& get() { return conn_; }
  // Registers `sql` under `name` the first time (prepared on first use);
  // returns the name.
  std::string Prepared(std::string name, const std::string& sql);
  bool broken() const { return broken_; }
  void MarkBroken() { broken_ = true; }

 private:
  explicit Conn(const std::string& conninfo) : conn_(conninfo) {}
  pqxx::connection conn_;
  std::set<std::string> prepared_;
  bool broken_ = false;
};

// Fixed-size pool; Acquire waits for a free connection and (re)connects it
// when it has none or the last user found it broken.
class Pool {
 public:
  class Lease {
   public:
    Lease(Pool* pool, std::unique_ptr<Conn> conn) : pool_(pool), conn_(std::move(conn)) {}
    Lease(Lease&& other) noexcept : pool_(other.pool_), conn_(std::move(other.conn_)) {
      other.pool_ = nullptr;
    }
    Lease& operator=(Lease&&) = delete;
    ~Lease() {
      if (pool_ != nullptr) pool_->Return(std::move(conn_));
    }
    Conn& conn() { return *conn_; }

   private:
    Pool* pool_;
    std::unique_ptr<Conn> conn_;
  };

  Pool(const ConnInfo* info, int size);
  // Hands a connection made at Open to the pool.
  void Add(std::unique_ptr<Conn> conn) ABSL_LOCKS_EXCLUDED(mu_);
  // UNAVAILABLE when reconnecting failed.
  absl::StatusOr<Lease> Acquire() ABSL_LOCKS_EXCLUDED(mu_);

 private:
  void Return(std::unique_ptr<Conn> conn) ABSL_LOCKS_EXCLUDED(mu_);

  const ConnInfo* info_;
  absl::Mutex mu_;
  absl::CondVar free_;
  // Free slots; a null one has no connection yet (or lost it).
  std::vector<std::unique_ptr<Conn>> idle_ ABSL_GUARDED_BY(mu_);
};

// UNAVAILABLE "PostgreSQL at host:port is unreachable: <cause>; retry".
absl::Status Unreachable(const ConnInfo& info, absl::string_view cause);

// Maps the exception being handled (call it from a catch block only) thrown
// while running `what` to a Status; marks `conn` broken when the connection
// cannot be trusted any more. Sets *retry for a deadlock or serialisation
// failure (the transaction was rolled back).
absl::Status FromCurrentException(absl::string_view what, const ConnInfo& info, Conn& conn,
                                  bool* retry);

// A one-dimensional array parameter in PostgreSQL's binary format
// (array_recv: ndim, has-null flag, element type, size, lower bound, then
// length-prefixed elements, all big-endian), so the hot insert sends any
// number of rows as one statement with a fixed parameter list
// (unnest($1::int8[], ...)) and exact float values, no text conversion.
class ArrayParam {
 public:
  static constexpr uint32_t kInt8 = 20, kFloat4 = 700, kText = 25, kBytea = 17;
  explicit ArrayParam(uint32_t element_oid) : oid_(element_oid) {}
  void Int8(int64_t v) {
    Length(8);
    Put64(static_cast<uint64_t>(v));
  }
  void Float4(float v) {
    Length(4);
    Put32(std::bit_cast<uint32_t>(v));
  }
  // text or bytea: the bytes as they are.
  void Bytes(absl::string_view v) {
    Length(static_cast<uint32_t>(v.size()));
    body_.append(v.data(), v.size());
  }
  void Floats(const std::vector<float>& v) {
    Bytes(absl::string_view(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(float)));
  }
  void Null() {
    has_null_ = true;
    ++size_;
    Put32(0xffffffffu);
  }
  // The parameter, to be passed in binary format.
  pqxx::binarystring Finish() const {
    std::string out;
    out.reserve(20 + body_.size());
    auto put = [&out](uint32_t v) {
      const uint32_t be = __builtin_bswap32(v);
      out.append(reinterpret_cast<const char*>(&be), sizeof(be));
    };
    put(1);  // ndim
    put(has_null_ ? 1 : 0);
    put(oid_);
    put(size_);
    put(1);  // lower bound
    out += body_;
    return pqxx::binarystring(out.data(), out.size());
  }

 private:
  void Length(uint32_t n) {
    ++size_;
    Put32(n);
  }
  void Put32(uint32_t v) {
    const uint32_t be = __builtin_bswap32(v);
    body_.append(reinterpret_cast<const char*>(&be), sizeof(be));
  }
  void Put64(uint64_t v) {
    const uint64_t be = __builtin_bswap64(v);
    body_.append(reinterpret_cast<const char*>(&be), sizeof(be));
  }

  uint32_t oid_;
  uint32_t size_ = 0;
  bool has_null_ = false;
  std::string body_;
};

// A text parameter in binary format: the exact bytes (libpq's text format
// would end the value at a NUL byte; PostgreSQL refuses NUL and invalid
// UTF-8 in binary text with SQLSTATE 22021 -> INVALID_ARGUMENT instead of
// storing or looking up a truncated value).
inline pqxx::binarystring Str(absl::string_view v) {
  return pqxx::binarystring(v.data(), v.size());
}

// A bytea parameter (binary format) of little-endian float32; an empty
// vector is bound as an empty bytea.
inline pqxx::binarystring FloatsParam(const std::vector<float>& v) {
  return pqxx::binarystring(v.data(), v.size() * sizeof(float));
}

// ---- result readers (text format) ----
inline int64_t Int(const pqxx::field& f) { return f.is_null() ? 0 : f.as<int64_t>(); }
inline std::string Text(const pqxx::field& f) {
  return f.is_null() ? std::string() : std::string(f.c_str(), f.size());
}
float Float(const pqxx::field& f);
// bytea -> bytes / little-endian float32; NULL -> empty.
std::string Bytes(const pqxx::field& f);
std::vector<float> Floats(const pqxx::field& f);

// An int8[] literal for `= ANY($1::int8[])`.
std::string Int8Array(const std::vector<int64_t>& values);

// ---- rows, read the same way by every statement that selects them ----
inline constexpr char kActivityColumns[] =
    "SELECT id, classroom, robot, name, kind, start_time, end_time FROM activities ";
// A row that starts with kActivityColumns' columns.
analytics::Activity ReadActivity(const pqxx::row& q);
// The sighting columns person_id, classroom, robot, camera, capture_time,
// activity_id, box_x..box_h, identity_confidence, the seven expressions,
// pipeline, feature, thumbnail, starting at column `first`.
SightingRecord ReadSighting(const pqxx::row& q, int first);

// ---- helpers shared by the store's .cc files (postgres_store.cc) ----
// NOT_FOUND "person p_<n> is not enrolled".
absl::Status PersonNotEnrolled(int64_t person_id);
// `share_lock` holds the person (FOR KEY SHARE) until the transaction ends,
// so a concurrent DeletePerson (FOR UPDATE first) waits for it.
absl::StatusOr<PersonRecord> GetPersonIn(pqxx::transaction_base& txn, int64_t person_id,
                                         bool share_lock);
void InsertFeaturesIn(pqxx::transaction_base& txn, int64_t person_id, const std::string& pipeline,
                      const std::vector<std::vector<float>>& features, absl::Time now);
// INSERT ... ON CONFLICT DO UPDATE SET version = version + 1.
void BumpEnrolmentIn(pqxx::transaction_base& txn, const std::string& classroom);
// Inserts the audit entry (a null one: nothing); returns its id (0).
int64_t InsertAuditIn(pqxx::transaction_base& txn, const AuditEntry* entry);

}  // namespace rubi::server::pg

#endif  // RUBI_SERVER_STORE_POSTGRES_STORE_INTERNAL_H_
