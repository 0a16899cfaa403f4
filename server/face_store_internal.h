// Internals shared by face_store.cc and face_store_sightings.cc (the store
// is split in two files by topic); not part of FaceStore's interface.
#ifndef RUBI_SERVER_FACE_STORE_INTERNAL_H_
#define RUBI_SERVER_FACE_STORE_INTERNAL_H_

#include <sqlite3.h>

#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "absl/time/time.h"

namespace rubi::server::store_internal {

inline int64_t Micros(absl::Time t) { return absl::ToUnixMicros(t); }

// Resets the statement (and its bindings) when the scope ends.
class Bound {
 public:
  explicit Bound(sqlite3_stmt* s) : s_(s) {}
  ~Bound() {
    sqlite3_reset(s_);
    sqlite3_clear_bindings(s_);
  }
  sqlite3_stmt* get() const { return s_; }
  void Text(int i, const std::string& v) {
    sqlite3_bind_text(s_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
  }
  void Int(int i, int64_t v) { sqlite3_bind_int64(s_, i, v); }
  void Real(int i, double v) { sqlite3_bind_double(s_, i, v); }
  void Floats(int i, const std::vector<float>& v) {
    if (v.empty()) {
      sqlite3_bind_null(s_, i);
    } else {
      sqlite3_bind_blob(s_, i, v.data(), static_cast<int>(v.size() * sizeof(float)),
                        SQLITE_TRANSIENT);
    }
  }
  void Blob(int i, const std::string& v) {
    if (v.empty()) {
      sqlite3_bind_null(s_, i);
    } else {
      sqlite3_bind_blob(s_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
    }
  }
  int Step() { return sqlite3_step(s_); }

 private:
  sqlite3_stmt* s_;
};

inline std::string ColText(sqlite3_stmt* s, int i) {
  const auto* p = sqlite3_column_text(s, i);
  return p ? std::string(reinterpret_cast<const char*>(p), sqlite3_column_bytes(s, i)) : "";
}

inline std::vector<float> ColFloats(sqlite3_stmt* s, int i) {
  const void* p = sqlite3_column_blob(s, i);
  const int n = sqlite3_column_bytes(s, i);
  std::vector<float> v(static_cast<size_t>(n) / sizeof(float));
  if (p && !v.empty()) std::memcpy(v.data(), p, v.size() * sizeof(float));
  return v;
}

// Rolls back unless Commit() succeeded.
class FaceStoreTxn {
 public:
  FaceStoreTxn(sqlite3_stmt* begin, sqlite3_stmt* commit, sqlite3_stmt* rollback)
      : commit_(commit), rollback_(rollback) {
    ok_ = Bound(begin).Step() == SQLITE_DONE;
  }
  ~FaceStoreTxn() {
    if (ok_ && !done_) Bound(rollback_).Step();
  }
  bool begun() const { return ok_; }
  bool Commit() {
    done_ = Bound(commit_).Step() == SQLITE_DONE;
    return done_;
  }

 private:
  sqlite3_stmt* commit_;
  sqlite3_stmt* rollback_;
  bool ok_ = false;
  bool done_ = false;
};

}  // namespace rubi::server::store_internal

#endif  // RUBI_SERVER_FACE_STORE_INTERNAL_H_
