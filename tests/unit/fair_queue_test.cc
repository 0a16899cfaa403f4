// server/fair_queue.h step by step (no threads, no clock): round robin over
// clients, the worker share of active clients, a recently active client
// keeping its share, a lone client getting every worker, and draining at
// shutdown ignoring shares.
#include "server/fair_queue.h"

#include <string>
#include <vector>

#include "gtest/gtest.h"

namespace rubi::server {
namespace {

const absl::Time kT0 = absl::FromUnixSeconds(1767225600);
const absl::Duration kRecent = absl::Seconds(1);

// Pops until nothing is handed out; returns "client:item" in order.
std::vector<std::string> PopAll(FairQueue<int>& q, absl::Time now, bool ignore_share = false) {
  std::vector<std::string> out;
  while (auto next = q.Pop(now, ignore_share)) {
    out.push_back(next->first + ":" + std::to_string(next->second));
  }
  return out;
}

TEST(FairQueueTest, RoundRobinAcrossClientsNotFifo) {
  FairQueue<int> q(/*workers=*/64, kRecent);  // shares never bind here
  for (int i = 0; i < 4; ++i) q.Push("big", i);
  q.Push("small", 100);
  q.Push("small", 101);
  // FIFO would hand out big:0..3 before small:100.
  EXPECT_EQ(PopAll(q, kT0), (std::vector<std::string>{"big:0", "small:100", "big:1", "small:101",
                                                      "big:2", "big:3"}));
  EXPECT_TRUE(q.empty());
}

TEST(FairQueueTest, OneClientIsFifo) {
  FairQueue<int> q(2, kRecent);
  for (int i = 0; i < 3; ++i) q.Push("a", i);
  auto first = q.Pop(kT0);
  auto second = q.Pop(kT0);
  ASSERT_TRUE(first && second);
  EXPECT_EQ(first->second, 0);
  EXPECT_EQ(second->second, 1);
  EXPECT_FALSE(q.Pop(kT0)) << "both workers are busy with a's items; a lone client's share is 2";
  q.Done("a", kT0);
  auto third = q.Pop(kT0);
  ASSERT_TRUE(third);
  EXPECT_EQ(third->second, 2);
}

TEST(FairQueueTest, TwoActiveClientsGetOneOfTwoWorkersEach) {
  FairQueue<int> q(2, kRecent);
  for (int i = 0; i < 5; ++i) q.Push("flood", i);
  q.Push("robot", 100);
  auto a = q.Pop(kT0);
  auto b = q.Pop(kT0);
  ASSERT_TRUE(a && b);
  EXPECT_EQ(a->first, "flood");
  EXPECT_EQ(b->first, "robot");
  // flood runs one item (its share of two workers with two clients active):
  // the robot's finished item keeps the robot active for kRecent.
  q.Done("robot", kT0);
  EXPECT_FALSE(q.Pop(kT0 + absl::Milliseconds(100)))
      << "the robot was active 100 ms ago, so its worker stays free for its next frame";
  q.Push("robot", 101);
  auto c = q.Pop(kT0 + absl::Milliseconds(100));
  ASSERT_TRUE(c);
  EXPECT_EQ(c->first, "robot") << "the robot's next frame finds its worker free";
}

TEST(FairQueueTest, AClientIdleForLongerThanRecentGivesItsShareBack) {
  FairQueue<int> q(2, kRecent);
  q.Push("robot", 100);
  ASSERT_TRUE(q.Pop(kT0));
  q.Done("robot", kT0);
  for (int i = 0; i < 3; ++i) q.Push("flood", i);
  const absl::Time soon = kT0 + absl::Milliseconds(500);
  ASSERT_TRUE(q.Pop(soon));
  EXPECT_FALSE(q.Pop(soon)) << "the robot is still recent: flood keeps to one worker";
  const absl::Time later = kT0 + absl::Seconds(2);
  EXPECT_EQ(q.Share(later), 2);
  EXPECT_TRUE(q.Pop(later)) << "the robot went quiet: flood gets both workers";
}

TEST(FairQueueTest, SharesSplitMoreWorkers) {
  FairQueue<int> q(4, kRecent);
  for (int i = 0; i < 4; ++i) q.Push("a", i);
  for (int i = 0; i < 4; ++i) q.Push("b", 10 + i);
  EXPECT_EQ(q.Share(kT0), 2);
  EXPECT_EQ(PopAll(q, kT0), (std::vector<std::string>{"a:0", "b:10", "a:1", "b:11"}));
  EXPECT_EQ(q.size(), 4u);
}

TEST(FairQueueTest, DrainIgnoresShares) {
  FairQueue<int> q(1, kRecent);
  q.Push("a", 1);
  q.Push("b", 2);
  q.Push("a", 3);
  // One worker, two clients: a share never drops below one item each.
  EXPECT_EQ(PopAll(q, kT0), (std::vector<std::string>{"a:1", "b:2"}));
  EXPECT_FALSE(q.Pop(kT0)) << "a is at its share";
  EXPECT_EQ(PopAll(q, kT0, /*ignore_share=*/true), (std::vector<std::string>{"a:3"}));
}

}  // namespace
}  // namespace rubi::server
