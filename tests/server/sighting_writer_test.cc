// The writer alone (server/store/sighting_writer.h, a scripted commit): group
// commit, batch limits and failures reaching every waiter. The store backends'
// own suite is tests/server/store_test.cc.
#include "server/store/sighting_writer.h"

#include <string>
#include <vector>

#include "absl/synchronization/blocking_counter.h"
#include "absl/synchronization/notification.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "server/store/records.h"

namespace rubi::server {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using Ids = SightingWriter::Ids;

SightingRecord Row(std::optional<int64_t> person, const std::string& activity, int64_t second) {
  SightingRecord r;
  r.person_id = person;
  r.classroom = "room";
  r.robot = "r1";
  r.camera = "cam";
  r.activity_id = activity;
  r.capture_time = absl::FromUnixSeconds(1700000000 + second);
  r.pipeline = "deep";
  return r;
}

TEST(SightingWriterTest, QueuedSubmissionsShareOneCommitAndGetTheirOwnIds) {
  absl::Notification first_entered, release;
  std::vector<size_t> batch_sizes;
  int64_t next_id = 1;
  SightingWriter writer([&](std::span<const std::vector<SightingRecord>* const> batch) {
    batch_sizes.push_back(batch.size());
    if (batch_sizes.size() == 1) {
      first_entered.Notify();
      release.WaitForNotification();
    }
    std::vector<Ids> out;
    for (const auto* rows : batch) {
      std::vector<int64_t> ids;
      for (size_t i = 0; i < rows->size(); ++i) ids.push_back(next_id++);
      out.push_back(ids);
    }
    return out;
  });
  std::vector<Ids> results(6, absl::UnknownError("not answered"));
  absl::BlockingCounter answered(6);
  writer.Submit({Row(1, "a_1", 0)}, [&](Ids ids) {
    results[0] = ids;
    answered.DecrementCount();
  });
  first_entered.WaitForNotification();
  // These five wait behind the first commit, so they form the second batch.
  for (int i = 1; i < 6; ++i) {
    std::vector<SightingRecord> rows(static_cast<size_t>(i), Row(1, "a_1", i));
    writer.Submit(rows, [&, i](Ids ids) {
      results[i] = ids;
      answered.DecrementCount();
    });
  }
  release.Notify();
  answered.Wait();
  EXPECT_THAT(batch_sizes, ElementsAre(1u, 5u));
  EXPECT_EQ(writer.batches(), 2);
  ASSERT_TRUE(results[0].ok());
  EXPECT_THAT(*results[0], ElementsAre(1));
  // Submission order within the batch: 1 row, 2 rows, ... 5 rows.
  EXPECT_THAT(*results[1], ElementsAre(2));
  EXPECT_THAT(*results[2], ElementsAre(3, 4));
  EXPECT_THAT(*results[3], ElementsAre(5, 6, 7));
  EXPECT_THAT(*results[5], ElementsAre(12, 13, 14, 15, 16));
}

TEST(SightingWriterTest, BatchesStopAtMaxBatchRowsAndEmptyRowsAnswerAtOnce) {
  absl::Notification first_entered, release;
  std::vector<size_t> batch_rows;
  SightingWriterOptions options;
  options.max_batch_rows = 4;
  SightingWriter writer(
      [&](std::span<const std::vector<SightingRecord>* const> batch) {
        size_t n = 0;
        for (const auto* rows : batch) n += rows->size();
        batch_rows.push_back(n);
        if (batch_rows.size() == 1) {
          first_entered.Notify();
          release.WaitForNotification();
        }
        return std::vector<Ids>(batch.size(), std::vector<int64_t>{});
      },
      options);
  absl::BlockingCounter answered(5);
  auto count = [&](Ids) { answered.DecrementCount(); };
  writer.Submit({Row(1, "a_1", 0)}, count);
  first_entered.WaitForNotification();
  // 3 + 1 fit in one batch of 4; the next 3 start a new one; 6 rows alone
  // exceed the limit and form their own batch.
  writer.Submit(std::vector<SightingRecord>(3, Row(1, "a_1", 1)), count);
  writer.Submit(std::vector<SightingRecord>(1, Row(1, "a_1", 1)), count);
  writer.Submit(std::vector<SightingRecord>(3, Row(1, "a_1", 1)), count);
  writer.Submit(std::vector<SightingRecord>(6, Row(1, "a_1", 1)), count);
  bool empty_answered = false;
  writer.Submit({}, [&](Ids ids) { empty_answered = ids.ok() && ids->empty(); });
  EXPECT_TRUE(empty_answered);  // on this thread, before any commit
  release.Notify();
  answered.Wait();
  EXPECT_THAT(batch_rows, ElementsAre(1u, 4u, 3u, 6u));
}

TEST(SightingWriterTest, AFailedCommitReachesEveryWaiterOfItsBatch) {
  absl::Notification first_entered, release;
  int calls = 0;
  SightingWriter writer([&](std::span<const std::vector<SightingRecord>* const> batch) {
    ++calls;
    if (calls == 1) {
      first_entered.Notify();
      release.WaitForNotification();
      return std::vector<Ids>(batch.size(), std::vector<int64_t>{7});
    }
    return std::vector<Ids>(batch.size(), absl::InternalError("disk full"));
  });
  std::vector<Ids> results(4, absl::UnknownError("not answered"));
  absl::BlockingCounter answered(4);
  for (int i = 0; i < 4; ++i) {
    writer.Submit({Row(1, "a_1", i)}, [&, i](Ids ids) {
      results[i] = ids;
      answered.DecrementCount();
    });
    if (i == 0) first_entered.WaitForNotification();
  }
  release.Notify();
  answered.Wait();
  EXPECT_TRUE(results[0].ok());
  for (int i = 1; i < 4; ++i) {
    EXPECT_EQ(results[i].status().code(), absl::StatusCode::kInternal) << i;
    EXPECT_THAT(results[i].status().message(), HasSubstr("disk full"));
  }
  EXPECT_EQ(calls, 2);
}

// A submission whose admit refuses right before the transaction completes
// with that status and is not written; the others of its batch are.
TEST(SightingWriterTest, AdmitRefusalSkipsTheRowsAndAnswersWithItsStatus) {
  absl::Notification first_entered, release;
  std::vector<size_t> rows_written;
  SightingWriter writer([&](std::span<const std::vector<SightingRecord>* const> batch) {
    if (rows_written.empty()) {
      first_entered.Notify();
      release.WaitForNotification();
    }
    std::vector<Ids> out;
    size_t n = 0;
    for (const auto* rows : batch) {
      n += rows->size();
      out.push_back(std::vector<int64_t>(rows->size(), 7));
    }
    rows_written.push_back(n);
    return out;
  });
  absl::BlockingCounter answered(3);
  writer.Submit({Row(1, "a_1", 0)}, [&](Ids) { answered.DecrementCount(); });
  first_entered.WaitForNotification();
  Ids refused = std::vector<int64_t>(), admitted = absl::UnknownError("not answered");
  absl::Time asked_with = absl::InfinitePast();
  writer.Submit(
      {Row(1, "a_1", 1), Row(2, "a_1", 1)},
      [&](Ids ids) {
        refused = std::move(ids);
        answered.DecrementCount();
      },
      [&](absl::Time answer_by) {
        asked_with = answer_by;
        return absl::DeadlineExceededError("too late");
      });
  writer.Submit(
      {Row(3, "a_1", 2)},
      [&](Ids ids) {
        admitted = std::move(ids);
        answered.DecrementCount();
      },
      [](absl::Time) { return absl::OkStatus(); });
  const absl::Time before_release = absl::Now();
  release.Notify();
  answered.Wait();
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kDeadlineExceeded);
  EXPECT_THAT(refused.status().message(), HasSubstr("too late"));
  EXPECT_GE(asked_with, before_release) << "admit is asked right before the transaction";
  ASSERT_TRUE(admitted.ok()) << admitted.status();
  EXPECT_THAT(*admitted, ElementsAre(7));
  EXPECT_THAT(rows_written, ElementsAre(1u, 1u)) << "the refused submission's 2 rows were written";
}

}  // namespace
}  // namespace rubi::server
