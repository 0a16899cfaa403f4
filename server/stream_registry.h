// StreamRegistry: the open bidi streams whose idle timeout rubid enforces
// (StreamEpisode: episodes.idle_timeout_seconds; StreamFrames:
// limits.frame_stream_idle_seconds). RubidServer's reaper thread calls
// Sweep a few times per timeout; each stream decides whether it went too
// long without a message and, if so, ends itself with a status saying so.
//
// Lifetime: a Member is reference counted. gRPC holds the first reference
// and gives it up in OnDone (Remove, then Unref); Sweep holds one while it
// asks a member, so a member that finishes itself from SweepIdle (gRPC may
// run OnDone inline, on the sweeping thread) is deleted only once Sweep
// let go of it. No lock is held while a member runs SweepIdle.
// Thread-safe.
#ifndef RUBI_SERVER_STREAM_REGISTRY_H_
#define RUBI_SERVER_STREAM_REGISTRY_H_

#include <atomic>
#include <cstddef>
#include <string>
#include <vector>

#include "absl/container/flat_hash_set.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "server/client_limits.h"
#include "server/clock.h"
#include "server/metrics.h"

namespace rubi::server {

class StreamRegistry {
 public:
  class Member {
   public:
    virtual ~Member() = default;
    // Ends the stream if it has gone without a message for its timeout.
    virtual void SweepIdle(absl::Time now) = 0;
    void Ref() { refs_.fetch_add(1, std::memory_order_relaxed); }
    void Unref() {
      if (refs_.fetch_sub(1, std::memory_order_acq_rel) == 1) delete this;
    }

   private:
    std::atomic<int> refs_{1};
  };

  void Add(Member* m) {
    absl::MutexLock lock(&mu_);
    members_.insert(m);
  }
  void Remove(Member* m) {
    absl::MutexLock lock(&mu_);
    members_.erase(m);
  }
  size_t size() const {
    absl::MutexLock lock(&mu_);
    return members_.size();
  }

  void Sweep(absl::Time now) {
    std::vector<Member*> held;
    {
      absl::MutexLock lock(&mu_);
      held.reserve(members_.size());
      for (Member* m : members_) {
        m->Ref();
        held.push_back(m);
      }
    }
    for (Member* m : held) {
      m->SweepIdle(now);
      m->Unref();
    }
  }

 private:
  mutable absl::Mutex mu_;
  absl::flat_hash_set<Member*> members_ ABSL_GUARDED_BY(mu_);
};

// What a stream reactor needs besides its engine: its client key and the
// stream slot it holds (released in OnDone), where to register for idle
// sweeps, its clock and idle timeout (InfiniteDuration: none).
struct StreamEnv {
  std::string client;
  StreamLimits* limits = nullptr;      // null: no slot held
  StreamRegistry* registry = nullptr;  // null: no idle timeout
  const Clock* clock = SystemClock::Get();
  absl::Duration idle_timeout = absl::InfiniteDuration();
};

// `base` for a new stream of `client`, with one of its stream slots taken;
// RESOURCE_EXHAUSTED (counted in rubi_client_limit_refused_total) when the
// client holds limits.streams_per_client streams already.
inline absl::StatusOr<StreamEnv> OpenStream(const StreamEnv& base, std::string client,
                                            Metrics* metrics) {
  StreamEnv env = base;
  env.client = std::move(client);
  if (env.limits != nullptr) {
    if (absl::Status s = env.limits->Acquire(env.client); !s.ok()) {
      if (metrics != nullptr) metrics->ClientLimitRefused(ClientLimit::kStreams);
      return s;
    }
  }
  return env;
}

}  // namespace rubi::server

#endif  // RUBI_SERVER_STREAM_REGISTRY_H_
