#include "loadtest/loadgen_schedule.h"

#include <cmath>
#include <memory>

namespace rubi::loadgen {

ArrivalSchedule::ArrivalSchedule(Arrivals kind, double rate_per_second, uint64_t seed,
                                 std::chrono::nanoseconds phase)
    : kind_(kind), rate_(rate_per_second), phase_(phase), rng_(seed) {}

std::chrono::nanoseconds ArrivalSchedule::Next() {
  double seconds = 0.0;
  if (kind_ == Arrivals::kFixed) {
    seconds = static_cast<double>(index_) / rate_;
  } else {
    // The first arrival is at the start too, so both kinds begin at once.
    if (index_ > 0) {
      std::uniform_real_distribution<double> u(0.0, 1.0);
      poisson_seconds_ += -std::log1p(-u(rng_)) / rate_;
    }
    seconds = poisson_seconds_;
  }
  ++index_;
  return phase_ + std::chrono::nanoseconds(static_cast<int64_t>(std::llround(seconds * 1e9)));
}

EventLoop::EventLoop(TimePoint stop) : stop_(stop) {}

bool EventLoop::Post(TimePoint when, std::function<void()> fn) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (finished_ || when >= stop_) return false;
    events_.push(Event{when, next_seq_++, std::move(fn)});
  }
  cv_.notify_one();
  return true;
}

void EventLoop::Run() {
  std::unique_lock<std::mutex> lock(mu_);
  while (true) {
    if (events_.empty()) {
      // Asynchronous completions may still post events due before stop.
      if (SteadyClock::now() >= stop_) break;
      cv_.wait_until(lock, stop_);
      continue;
    }
    const TimePoint when = events_.top().when;
    if (SteadyClock::now() < when) {
      cv_.wait_until(lock, when);  // a new, earlier event wakes us too
      continue;
    }
    std::function<void()> fn = std::move(const_cast<Event&>(events_.top()).fn);
    events_.pop();
    lock.unlock();
    fn();
    lock.lock();
  }
  finished_ = true;
}

namespace {

struct Source {
  EventLoop* loop;
  TimePoint start;
  ArrivalSchedule schedule;
  std::function<void(TimePoint)> fire;
};

void PostNext(std::shared_ptr<Source> source) {
  const TimePoint when = source->start + source->schedule.Next();
  source->loop->Post(when, [source, when] {
    PostNext(source);
    source->fire(when);
  });
}

}  // namespace

void StartSource(EventLoop* loop, TimePoint start, ArrivalSchedule schedule,
                 std::function<void(TimePoint scheduled)> fire) {
  PostNext(std::make_shared<Source>(Source{loop, start, std::move(schedule), std::move(fire)}));
}

}  // namespace rubi::loadgen
