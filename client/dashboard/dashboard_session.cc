#include "client/dashboard/dashboard_session.h"

#include <openssl/crypto.h>
#include <openssl/rand.h>
#include <openssl/sha.h>

#include <algorithm>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"

namespace rubi::dashboard {

std::string SessionStore::RandomHex(size_t bytes) {
  std::vector<unsigned char> buf(bytes);
  if (RAND_bytes(buf.data(), static_cast<int>(buf.size())) != 1) return "";
  return absl::BytesToHexString(
      absl::string_view(reinterpret_cast<const char*>(buf.data()), buf.size()));
}

bool SessionStore::CsrfMatches(const std::string& expected, const std::string& presented) {
  if (expected.empty() || presented.size() != expected.size()) return false;
  return CRYPTO_memcmp(expected.data(), presented.data(), expected.size()) == 0;
}

SessionStore::Key SessionStore::KeyOf(const std::string& id) {
  Key key{};
  SHA256(reinterpret_cast<const unsigned char*>(id.data()), id.size(), key.data());
  return key;
}

bool SessionStore::Ended(const Entry& e, absl::Time now) const {
  return now >= e.view.created + limits_.lifetime || now >= e.last_used + limits_.idle;
}

void SessionStore::SweepLocked(absl::Time now) {
  for (auto it = sessions_.begin(); it != sessions_.end();) {
    it = Ended(it->second, now) ? sessions_.erase(it) : std::next(it);
  }
}

absl::StatusOr<NewSession> SessionStore::Create(std::string token, std::string user,
                                                absl::Time now) {
  NewSession out;
  out.id = RandomHex(32);
  out.view.csrf = RandomHex(32);
  if (out.id.empty() || out.view.csrf.empty()) {
    return absl::InternalError("OpenSSL's random generator failed; no session was made");
  }
  out.view.token = std::move(token);
  out.view.user = std::move(user);
  out.view.created = now;
  out.view.expires = std::min(now + limits_.lifetime, now + limits_.idle);
  std::lock_guard<std::mutex> lock(mu_);
  if (sessions_.size() >= limits_.max_sessions) SweepLocked(now);
  if (sessions_.size() >= limits_.max_sessions) {
    return absl::ResourceExhaustedError(
        absl::StrCat("the dashboard already holds ", sessions_.size(),
                     " signed-in sessions (its limit); try again when one has ended"));
  }
  sessions_[KeyOf(out.id)] = Entry{out.view, now};
  return out;
}

std::optional<SessionView> SessionStore::Lookup(const std::string& id, absl::Time now) {
  if (id.empty()) return std::nullopt;
  std::lock_guard<std::mutex> lock(mu_);
  auto it = sessions_.find(KeyOf(id));
  if (it == sessions_.end()) return std::nullopt;
  if (Ended(it->second, now)) {
    sessions_.erase(it);
    return std::nullopt;
  }
  it->second.last_used = now;
  SessionView view = it->second.view;
  view.expires = std::min(view.created + limits_.lifetime, now + limits_.idle);
  return view;
}

bool SessionStore::Remove(const std::string& id) {
  std::lock_guard<std::mutex> lock(mu_);
  return sessions_.erase(KeyOf(id)) > 0;
}

size_t SessionStore::size() const {
  std::lock_guard<std::mutex> lock(mu_);
  return sessions_.size();
}

}  // namespace rubi::dashboard
