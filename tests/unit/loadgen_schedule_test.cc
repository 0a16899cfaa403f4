// rubi-loadgen's open-loop scheduler: arrival times come from the start time
// alone, however slowly the requests they trigger complete.
#include "loadtest/loadgen_schedule.h"

#include <gtest/gtest.h>

#include <thread>
#include <vector>

namespace rubi::loadgen {
namespace {

using std::chrono::milliseconds;
using std::chrono::nanoseconds;

TEST(LoadgenSchedule, FixedRateIsKOverRatePlusPhase) {
  ArrivalSchedule s(Arrivals::kFixed, 3.0, /*seed=*/7, milliseconds(10));
  // 1/3 s = 333,333,333.3 ns: each offset is rounded from k / rate, so no drift builds up.
  EXPECT_EQ(s.Next(), nanoseconds(10'000'000));
  EXPECT_EQ(s.Next(), nanoseconds(343'333'333));
  EXPECT_EQ(s.Next(), nanoseconds(676'666'667));
  for (int k = 3; k < 3000; ++k) s.Next();
  EXPECT_EQ(s.Next(), nanoseconds(1'000'010'000'000));  // k = 3000: exactly 1000 s + phase
}

TEST(LoadgenSchedule, PoissonRepeatsWithItsSeedAndHasTheAskedRate) {
  ArrivalSchedule a(Arrivals::kPoisson, 200.0, 42), b(Arrivals::kPoisson, 200.0, 42),
      c(Arrivals::kPoisson, 200.0, 43);
  EXPECT_EQ(a.Next(), nanoseconds(0));  // starts with the window, like the fixed rate
  b.Next();
  c.Next();
  nanoseconds last(0);
  bool differs = false;
  const int n = 20000;
  for (int i = 1; i < n; ++i) {
    const nanoseconds t = a.Next();
    EXPECT_EQ(t, b.Next());
    differs |= t != c.Next();
    ASSERT_GE(t, last);
    last = t;
  }
  EXPECT_TRUE(differs);
  // Mean gap 1/200 s = 5 ms; over 19,999 exponential gaps the relative standard error is
  // 1/sqrt(19999) = 0.7%, so 3% is > 4 sigma (and the seed is fixed anyway).
  const double mean_gap_ms = std::chrono::duration<double, std::milli>(last).count() / (n - 1);
  EXPECT_NEAR(mean_gap_ms, 5.0, 0.15);
}

TEST(LoadgenSchedule, SlowRequestsDoNotMoveTheSchedule) {
  // 1 ms arrivals for 20 ms, but every "request" blocks the loop for 3 ms - far worse than a
  // slow server, which would not block the loop at all. The loop falls behind, yet every
  // arrival due before the stop still fires, each with its own scheduled time.
  const TimePoint start = SteadyClock::now() + milliseconds(5);
  EventLoop loop(start + milliseconds(20));
  std::vector<TimePoint> scheduled, fired;
  StartSource(&loop, start, ArrivalSchedule(Arrivals::kFixed, 1000.0, 1), [&](TimePoint t) {
    scheduled.push_back(t);
    fired.push_back(SteadyClock::now());
    std::this_thread::sleep_for(milliseconds(3));
  });
  loop.Run();
  ASSERT_EQ(scheduled.size(), 20u);
  for (size_t k = 0; k < scheduled.size(); ++k) {
    EXPECT_EQ(scheduled[k], start + milliseconds(k)) << k;
    EXPECT_GE(fired[k], scheduled[k]) << k;
  }
  // The last arrival went out at least 19 x 3 ms after the first: late, but charged from 19 ms.
  EXPECT_GE(fired.back() - fired.front(), milliseconds(57));
}

TEST(LoadgenSchedule, EventsRunInTimeOrderAndNothingAtOrAfterStop) {
  const TimePoint start = SteadyClock::now();
  EventLoop loop(start + milliseconds(15));
  std::vector<int> order;
  EXPECT_TRUE(loop.Post(start + milliseconds(10), [&] { order.push_back(3); }));
  EXPECT_TRUE(loop.Post(start + milliseconds(2), [&] { order.push_back(1); }));
  EXPECT_TRUE(loop.Post(start + milliseconds(2), [&] { order.push_back(2); }));  // FIFO on ties
  EXPECT_FALSE(loop.Post(start + milliseconds(15), [&] { order.push_back(99); }));
  loop.Run();
  EXPECT_EQ(order, (std::vector<int>{1, 2, 3}));
  EXPECT_GE(SteadyClock::now(), loop.stop());
  // A completion arriving after the window is told so, and can clean up.
  EXPECT_FALSE(loop.Post(start, [&] { order.push_back(100); }));
}

}  // namespace
}  // namespace rubi::loadgen
