// Server-side sessions of the teacher dashboard (docs/dashboard.md, "Security
// model").
//
// Contract:
// - Create() makes a session for a teacher whose rubid token was just
//   verified: a random 32-byte id (OpenSSL RAND_bytes, 64 hex characters, the
//   cookie value) and a separate random 32-byte CSRF token. The store keeps
//   the SHA-256 of the id, not the id, so the map lookup's timing says nothing
//   about a valid id; the teacher's token stays in memory only, never on disk.
// - A session ends at the first of: `lifetime` after it was made (absolute),
//   `idle` after its last use, Remove() (sign-out), or the process exiting.
//   Lookup() of an ended session answers nullopt and forgets it.
// - At most `max_sessions` live sessions; Create() first drops ended ones and
//   answers RESOURCE_EXHAUSTED when still full (no live session is evicted,
//   so signing in cannot sign someone else out).
// - CsrfMatches() compares in constant time (CRYPTO_memcmp).
// Thread-safe (one mutex; every operation is O(log n) or one sweep).
#ifndef RUBI_CLIENT_DASHBOARD_DASHBOARD_SESSION_H_
#define RUBI_CLIENT_DASHBOARD_DASHBOARD_SESSION_H_

#include <array>
#include <cstddef>
#include <map>
#include <mutex>
#include <optional>
#include <string>

#include "absl/status/statusor.h"
#include "absl/time/time.h"

namespace rubi::dashboard {

struct SessionLimits {
  absl::Duration lifetime = absl::Hours(8);
  absl::Duration idle = absl::Minutes(30);
  size_t max_sessions = 1000;
};

// What a handler needs of a live session.
struct SessionView {
  std::string token;  // the teacher's rubid token, forwarded on every call
  std::string csrf;   // 64 hex characters
  std::string user;   // the users-file name, or "" for a token sign-in
  absl::Time created;
  absl::Time expires;  // min(created + lifetime, last use + idle)
};

struct NewSession {
  std::string id;  // the cookie value
  SessionView view;
};

class SessionStore {
 public:
  explicit SessionStore(SessionLimits limits) : limits_(limits) {}

  const SessionLimits& limits() const { return limits_; }

  absl::StatusOr<NewSession> Create(std::string token, std::string user, absl::Time now);
  // A live session (its idle clock restarts at `now`), or nullopt.
  std::optional<SessionView> Lookup(const std::string& id, absl::Time now);
  // True when a live session was removed.
  bool Remove(const std::string& id);
  size_t size() const;

  static bool CsrfMatches(const std::string& expected, const std::string& presented);
  // `bytes` random bytes as lowercase hex; empty when OpenSSL's generator fails.
  static std::string RandomHex(size_t bytes);

 private:
  using Key = std::array<unsigned char, 32>;
  struct Entry {
    SessionView view;
    absl::Time last_used;
  };
  static Key KeyOf(const std::string& id);
  bool Ended(const Entry& e, absl::Time now) const;
  void SweepLocked(absl::Time now);

  const SessionLimits limits_;
  mutable std::mutex mu_;
  std::map<Key, Entry> sessions_;
};

}  // namespace rubi::dashboard

#endif  // RUBI_CLIENT_DASHBOARD_DASHBOARD_SESSION_H_
