// The SQLite backend's one statement helper (server/store/sqlite_store.h
// only). A Stmt either borrows one of the store's statements prepared at
// Open (reset and unbound when the Stmt goes out of scope) or prepares one
// on the spot (finalised then). A Txn rolls back unless committed, so an
// error leaves nothing half-written.
#ifndef RUBI_SERVER_STORE_SQLITE_STATEMENT_H_
#define RUBI_SERVER_STORE_SQLITE_STATEMENT_H_

#include <sqlite3.h>

#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"

namespace rubi::server::sqlite {

class Stmt {
 public:
  // Borrows a statement prepared once.
  Stmt(sqlite3* db, sqlite3_stmt* prepared) : db_(db), s_(prepared), owned_(false) {}
  // Prepares `sql` now; ok() is false when that failed (Error() says why).
  Stmt(sqlite3* db, absl::string_view sql) : db_(db), owned_(true) {
    if (sqlite3_prepare_v2(db, sql.data(), static_cast<int>(sql.size()), &s_, nullptr) !=
        SQLITE_OK) {
      s_ = nullptr;
    }
  }
  ~Stmt() {
    if (owned_) {
      sqlite3_finalize(s_);
    } else {
      Reset();
    }
  }
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;

  bool ok() const { return s_ != nullptr; }
  void Int(int i, int64_t v) { sqlite3_bind_int64(s_, i, v); }
  void Real(int i, double v) { sqlite3_bind_double(s_, i, v); }
  void Text(int i, std::string_view v) {
    sqlite3_bind_text(s_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
  }
  // NULL when empty.
  void Blob(int i, std::string_view v) {
    if (v.empty()) {
      sqlite3_bind_null(s_, i);
    } else {
      sqlite3_bind_blob(s_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
    }
  }
  // Little-endian float32; NULL when empty.
  void Floats(int i, const std::vector<float>& v) {
    Blob(i, std::string_view(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(float)));
  }
  int Step() { return sqlite3_step(s_); }
  // Reusable with new bindings (a probe run many times).
  void Reset() {
    sqlite3_reset(s_);
    sqlite3_clear_bindings(s_);
  }

  int64_t ColInt(int c) const { return sqlite3_column_int64(s_, c); }
  double ColReal(int c) const { return sqlite3_column_double(s_, c); }
  bool ColNull(int c) const { return sqlite3_column_type(s_, c) == SQLITE_NULL; }
  std::string ColText(int c) const { return std::string(ColView(c)); }
  // Valid until the next Step or Reset; no copy for lookups.
  std::string_view ColView(int c) const {
    const auto* p = sqlite3_column_text(s_, c);
    return p ? std::string_view(reinterpret_cast<const char*>(p), sqlite3_column_bytes(s_, c))
             : std::string_view();
  }
  std::string ColBlob(int c) const {
    const void* p = sqlite3_column_blob(s_, c);
    return p ? std::string(static_cast<const char*>(p), sqlite3_column_bytes(s_, c)) : "";
  }
  std::vector<float> ColFloats(int c) const {
    const void* p = sqlite3_column_blob(s_, c);
    std::vector<float> v(static_cast<size_t>(sqlite3_column_bytes(s_, c)) / sizeof(float));
    if (p && !v.empty()) std::memcpy(v.data(), p, v.size() * sizeof(float));
    return v;
  }
  // INTERNAL "store: <what>: <SQLite's message>".
  absl::Status Error(absl::string_view what) const {
    return absl::InternalError(absl::StrCat("store: ", what, ": ", sqlite3_errmsg(db_)));
  }

 private:
  sqlite3* db_;
  sqlite3_stmt* s_ = nullptr;
  bool owned_;
};

// Runs `sql` (one or more statements, no results).
inline absl::Status Exec(sqlite3* db, const std::string& sql) {
  char* err = nullptr;
  if (sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &err) != SQLITE_OK) {
    std::string msg = err ? err : sqlite3_errmsg(db);
    sqlite3_free(err);
    return absl::InternalError(absl::StrCat("store: ", msg));
  }
  return absl::OkStatus();
}

// BEGIN IMMEDIATE (the write lock up front, so a check and the write that
// depends on it cannot interleave with another writer); rolls back unless
// Commit() succeeded.
class Txn {
 public:
  explicit Txn(sqlite3* db) : db_(db) { begun_ = Exec(db, "BEGIN IMMEDIATE").ok(); }
  ~Txn() {
    if (begun_ && !done_) Exec(db_, "ROLLBACK").IgnoreError();
  }
  Txn(const Txn&) = delete;
  Txn& operator=(const Txn&) = delete;
  bool begun() const { return begun_; }
  absl::Status Commit(absl::string_view what) {
    done_ = sqlite3_exec(db_, "COMMIT", nullptr, nullptr, nullptr) == SQLITE_OK;
    if (done_) return absl::OkStatus();
    return absl::InternalError(absl::StrCat("store: committing ", what, ": ", sqlite3_errmsg(db_)));
  }

 private:
  sqlite3* db_;
  bool begun_ = false, done_ = false;
};

}  // namespace rubi::server::sqlite

#endif  // RUBI_SERVER_STORE_SQLITE_STATEMENT_H_
