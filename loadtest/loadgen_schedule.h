// The open-loop half of rubi-loadgen: when requests are due, computed from
// the start time alone, and a timer loop that fires them.
//
// ArrivalSchedule yields the k-th arrival's offset from the start: fixed rate
// (k / rate, computed from k so no rounding drifts) or Poisson (cumulative
// exponential gaps from a seeded generator, so a seed repeats a run). It
// never looks at a response: a slow server cannot slow the schedule, which
// is what avoids coordinated omission - latency is measured from the
// scheduled time, so a request that the generator had to send late (because
// the server held it up) is charged the whole wait.
//
// EventLoop runs closures at their times on one thread (the caller of Run).
// An event due before `stop` always runs, late if the loop is behind; an
// event at or after `stop` is refused by Post (false), as is anything posted
// after Run has returned, so the poster can clean up instead. Run returns
// once the clock has passed `stop` and no event due before it is left.
// Closures must not block for long: they start asynchronous calls.
#ifndef RUBI_LOADTEST_LOADGEN_SCHEDULE_H_
#define RUBI_LOADTEST_LOADGEN_SCHEDULE_H_

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <queue>
#include <random>
#include <vector>

namespace rubi::loadgen {

using SteadyClock = std::chrono::steady_clock;
using TimePoint = SteadyClock::time_point;

enum class Arrivals { kFixed, kPoisson };

class ArrivalSchedule {
 public:
  // rate_per_second > 0. `phase` shifts every arrival (staggers sources).
  ArrivalSchedule(Arrivals kind, double rate_per_second, uint64_t seed,
                  std::chrono::nanoseconds phase = std::chrono::nanoseconds(0));

  // Offset of the next arrival from the start; non-decreasing.
  std::chrono::nanoseconds Next();

 private:
  Arrivals kind_;
  double rate_;
  std::chrono::nanoseconds phase_;
  std::mt19937_64 rng_;
  uint64_t index_ = 0;
  double poisson_seconds_ = 0.0;
};

class EventLoop {
 public:
  explicit EventLoop(TimePoint stop);

  bool Post(TimePoint when, std::function<void()> fn);
  void Run();
  TimePoint stop() const { return stop_; }

 private:
  struct Event {
    TimePoint when;
    uint64_t seq;  // FIFO among equal times
    std::function<void()> fn;
    bool operator>(const Event& o) const { return when != o.when ? when > o.when : seq > o.seq; }
  };

  const TimePoint stop_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::priority_queue<Event, std::vector<Event>, std::greater<Event>> events_;
  uint64_t next_seq_ = 0;
  bool finished_ = false;
};

// Posts `fire(scheduled_time)` at start + schedule.Next(), again and again,
// until the next arrival is at or after the loop's stop. The next arrival is
// posted before `fire` runs, from the schedule alone.
void StartSource(EventLoop* loop, TimePoint start, ArrivalSchedule schedule,
                 std::function<void(TimePoint scheduled)> fire);

}  // namespace rubi::loadgen

#endif  // RUBI_LOADTEST_LOADGEN_SCHEDULE_H_
