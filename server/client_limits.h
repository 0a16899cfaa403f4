// Who a call counts against, and the per-client caps on what it may hold.
//
// Client key: "credential <name>" when credentials are on (every connection
// of one robot token is one client), else "peer <address>" (gRPC's peer
// string, e.g. "ipv4:127.0.0.1:40312": one TCP connection). Keys schedule
// frames fairly (server/worker_pool.h), cap streams here and cap episodes
// in the EpisodeStore (limits.episodes_per_client). They appear in messages
// and never in metric labels.
//
// StreamLimits: at most `per_client` concurrent streams (StreamFrames and
// StreamEpisode together) per key; past it RESOURCE_EXHAUSTED naming the key
// and limits.streams_per_client. 0 disables the cap. Thread-safe.
#ifndef RUBI_SERVER_CLIENT_LIMITS_H_
#define RUBI_SERVER_CLIENT_LIMITS_H_

#include <cstdint>
#include <string>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/strings/str_format.h"
#include "absl/synchronization/mutex.h"
#include "grpcpp/grpcpp.h"
#include "server/auth.h"
#include "server/caller.h"

namespace rubi::server {

// The key of an admitted caller: its credential when credentials are on.
inline std::string ClientKeyOf(const Caller& caller, bool credentials_on,
                               const grpc::ServerContextBase& context) {
  if (credentials_on) return "credential " + caller.name();
  return "peer " + context.peer();
}

// The same from the call's metadata (the call has already passed its
// credentials check).
inline std::string ClientKeyOf(const Authenticator& auth, const grpc::ServerContextBase& context) {
  if (auth.enabled()) {
    absl::StatusOr<Caller> caller = auth.Admit(context, Audience::kAnyRole, "client key");
    if (caller.ok()) return ClientKeyOf(*caller, true, context);
  }
  return "peer " + context.peer();
}

class StreamLimits {
 public:
  explicit StreamLimits(int64_t per_client) : per_client_(per_client) {}

  // OK and one more stream counted for `key`, or RESOURCE_EXHAUSTED.
  absl::Status Acquire(const std::string& key) {
    absl::MutexLock lock(&mu_);
    int64_t& n = open_[key];
    if (per_client_ > 0 && n >= per_client_) {
      return absl::ResourceExhaustedError(
          absl::StrFormat("%s already holds %d open streams, the most one client may hold "
                          "(limits.streams_per_client); close streams it no longer uses, or raise "
                          "limits.streams_per_client (--streams-per-client)",
                          key, n));
    }
    ++n;
    return absl::OkStatus();
  }
  void Release(const std::string& key) {
    absl::MutexLock lock(&mu_);
    auto it = open_.find(key);
    if (it == open_.end()) return;
    if (--it->second <= 0) open_.erase(it);
  }
  int64_t open(const std::string& key) const {
    absl::MutexLock lock(&mu_);
    auto it = open_.find(key);
    return it == open_.end() ? 0 : it->second;
  }
  int64_t per_client() const { return per_client_; }

 private:
  const int64_t per_client_;
  mutable absl::Mutex mu_;
  absl::flat_hash_map<std::string, int64_t> open_ ABSL_GUARDED_BY(mu_);
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_CLIENT_LIMITS_H_
