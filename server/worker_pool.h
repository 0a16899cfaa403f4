// WorkerPool: a fixed set of threads running submitted tasks. rubid runs
// face analysis and enrolment here rather than on gRPC's callback threads,
// which must never block for long.
//
// Scheduling (server/fair_queue.h): tasks are queued per client key and
// served round robin, each active client running at most its share of the
// threads, so one client's flood of big frames does not delay another's
// small frame by more than about one frame's analysis. Submit queues under
// the pool's own key (""), which is one more client: enrolment and store
// queries submitted that way run FIFO among themselves.
//
// Bound: TrySubmit refuses (returns false) once `max_queued` tasks wait
// (0: no bound); the caller answers RESOURCE_EXHAUSTED (the frame path:
// limits.frame_queue). Submit never refuses: it is for work whose callers
// are bounded elsewhere (gRPC's concurrent-stream limit).
//
// `on_depth` (optional) is called with the number of waiting tasks whenever
// it changes, under the pool's mutex (keep it to a gauge update). The
// destructor runs the queued tasks, then joins the threads. Thread-safe.
#ifndef RUBI_SERVER_WORKER_POOL_H_
#define RUBI_SERVER_WORKER_POOL_H_

#include <algorithm>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "server/fair_queue.h"

namespace rubi::server {

struct WorkerPoolOptions {
  int threads = 1;
  size_t max_queued = 0;  // TrySubmit's bound; 0: none
  // How long a client keeps its share after its last task finished.
  absl::Duration recent = absl::Seconds(1);
  std::function<void(size_t)> on_depth;
};

class WorkerPool {
 public:
  explicit WorkerPool(int threads) : WorkerPool(Threads(threads)) {}
  explicit WorkerPool(WorkerPoolOptions options)
      : options_(std::move(options)),
        queue_(std::max(1, options_.threads), options_.recent),
        threads_count_(std::max(1, options_.threads)) {
    for (int i = 0; i < threads_count_; ++i) threads_.emplace_back([this] { Loop(); });
  }
  ~WorkerPool() {
    {
      absl::MutexLock lock(&mu_);
      stopping_ = true;
      cv_.SignalAll();
    }
    for (auto& t : threads_) t.join();
  }
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  int size() const { return threads_count_; }
  size_t max_queued() const { return options_.max_queued; }

  void Submit(std::function<void()> task) {
    absl::MutexLock lock(&mu_);
    PushLocked("", std::move(task));
  }

  // Queues `task` under `client`; false (and `task` dropped) when
  // max_queued tasks already wait.
  bool TrySubmit(const std::string& client, std::function<void()> task) {
    absl::MutexLock lock(&mu_);
    if (options_.max_queued > 0 && queue_.size() >= options_.max_queued) return false;
    PushLocked(client, std::move(task));
    return true;
  }

  // Tasks waiting (not running).
  size_t queued() const {
    absl::MutexLock lock(&mu_);
    return queue_.size();
  }

 private:
  static WorkerPoolOptions Threads(int threads) {
    WorkerPoolOptions o;
    o.threads = threads;
    return o;
  }
  void PushLocked(const std::string& client, std::function<void()> task)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    queue_.Push(client, std::move(task));
    if (options_.on_depth) options_.on_depth(queue_.size());
    cv_.Signal();
  }

  void Loop() {
    std::string client;
    bool ran = false;
    while (true) {
      std::function<void()> task;
      {
        absl::MutexLock lock(&mu_);
        if (ran) {
          queue_.Done(client, absl::Now());
          // A finished task may free a share for a waiting client.
          if (!queue_.empty()) cv_.Signal();
        }
        while (true) {
          auto next = queue_.Pop(absl::Now(), stopping_);
          if (next) {
            client = std::move(next->first);
            task = std::move(next->second);
            if (options_.on_depth) options_.on_depth(queue_.size());
            break;
          }
          if (stopping_ && queue_.empty()) return;  // stopping and drained
          // Shares also change with time (a client stops being recent), so
          // a capped waiter looks again now and then.
          cv_.WaitWithTimeout(&mu_, absl::Milliseconds(100));
        }
      }
      task();
      ran = true;
    }
  }

  const WorkerPoolOptions options_;
  mutable absl::Mutex mu_;
  absl::CondVar cv_;
  FairQueue<std::function<void()>> queue_ ABSL_GUARDED_BY(mu_);
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  const int threads_count_;
  std::vector<std::thread> threads_;
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_WORKER_POOL_H_
