// Optional username/password sign-in for the dashboard (--users-file;
// docs/dashboard.md, "Passwords").
//
// Contract:
// - A users file is JSON: {"users": [{"name": "ms-a", "password":
//   "pbkdf2-sha256$<iterations>$<salt hex>$<key hex>", "token_file":
//   "ms-a.token"}, ...]}; `rubi-dashboard user-entry` prints one entry.
//   The password is kept only as PBKDF2-HMAC-SHA256 (OpenSSL
//   PKCS5_PBKDF2_HMAC, 16-byte random salt, 32-byte key, 600,000 iterations
//   by default, at least 100,000); the token file (relative paths are
//   relative to the users file) holds the teacher's own rubid token, which
//   the dashboard forwards after a password sign-in exactly as after a token
//   sign-in. Token files are read at load time.
// - Authenticate(): the user's token, or UNAUTHENTICATED with one message for
//   an unknown user and a wrong password (an unknown user costs one KDF run
//   too, so timing does not tell which); RESOURCE_EXHAUSTED after
//   kMaxFailures consecutive failures for a name, for kLockout (a guess
//   costs the attacker a KDF run and the lockout caps guesses per name);
//   UNAVAILABLE when kMaxConcurrent KDF runs are already going (CPU guard).
// - Keys are compared in constant time (CRYPTO_memcmp).
// Thread-safe.
#ifndef RUBI_CLIENT_DASHBOARD_DASHBOARD_USERS_H_
#define RUBI_CLIENT_DASHBOARD_DASHBOARD_USERS_H_

#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "absl/status/statusor.h"
#include "absl/time/time.h"

namespace rubi::dashboard {

inline constexpr int kDefaultPbkdf2Iterations = 600000;
inline constexpr int kMinPbkdf2Iterations = 100000;

// "pbkdf2-sha256$<iterations>$<salt hex>$<key hex>" for `password`.
absl::StatusOr<std::string> HashPassword(const std::string& password, int iterations);
// False for a wrong password or a malformed `encoded`.
bool VerifyPassword(const std::string& encoded, const std::string& password);

class Users {
 public:
  static constexpr int kMaxFailures = 5;
  static constexpr absl::Duration kLockout = absl::Minutes(1);
  static constexpr int kMaxConcurrent = 2;

  static absl::StatusOr<std::unique_ptr<Users>> Load(const std::string& path);

  absl::StatusOr<std::string> Authenticate(const std::string& name, const std::string& password,
                                           absl::Time now);
  size_t size() const { return users_.size(); }

 private:
  struct User {
    std::string password;  // encoded KDF output
    std::string token;
  };
  struct Failures {
    int count = 0;
    absl::Time locked_until = absl::InfinitePast();
  };

  std::map<std::string, User> users_;
  std::string dummy_;  // a KDF output to verify against for unknown names
  std::mutex mu_;
  std::map<std::string, Failures> failures_;
  int running_ = 0;
};

}  // namespace rubi::dashboard

#endif  // RUBI_CLIENT_DASHBOARD_DASHBOARD_USERS_H_
