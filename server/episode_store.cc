#include "server/episode_store.h"

#include <sys/random.h>

#include <cerrno>
#include <cstring>
#include <deque>
#include <utility>

#include "absl/container/flat_hash_map.h"
#include "absl/hash/hash.h"
#include "absl/strings/str_format.h"
#include "absl/synchronization/mutex.h"

namespace rubi::server {
namespace {

constexpr std::string_view kIdPrefix = "ep_";
constexpr size_t kIdHexDigits = 32;

std::string FormatUtc(absl::Time t) {
  return absl::FormatTime("%Y-%m-%dT%H:%M:%E3SZ", t, absl::UTCTimeZone());
}

// absl here is built without std::string_view aliasing absl::string_view.
absl::string_view AV(std::string_view s) { return absl::string_view(s.data(), s.size()); }

// Ids come from clients; keep echoed ones short.
std::string Printable(std::string_view id) {
  if (id.size() <= 64) return std::string(id);
  return std::string(id.substr(0, 64)) + "...";
}

}  // namespace

const char* EndReasonName(EndReason reason) {
  switch (reason) {
    case EndReason::kEnded:
      return "ended";
    case EndReason::kExpired:
      return "expired";
    case EndReason::kStreamClosed:
      return "stream_closed";
  }
  return "ended";
}

namespace {

// `digits` random lowercase hex digits.
std::string RandomHex(size_t digits) {
  unsigned char bytes[kIdHexDigits / 2];
  const size_t want = (digits + 1) / 2;
  size_t filled = 0;
  while (filled < want) {
    ssize_t n = getrandom(bytes + filled, want - filled, 0);
    if (n < 0) {
      if (errno == EINTR) continue;
      // getrandom only fails on ancient kernels; an id we cannot make
      // unguessable must not be handed out.
      std::abort();
    }
    filled += static_cast<size_t>(n);
  }
  static constexpr char kHex[] = "0123456789abcdef";
  std::string out;
  out.reserve(want * 2);
  for (size_t i = 0; i < want; ++i) {
    out.push_back(kHex[bytes[i] >> 4]);
    out.push_back(kHex[bytes[i] & 0xf]);
  }
  out.resize(digits);
  return out;
}

constexpr size_t kInstanceHexDigits = 8;

}  // namespace

std::string NewInstanceId() { return RandomHex(kInstanceHexDigits); }

std::string NewEpisodeId(std::string_view instance) {
  return std::string(kIdPrefix) + std::string(instance) + RandomHex(kIdHexDigits - instance.size());
}

bool IsWellFormedEpisodeId(std::string_view id) {
  if (id.size() != kIdPrefix.size() + kIdHexDigits || id.substr(0, 3) != kIdPrefix) return false;
  for (char c : id.substr(kIdPrefix.size())) {
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
  }
  return true;
}

struct EpisodeStore::Owners {
  absl::Mutex mu;
  absl::flat_hash_map<std::string, size_t> open ABSL_GUARDED_BY(mu);
};

struct EpisodeStore::Entry {
  Entry(std::string id_in, std::unique_ptr<aor::Episode> ep, bool stream, absl::Time now,
        std::string owner_in)
      : id(std::move(id_in)),
        owner(std::move(owner_in)),
        started(now),
        stream_bound(stream),
        last_used_ns(absl::ToUnixNanos(now)),
        episode(std::move(ep)) {}
  const std::string id;
  const std::string owner;  // empty: not counted
  const absl::Time started;
  const bool stream_bound;
  // Read by Sweep without taking `mu`.
  std::atomic<int64_t> last_used_ns;
  // Held by a Lease for the duration of one request.
  absl::Mutex mu;
  bool closed = false;                    // guarded by mu
  std::unique_ptr<aor::Episode> episode;  // guarded by mu
};

struct EpisodeStore::Shard {
  struct Tombstone {
    EndReason reason;
    absl::Time at;
  };
  mutable absl::Mutex mu;
  absl::flat_hash_map<std::string, std::shared_ptr<Entry>> entries ABSL_GUARDED_BY(mu);
  // Bounded FIFO: `order` is insertion order of `tombstones` keys.
  absl::flat_hash_map<std::string, Tombstone> tombstones ABSL_GUARDED_BY(mu);
  std::deque<std::string> order ABSL_GUARDED_BY(mu);
};

EpisodeStore::Lease::~Lease() {
  if (entry_) entry_->mu.Unlock();
}
aor::Episode& EpisodeStore::Lease::episode() const { return *entry_->episode; }
const std::string& EpisodeStore::Lease::id() const { return entry_->id; }
absl::Time EpisodeStore::Lease::started() const { return entry_->started; }

EpisodeStore::EpisodeStore(EpisodeStoreOptions options, const Clock* clock, EpisodeStoreHooks hooks)
    : options_(options),
      clock_(clock),
      hooks_(std::move(hooks)),
      owners_(std::make_unique<Owners>()) {
  if (options_.shards < 1) options_.shards = 1;
  for (int i = 0; i < options_.shards; ++i) shards_.push_back(std::make_unique<Shard>());
}

EpisodeStore::~EpisodeStore() = default;

EpisodeStore::Shard& EpisodeStore::ShardFor(std::string_view id) const {
  return *shards_[absl::Hash<absl::string_view>{}(AV(id)) % shards_.size()];
}

size_t EpisodeStore::owned_by(std::string_view owner) const {
  absl::MutexLock lock(&owners_->mu);
  auto it = owners_->open.find(AV(owner));
  return it == owners_->open.end() ? 0 : it->second;
}

absl::StatusOr<std::string> EpisodeStore::Insert(std::unique_ptr<aor::Episode> episode,
                                                 Access binding, std::string_view owner) {
  if (count_.fetch_add(1, std::memory_order_relaxed) >= options_.capacity) {
    count_.fetch_sub(1, std::memory_order_relaxed);
    return absl::ResourceExhaustedError(absl::StrFormat(
        "rubid holds its maximum of %d open episodes; end finished episodes or raise "
        "episodes.capacity",
        options_.capacity));
  }
  if (!owner.empty()) {
    absl::MutexLock lock(&owners_->mu);
    size_t& n = owners_->open[AV(owner)];
    if (options_.per_owner > 0 && n >= options_.per_owner) {
      const size_t held = n;
      count_.fetch_sub(1, std::memory_order_relaxed);
      if (hooks_.on_owner_limit) hooks_.on_owner_limit();
      return absl::ResourceExhaustedError(absl::StrFormat(
          "%s already holds %d open episodes, the most one client may hold "
          "(limits.episodes_per_client); end finished episodes (EndEpisode, or close their "
          "streams), or raise limits.episodes_per_client (--episodes-per-client)",
          owner, held));
    }
    ++n;
  }
  auto entry =
      std::make_shared<Entry>(NewEpisodeId(instance_), std::move(episode),
                              binding == Access::kStream, clock_->Now(), std::string(owner));
  std::string id = entry->id;
  {
    Shard& shard = ShardFor(id);
    absl::MutexLock lock(&shard.mu);
    // 128 random bits do not collide in practice.
    shard.entries.emplace(id, std::move(entry));
  }
  if (hooks_.on_start) hooks_.on_start();
  return id;
}

bool EpisodeStore::IsIdle(const Entry& entry, absl::Time now) const {
  if (entry.stream_bound) return false;
  absl::Time last = absl::FromUnixNanos(entry.last_used_ns.load(std::memory_order_relaxed));
  return now - last >= options_.idle_timeout;
}

absl::StatusOr<EpisodeStore::Lease> EpisodeStore::Acquire(std::string_view id, Access access) {
  if (id.empty()) return absl::InvalidArgumentError("episode_id is required");
  if (!IsWellFormedEpisodeId(id)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "episode_id \"%s\" is malformed: expected \"ep_\" followed by 32 lowercase hex digits "
        "(as returned by StartEpisode)",
        Printable(id)));
  }
  std::shared_ptr<Entry> entry;
  {
    Shard& shard = ShardFor(id);
    absl::MutexLock lock(&shard.mu);
    auto it = shard.entries.find(AV(id));
    if (it != shard.entries.end()) entry = it->second;
  }
  if (!entry) return NotFound(id);
  if (access == Access::kUnary && entry->stream_bound) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "episode %s is driven by a StreamEpisode stream; send its observations on that stream",
        entry->id));
  }
  if (!entry->mu.TryLock()) {
    return absl::AbortedError(absl::StrFormat(
        "another request on episode %s is in progress; one client drives an episode at a time",
        entry->id));
  }
  Lease lease(std::move(entry));
  Entry& e = *lease.entry_;
  // Closed between the lookup and the lock: report what happened to it.
  if (e.closed) return NotFound(id);
  absl::Time now = clock_->Now();
  if (IsIdle(e, now)) {
    absl::Time expired_at =
        absl::FromUnixNanos(e.last_used_ns.load(std::memory_order_relaxed)) + options_.idle_timeout;
    RemoveLocked(e, EndReason::kExpired, expired_at);
    return NotFound(id);
  }
  e.last_used_ns.store(absl::ToUnixNanos(now), std::memory_order_relaxed);
  return lease;
}

