// EpisodeStore with a FakeClock: expiry (lazy and by Sweep), tombstone
// messages, capacity, stream binding, TryLock contention, and concurrent
// inserts.
#include "server/episode_store.h"

#include <set>
#include <thread>

#include "absl/synchronization/mutex.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/unit/test_models.h"

namespace rubi::server {
namespace {

using ::testing::HasSubstr;

std::unique_ptr<aor::Episode> NewEpisode() {
  aor::EpisodeOptions options;
  options.policy = "random";
  options.seed = 1;
  auto ep = aor::Episode::Create(aor::testing::MakeSharedTestModel(), options);
  EXPECT_TRUE(ep.ok()) << ep.status();
  return *std::move(ep);
}

EpisodeStoreOptions Options(size_t capacity = 100) {
  EpisodeStoreOptions o;
  o.idle_timeout = absl::Seconds(60);
  o.capacity = capacity;
  o.tombstones = 1000;
  return o;
}

TEST(EpisodeIdTest, IdsAreWellFormedAndDistinct) {
  std::set<std::string> ids;
  for (int i = 0; i < 1000; ++i) {
    std::string id = NewEpisodeId(NewInstanceId());
    EXPECT_EQ(id.size(), 35u);
    EXPECT_TRUE(IsWellFormedEpisodeId(id)) << id;
    ids.insert(id);
  }
  EXPECT_EQ(ids.size(), 1000u);
  EXPECT_FALSE(IsWellFormedEpisodeId("ep_0123"));
  EXPECT_FALSE(IsWellFormedEpisodeId("ep_0123456789ABCDEF0123456789abcdef"));
  EXPECT_FALSE(IsWellFormedEpisodeId("xx_0123456789abcdef0123456789abcdef"));
  EXPECT_TRUE(IsWellFormedEpisodeId("ep_0123456789abcdef0123456789abcdef"));
}

TEST(EpisodeStoreTest, IdleEpisodeExpiresLazilyWithTimestampedMessage) {
  FakeClock clock;  // 2026-01-01T00:00:00Z
  int expired = 0;
  EpisodeStoreHooks hooks;
  hooks.on_end = [&](EndReason r) { expired += r == EndReason::kExpired; };
  EpisodeStore store(Options(), &clock, hooks);
  auto id = store.Insert(NewEpisode(), Access::kUnary);
  ASSERT_TRUE(id.ok());
  clock.Advance(absl::Seconds(30));
  ASSERT_TRUE(store.Acquire(*id, Access::kUnary).ok());  // refreshes: last use 00:00:30
  clock.Advance(absl::Seconds(59));
  ASSERT_TRUE(store.Acquire(*id, Access::kUnary).ok());  // last use 00:01:29
  clock.Advance(absl::Seconds(60));
  auto lease = store.Acquire(*id, Access::kUnary);
  ASSERT_EQ(lease.status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(lease.status().message(),
            "episode " + *id + " expired at 2026-01-01T00:02:29.000Z after 60 s idle");
  EXPECT_EQ(expired, 1);
  EXPECT_EQ(store.size(), 0u);
  // And again: the tombstone answers, the episode does not come back.
  EXPECT_THAT(store.Acquire(*id, Access::kUnary).status().message(), HasSubstr("expired at"));
}

TEST(EpisodeStoreTest, SweepExpiresOnlyIdleUnaryEpisodes) {
  FakeClock clock;
  EpisodeStore store(Options(), &clock);
  auto idle = store.Insert(NewEpisode(), Access::kUnary);
  auto streamed = store.Insert(NewEpisode(), Access::kStream);
  clock.Advance(absl::Seconds(45));
  auto fresh = store.Insert(NewEpisode(), Access::kUnary);
  clock.Advance(absl::Seconds(15));  // idle: 60 s; fresh: 15 s; stream-bound: exempt
  EXPECT_EQ(store.Sweep(), 1u);
  EXPECT_EQ(store.size(), 2u);
  EXPECT_EQ(store.Acquire(*idle, Access::kUnary).status().message(),
            "episode " + *idle + " expired at 2026-01-01T00:01:00.000Z after 60 s idle");
  EXPECT_TRUE(store.Acquire(*fresh, Access::kUnary).ok());
  clock.Advance(absl::Hours(5));
  store.Sweep();
  EXPECT_TRUE(store.Acquire(*streamed, Access::kStream).ok());
}

TEST(EpisodeStoreTest, EndedAndStreamClosedTombstones) {
  FakeClock clock;
  EpisodeStore store(Options(), &clock);
  auto a = store.Insert(NewEpisode(), Access::kUnary);
  auto b = store.Insert(NewEpisode(), Access::kStream);
  clock.Advance(absl::Milliseconds(1500));
  {
    auto lease = store.Acquire(*a, Access::kUnary);
    ASSERT_TRUE(lease.ok());
    auto ep = store.Close(*std::move(lease), EndReason::kEnded);
    EXPECT_NE(ep, nullptr);
  }
  store.Close(*store.Acquire(*b, Access::kStream), EndReason::kStreamClosed);
  EXPECT_EQ(store.Acquire(*a, Access::kUnary).status().message(),
            "episode " + *a + " was ended at 2026-01-01T00:00:01.500Z");
  auto sb = store.Acquire(*b, Access::kStream).status();
  EXPECT_EQ(sb.code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(sb.message(),
            "episode " + *b + " was ended at 2026-01-01T00:00:01.500Z when its stream closed");
  EXPECT_EQ(store.size(), 0u);
}

TEST(EpisodeStoreTest, UnknownAndMalformedIds) {
  FakeClock clock;
  EpisodeStore store(Options(), &clock);
  // An id of this instance that it never handed out...
  const std::string unknown = "ep_" + store.instance() + "000000000000000000000000";
  auto s = store.Acquire(unknown, Access::kUnary).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(s.message(),
            "no episode " + unknown + "; it was never started on this replica or was evicted");
  // ...and one of another rubid process (a replica that died or restarted).
  EpisodeStore other(Options(), &clock);
  ASSERT_NE(other.instance(), store.instance());
  const std::string lost = *other.Insert(NewEpisode(), Access::kUnary);
  auto l = store.Acquire(lost, Access::kUnary).status();
  EXPECT_EQ(l.code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(l.message(), HasSubstr("episode " + lost + " was lost with its replica"));
  EXPECT_EQ(store.Acquire("", Access::kUnary).status().code(), absl::StatusCode::kInvalidArgument);
  auto bad = store.Acquire("hello", Access::kUnary).status();
  EXPECT_EQ(bad.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.message(), HasSubstr("episode_id \"hello\" is malformed"));
}

TEST(EpisodeStoreTest, TombstonesAreBounded) {
  FakeClock clock;
  EpisodeStoreOptions o = Options();
  o.shards = 1;
  o.tombstones = 2;
  EpisodeStore store(o, &clock);
  std::vector<std::string> ids;
  for (int i = 0; i < 3; ++i) {
    ids.push_back(*store.Insert(NewEpisode(), Access::kUnary));
    store.Close(*store.Acquire(ids.back(), Access::kUnary), EndReason::kEnded);
  }
  // The oldest fell out of the FIFO; the two newest are remembered.
  EXPECT_THAT(store.Acquire(ids[0], Access::kUnary).status().message(),
              HasSubstr("never started on this replica or was evicted"));
  EXPECT_THAT(store.Acquire(ids[1], Access::kUnary).status().message(), HasSubstr("was ended"));
  EXPECT_THAT(store.Acquire(ids[2], Access::kUnary).status().message(), HasSubstr("was ended"));
}

TEST(EpisodeStoreTest, CapacityIsEnforcedAndFreedOnClose) {
  FakeClock clock;
  EpisodeStore store(Options(2), &clock);
  auto a = store.Insert(NewEpisode(), Access::kUnary);
  ASSERT_TRUE(store.Insert(NewEpisode(), Access::kUnary).ok());
  auto full = store.Insert(NewEpisode(), Access::kUnary);
  EXPECT_EQ(full.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_EQ(full.status().message(),
            "rubid holds its maximum of 2 open episodes; end finished episodes or raise "
            "episodes.capacity");
  store.Close(*store.Acquire(*a, Access::kUnary), EndReason::kEnded);
  EXPECT_TRUE(store.Insert(NewEpisode(), Access::kUnary).ok());
  // Expiry frees capacity too.
  clock.Advance(absl::Seconds(61));
  EXPECT_EQ(store.Sweep(), 2u);
  EXPECT_EQ(store.size(), 0u);
}

TEST(EpisodeStoreTest, StreamBoundEpisodeRefusesUnaryAccess) {
  FakeClock clock;
  EpisodeStore store(Options(), &clock);
  auto id = store.Insert(NewEpisode(), Access::kStream);
  auto s = store.Acquire(*id, Access::kUnary).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(s.message(), HasSubstr("is driven by a StreamEpisode stream"));
}

TEST(EpisodeStoreTest, SecondConcurrentRequestIsAbortedNotQueued) {
  FakeClock clock;
  EpisodeStore store(Options(), &clock);
  auto id = store.Insert(NewEpisode(), Access::kUnary);
  auto first = store.Acquire(*id, Access::kUnary);
  ASSERT_TRUE(first.ok());
  absl::Status second;
  std::thread other([&] { second = store.Acquire(*id, Access::kUnary).status(); });
  other.join();
  EXPECT_EQ(second.code(), absl::StatusCode::kAborted);
  EXPECT_THAT(second.message(), HasSubstr("another request on episode " + *id + " is in progress"));
  // Sweep skips the leased episode even when its clock says idle.
  clock.Advance(absl::Seconds(120));
  EXPECT_EQ(store.Sweep(), 0u);
}

TEST(EpisodeStoreTest, ConcurrentInsertsFromSeveralThreads) {
  FakeClock clock;
  std::atomic<int> started{0};
  EpisodeStoreHooks hooks;
  hooks.on_start = [&] { started++; };
  EpisodeStore store(Options(1000), &clock, hooks);
  constexpr int kThreads = 4, kPerThread = 300;  // 1200 > capacity 1000
  std::vector<std::vector<std::string>> ids(kThreads);
  std::vector<int> refused(kThreads, 0);
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < kPerThread; ++i) {
        auto id = store.Insert(NewEpisode(), Access::kUnary);
        if (id.ok()) {
          ids[t].push_back(*id);
        } else {
          EXPECT_EQ(id.status().code(), absl::StatusCode::kResourceExhausted);
          refused[t]++;
        }
      }
    });
  }
  for (auto& th : threads) th.join();
  std::set<std::string> all;
  int total_refused = 0;
  for (int t = 0; t < kThreads; ++t) {
    all.insert(ids[t].begin(), ids[t].end());
    total_refused += refused[t];
  }
  EXPECT_EQ(all.size(), 1000u);
  EXPECT_EQ(total_refused, 200);
  EXPECT_EQ(store.size(), 1000u);
  EXPECT_EQ(started.load(), 1000);
  for (const auto& id : all) EXPECT_TRUE(store.Acquire(id, Access::kUnary).ok());
}

}  // namespace
}  // namespace rubi::server
