// FairQueue: the scheduling policy of a WorkerPool (server/worker_pool.h),
// with no threads in it so it can be tested step by step.
//
// Items are queued per client key (a credential name, or a connection's peer
// address: server/client_key.h) and handed out round robin over the clients
// that have something waiting, so one client's burst of big frames queues
// behind itself, not in front of everybody else.
//
// Worker share: with `workers` threads and N active clients, a client runs at
// most max(1, workers / N) items at a time. A client is active while it has
// an item queued or running, and for `recent` after its last item finished,
// so a robot sending a frame every 100 ms keeps its share between frames:
// its next frame finds a free worker instead of waiting behind another
// client's big frame (scheduling is not preemptive; a frame in analysis
// always finishes). A lone client gets every worker. While every client that
// has work is at its share, Pop answers nothing and a worker stays idle:
// the price of keeping a worker for the others.
//
// Not thread-safe: WorkerPool calls it under its mutex.
#ifndef RUBI_SERVER_FAIR_QUEUE_H_
#define RUBI_SERVER_FAIR_QUEUE_H_

#include <algorithm>
#include <cstddef>
#include <deque>
#include <limits>
#include <optional>
#include <string>
#include <utility>

#include "absl/container/flat_hash_map.h"
#include "absl/time/time.h"

namespace rubi::server {

template <typename T>
class FairQueue {
 public:
  FairQueue(int workers, absl::Duration recent) : workers_(std::max(1, workers)), recent_(recent) {}

  void Push(const std::string& client, T item) {
    Client& c = clients_[client];
    if (c.queued.empty()) ring_.push_back(client);
    c.queued.push_back(std::move(item));
    ++size_;
  }

  // The next item to run and its client, marked running; nullopt when
  // nothing is queued or every client with work is at its share.
  // `ignore_share`: hand out anything (draining at shutdown).
  std::optional<std::pair<std::string, T>> Pop(absl::Time now, bool ignore_share = false) {
    if (ring_.empty()) return std::nullopt;
    const int share = ignore_share ? std::numeric_limits<int>::max() : Share(now);
    for (size_t tries = ring_.size(); tries > 0; --tries) {
      std::string key = std::move(ring_.front());
      ring_.pop_front();
      Client& c = clients_[key];
      if (c.running >= share) {
        ring_.push_back(std::move(key));  // its turn passes; it keeps its place in the ring
        continue;
      }
      T item = std::move(c.queued.front());
      c.queued.pop_front();
      --size_;
      ++c.running;
      if (!c.queued.empty()) ring_.push_back(key);
      return std::make_pair(std::move(key), std::move(item));
    }
    return std::nullopt;
  }

  // The item Pop handed out for `client` finished.
  void Done(const std::string& client, absl::Time now) {
    auto it = clients_.find(client);
    if (it == clients_.end()) return;
    if (it->second.running > 0) --it->second.running;
    it->second.last_done = now;
  }

  size_t size() const { return size_; }
  bool empty() const { return size_ == 0; }
  // Clients with queued items.
  size_t waiting_clients() const { return ring_.size(); }
  // max(1, workers / active clients) at `now`; forgets clients idle for
  // longer than `recent`.
  int Share(absl::Time now) {
    int active = 0;
    for (auto it = clients_.begin(); it != clients_.end();) {
      const Client& c = it->second;
      if (!c.queued.empty() || c.running > 0 || now - c.last_done < recent_) {
        ++active;
        ++it;
      } else {
        clients_.erase(it++);
      }
    }
    return std::max(1, workers_ / std::max(1, active));
  }

 private:
  struct Client {
    std::deque<T> queued;
    int running = 0;
    absl::Time last_done = absl::InfinitePast();
  };

  const int workers_;
  const absl::Duration recent_;
  absl::flat_hash_map<std::string, Client> clients_;
  std::deque<std::string> ring_;  // clients with queued items, in turn order
  size_t size_ = 0;
};

}  // namespace rubi::server

#endif  // RUBI_SERVER_FAIR_QUEUE_H_