std::unique_ptr<aor::Episode> EpisodeStore::Close(Lease lease, EndReason reason) {
  Entry& e = *lease.entry_;
  RemoveLocked(e, reason, clock_->Now());
  return std::move(e.episode);
}

void EpisodeStore::RemoveLocked(Entry& entry, EndReason reason, absl::Time at) {
  if (entry.closed) return;
  entry.closed = true;
  {
    Shard& shard = ShardFor(entry.id);
    absl::MutexLock lock(&shard.mu);
    shard.entries.erase(entry.id);
    size_t per_shard = std::max<size_t>(1, options_.tombstones / shards_.size());
    while (shard.order.size() >= per_shard) {
      shard.tombstones.erase(shard.order.front());
      shard.order.pop_front();
    }
    if (shard.tombstones.insert_or_assign(entry.id, Shard::Tombstone{reason, at}).second) {
      shard.order.push_back(entry.id);
    }
  }
  count_.fetch_sub(1, std::memory_order_relaxed);
  if (!entry.owner.empty()) {
    absl::MutexLock lock(&owners_->mu);
    auto it = owners_->open.find(entry.owner);
    if (it != owners_->open.end() && --it->second == 0) owners_->open.erase(it);
  }
  if (hooks_.on_end) hooks_.on_end(reason);
}

