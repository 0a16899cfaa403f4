// EpisodeStore: the daemon's open episodes, keyed by unguessable ids.
//
// Contract:
// - Ids are "ep_" + 32 lowercase hex digits from getrandom(2): the first 8
//   name this EpisodeStore (drawn once per rubid process: its instance), the
//   other 24 (96 bits) the episode. Behind a load balancer an id therefore
//   says which replica process held it: an id of another instance is
//   NOT_FOUND saying the episode was lost with its replica (it died or
//   restarted, docs/deployment.md), not a generic "no episode".
// - The map is split into shards, each with its own mutex, so concurrent
//   requests on different episodes rarely contend; each episode additionally
//   has its own mutex. A request holds an episode through a Lease. A second
//   request on an episode that is already leased fails fast with ABORTED
//   (TryLock) instead of queueing: one client drives an episode at a time.
// - Unary-driven episodes expire after `idle_timeout` without a request.
//   Sweep() (called by the server's reaper thread) and every lookup enforce
//   this. Stream-bound episodes are exempt from idle expiry here: they live
//   exactly as long as their stream, which closes them (EndReason::
//   kStreamClosed); the stream itself ends after `idle_timeout` without a
//   message (server/episode_stream.h, EndReason::kExpired), and gRPC
//   cancellation reclaims a dead stream's episode.
// - Unary access to a stream-bound episode is FAILED_PRECONDITION.
// - At most `capacity` episodes are open, and at most `per_owner` per owner
//   (the client key of server/client_limits.h; 0: no per-owner cap); Insert
//   beyond either is RESOURCE_EXHAUSTED naming the limit to raise.
// - Closed ids (ended, expired, stream closed) are remembered in a bounded
//   FIFO of tombstones so NOT_FOUND can say what happened and when; ids that
//   fell out of it (or never existed) get the generic NOT_FOUND.
// All methods are thread-safe.
#ifndef RUBI_SERVER_EPISODE_STORE_H_
#define RUBI_SERVER_EPISODE_STORE_H_

#include <atomic>
#include <cstddef>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "models/aor/episode.h"
#include "server/clock.h"

namespace rubi::server {

enum class EndReason { kEnded, kExpired, kStreamClosed };
// "ended" / "expired" / "stream_closed" (the metrics label values).
const char* EndReasonName(EndReason reason);

// Who is asking: a unary call, or the stream that owns the episode.
enum class Access { kUnary, kStream };

struct EpisodeStoreOptions {
  absl::Duration idle_timeout = absl::Seconds(60);
  size_t capacity = 10000;
  size_t per_owner = 0;        // limits.episodes_per_client; 0: no cap
  size_t tombstones = 100000;  // ~100 bytes each
  int shards = 16;
};

struct EpisodeStoreHooks {
  std::function<void()> on_start;
  std::function<void(EndReason)> on_end;
  std::function<void()> on_owner_limit;  // an Insert refused by per_owner
};

// "ep_" + 32 hex digits from getrandom(2).
// 8 random hex digits naming a process's EpisodeStore.
std::string NewInstanceId();
// "ep_" + `instance` (8 hex digits) + 24 random hex digits.
std::string NewEpisodeId(std::string_view instance);
bool IsWellFormedEpisodeId(std::string_view id);

class EpisodeStore {
  struct Entry;
  struct Shard;

 public:
  // Exclusive access to one episode; releases it on destruction.
  class Lease {
   public:
    Lease(Lease&& other) noexcept = default;
    Lease& operator=(Lease&&) = delete;
    ~Lease();
    aor::Episode& episode() const;
    const std::string& id() const;
    absl::Time started() const;

   private:
    friend class EpisodeStore;
    explicit Lease(std::shared_ptr<Entry> entry) : entry_(std::move(entry)) {}
    std::shared_ptr<Entry> entry_;
  };

  EpisodeStore(EpisodeStoreOptions options, const Clock* clock, EpisodeStoreHooks hooks = {});
  ~EpisodeStore();
  EpisodeStore(const EpisodeStore&) = delete;
  EpisodeStore& operator=(const EpisodeStore&) = delete;

  // Stores `episode` under a fresh id. `binding` kStream marks it stream-bound.
  // `owner`: who opened it (counted against per_owner; empty: nobody).
  absl::StatusOr<std::string> Insert(std::unique_ptr<aor::Episode> episode, Access binding,
                                     std::string_view owner = {});
  // Open episodes of `owner`.
  size_t owned_by(std::string_view owner) const;

  // INVALID_ARGUMENT (malformed id), NOT_FOUND (unknown, ended, expired),
  // FAILED_PRECONDITION (unary access to a stream-bound episode), ABORTED
  // (another request holds it). Refreshes the idle timer.
  absl::StatusOr<Lease> Acquire(std::string_view id, Access access);

  // Removes the leased episode and returns it (for its summary).
  std::unique_ptr<aor::Episode> Close(Lease lease, EndReason reason);

  // Expires idle unary episodes; returns how many.
  size_t Sweep();

  size_t size() const { return count_.load(std::memory_order_relaxed); }
  size_t capacity() const { return options_.capacity; }
  absl::Duration idle_timeout() const { return options_.idle_timeout; }
  const std::string& instance() const { return instance_; }

 private:
  Shard& ShardFor(std::string_view id) const;
  // Marks the (locked) entry closed, drops it from its shard and records a
  // tombstone. Caller holds entry->mu.
  void RemoveLocked(Entry& entry, EndReason reason, absl::Time at);
  absl::Status NotFound(std::string_view id) const;
  bool IsIdle(const Entry& entry, absl::Time now) const;

  EpisodeStoreOptions options_;
  const Clock* clock_;
  EpisodeStoreHooks hooks_;
  const std::string instance_ = NewInstanceId();
  std::vector<std::unique_ptr<Shard>> shards_;
  std::atomic<size_t> count_{0};
  struct Owners;
  std::unique_ptr<Owners> owners_;
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_EPISODE_STORE_H_