size_t EpisodeStore::Sweep() {
  absl::Time now = clock_->Now();
  size_t expired = 0;
  for (auto& shard_ptr : shards_) {
    // Collect first: RemoveLocked takes the shard lock itself.
    std::vector<std::shared_ptr<Entry>> idle;
    {
      absl::MutexLock lock(&shard_ptr->mu);
      for (const auto& [id, entry] : shard_ptr->entries) {
        if (IsIdle(*entry, now)) idle.push_back(entry);
      }
    }
    for (auto& entry : idle) {
      // A leased entry is in use right now, so it is not idle after all.
      if (!entry->mu.TryLock()) continue;
      if (!entry->closed && IsIdle(*entry, now)) {
        absl::Time expired_at =
            absl::FromUnixNanos(entry->last_used_ns.load(std::memory_order_relaxed)) +
            options_.idle_timeout;
        RemoveLocked(*entry, EndReason::kExpired, expired_at);
        ++expired;
      }
      entry->mu.Unlock();
    }
  }
  return expired;
}

absl::Status EpisodeStore::NotFound(std::string_view id) const {
  Shard& shard = ShardFor(id);
  absl::MutexLock lock(&shard.mu);
  auto it = shard.tombstones.find(AV(id));
  if (it == shard.tombstones.end()) {
    if (id.substr(kIdPrefix.size(), kInstanceHexDigits) != instance_) {
      return absl::NotFoundError(absl::StrFormat(
          "episode %s was lost with its replica: it was started on another rubid process, which "
          "has stopped or restarted (episode state lives in one replica's memory); start a new "
          "episode",
          Printable(id)));
    }
    return absl::NotFoundError(absl::StrFormat(
        "no episode %s; it was never started on this replica or was evicted", Printable(id)));
  }
  const Shard::Tombstone& t = it->second;
  switch (t.reason) {
    case EndReason::kExpired:
      return absl::NotFoundError(absl::StrFormat("episode %s expired at %s after %g s idle", id,
                                                 FormatUtc(t.at),
                                                 absl::ToDoubleSeconds(options_.idle_timeout)));
    case EndReason::kStreamClosed:
      return absl::NotFoundError(absl::StrFormat(
          "episode %s was ended at %s when its stream closed", id, FormatUtc(t.at)));
    case EndReason::kEnded:
      break;
  }
  return absl::NotFoundError(absl::StrFormat("episode %s was ended at %s", id, FormatUtc(t.at)));
}

}  // namespace rubi::server
