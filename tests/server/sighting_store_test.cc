// The store's sighting path (issue 4 item 7): the group-commit writer
// (server/sighting_writer.h) with a scripted commit and with the real
// FaceStore, and the sighting_presence aggregate the RUBIGram reads
// (migration v3, server/presence_query.h) against the raw GROUP BY, by hand
// and after relabels and deletions.
#include <sqlite3.h>

#include <atomic>
#include <filesystem>
#include <map>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/blocking_counter.h"
#include "absl/synchronization/notification.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "server/face_store.h"
#include "server/presence_query.h"
#include "server/sighting_writer.h"
#include "server/sql_util.h"

namespace rubi::server {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using Ids = SightingWriter::Ids;

constexpr int64_t kT0 = 1700000000;

SightingRecord Row(std::optional<int64_t> person, const std::string& activity, int64_t second,
                   const std::string& camera = "cam") {
  SightingRecord r;
  r.person_id = person;
  r.classroom = "room";
  r.robot = "r1";
  r.camera = camera;
  r.activity_id = activity;
  r.capture_time = absl::FromUnixSeconds(kT0 + second);
  r.pipeline = "deep";
  return r;
}

// ---- The writer alone, with a scripted commit.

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

// ---- The real store.

class FaceStoreSightingsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto s = FaceStore::Open(":memory:");
    ASSERT_TRUE(s.ok()) << s.status();
    store_ = *std::move(s);
    for (const char* name : {"ann", "ben", "cat"}) {
      auto p = store_->AddPerson("room", name, "toddler", "deep", {}, absl::Now());
      ASSERT_TRUE(p.ok()) << p.status();
      people_.push_back(p->id);
    }
  }

  // Submits every frame while the connection is held, so the committer
  // cannot start: they are all queued before the first commit runs.
  std::vector<Ids> SubmitHeld(const std::vector<std::vector<SightingRecord>>& frames,
                              int (*hook)(void*) = nullptr, void* hook_arg = nullptr) {
    std::vector<Ids> results(frames.size(), absl::UnknownError("not answered"));
    absl::BlockingCounter answered(static_cast<int>(frames.size()));
    absl::Status st = store_->WithDatabase([&](sqlite3* db) {
      sqlite3_commit_hook(db, hook, hook_arg);
      for (size_t i = 0; i < frames.size(); ++i) {
        store_->AddSightingsAsync(frames[i], [&, i](Ids ids) {
          results[i] = std::move(ids);
          answered.DecrementCount();
        });
      }
      return absl::OkStatus();
    });
    EXPECT_TRUE(st.ok()) << st;
    answered.Wait();
    store_
        ->WithDatabase([](sqlite3* db) {
          sqlite3_commit_hook(db, nullptr, nullptr);
          return absl::OkStatus();
        })
        .IgnoreError();
    return results;
  }

  int64_t Count(const char* sql) {
    int64_t n = -1;
    store_
        ->WithDatabase([&](sqlite3* db) {
          sql::Stmt q(db, sql);
          if (q.Step() == SQLITE_ROW) n = q.ColInt(0);
          return absl::OkStatus();
        })
        .IgnoreError();
    return n;
  }

  std::unique_ptr<FaceStore> store_;
  std::vector<int64_t> people_;
};

int FailCommit(void* calls) {
  ++*static_cast<int*>(calls);
  return 1;  // turns the COMMIT into a ROLLBACK
}

TEST_F(FaceStoreSightingsTest, AFailedCommitFailsTheWholeBatchAndWritesNone) {
  std::vector<std::vector<SightingRecord>> frames;
  for (int i = 0; i < 6; ++i) {
    frames.push_back(
        {Row(people_[i % 3], "a_1", i, "c" + std::to_string(i)), Row(std::nullopt, "a_1", i)});
  }
  int commits = 0;
  std::vector<Ids> results = SubmitHeld(frames, &FailCommit, &commits);
  for (size_t i = 0; i < results.size(); ++i) {
    EXPECT_EQ(results[i].status().code(), absl::StatusCode::kInternal) << i;
    EXPECT_THAT(results[i].status().message(), HasSubstr("none was stored")) << i;
  }
  // Without group commit there would be 6 commits; the first frame may have
  // been taken alone before the rest queued, so 1 or 2.
  EXPECT_GE(commits, 1);
  EXPECT_LE(commits, 2);
  EXPECT_EQ(*store_->CountSightings(), 0);
  EXPECT_EQ(Count("SELECT COUNT(*) FROM sighting_presence"), 0);

  // The store works again once commits succeed.
  auto ids = store_->AddSightings(frames[0]);
  ASSERT_TRUE(ids.ok()) << ids.status();
  EXPECT_EQ(ids->size(), 2u);
  EXPECT_EQ(*store_->CountSightings(), 2);
}

TEST_F(FaceStoreSightingsTest, OneFailingFrameIsRolledBackAloneInItsBatch) {
  std::vector<std::vector<SightingRecord>> frames = {
      {Row(people_[0], "a_1", 1, "ok-1"), Row(people_[1], "a_1", 1, "ok-1")},
      // p_9999 is not enrolled (e.g. deleted while the frame was analysed):
      // its first row inserts, the second breaks the foreign key.
      {Row(people_[2], "a_1", 2, "bad"), Row(9999, "a_1", 2, "bad")},
      {Row(std::nullopt, "a_1", 3, "ok-2")},
  };
  std::vector<Ids> results = SubmitHeld(frames);
  ASSERT_TRUE(results[0].ok()) << results[0].status();
  ASSERT_TRUE(results[2].ok()) << results[2].status();
  EXPECT_EQ(results[1].status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(results[1].status().message(), HasSubstr("p_9999"));
  EXPECT_EQ(*store_->CountSightings(), 3);
  EXPECT_EQ(Count("SELECT COUNT(*) FROM sightings WHERE camera = 'bad'"), 0);
  // Nothing of the failed frame reached the aggregate either.
  EXPECT_EQ(Count("SELECT COUNT(*) FROM sighting_presence"), 2);
  for (const auto& r : {results[0], results[2]}) {
    for (int64_t id : *r) {
      auto s = store_->GetSighting(id);
      ASSERT_TRUE(s.ok()) << s.status();
      EXPECT_NE(s->camera, "bad");
    }
  }
  EXPECT_EQ(store_->GetSighting((*results[0])[0])->camera, "ok-1");
  EXPECT_EQ(store_->GetSighting((*results[2])[0])->camera, "ok-2");
}

TEST_F(FaceStoreSightingsTest, ManyConcurrentWritersEachGetTheirOwnRows) {
  constexpr int kThreads = 8, kCalls = 60;
  std::vector<std::vector<std::pair<std::string, int64_t>>> got(kThreads);
  std::atomic<int> failures{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int c = 0; c < kCalls; ++c) {
        std::vector<SightingRecord> rows;
        for (int k = 0; k < 1 + (c % 3); ++k) {
          rows.push_back(Row(people_[(t + k) % 3], absl::StrCat("a_", c % 5 + 1), c,
                             absl::StrCat("t", t, "-c", c, "-k", k)));
        }
        auto ids = store_->AddSightings(rows);
        if (!ids.ok() || ids->size() != rows.size()) {
          ++failures;
          continue;
        }
        for (size_t k = 0; k < rows.size(); ++k) got[t].emplace_back(rows[k].camera, (*ids)[k]);
      }
    });
  }
  for (auto& th : threads) th.join();
  EXPECT_EQ(failures.load(), 0);
  std::set<int64_t> all_ids;
  size_t total = 0;
  for (const auto& per_thread : got) {
    for (const auto& [camera, id] : per_thread) {
      all_ids.insert(id);
      ++total;
      auto s = store_->GetSighting(id);
      ASSERT_TRUE(s.ok()) << s.status();
      EXPECT_EQ(s->camera, camera);  // the waiter got the ids of its own rows
    }
  }
  // 60 calls of 1, 2, 3 rows in turn = 120 rows per thread.
  EXPECT_EQ(total, size_t{kThreads} * 120);
  EXPECT_EQ(all_ids.size(), total);
  EXPECT_EQ(*store_->CountSightings(), static_cast<int64_t>(total));
  EXPECT_LE(store_->sighting_batches(), kThreads * kCalls);
}

TEST(FaceStoreDurabilityTest, AcknowledgedSightingsSurviveReopening) {
  const auto dir =
      std::filesystem::temp_directory_path() /
      absl::StrCat("rubi-sighting-store-", getpid(), "-", absl::ToUnixNanos(absl::Now()));
  const std::string path = (dir / "rubi.db").string();
  std::vector<int64_t> ids;
  {
    auto store = FaceStore::Open(path);
    ASSERT_TRUE(store.ok()) << store.status();
    auto p = (*store)->AddPerson("room", "ann", "toddler", "deep", {}, absl::Now());
    ASSERT_TRUE(p.ok());
    std::vector<std::thread> threads;
    std::vector<Ids> results(4, absl::UnknownError("unset"));
    for (int t = 0; t < 4; ++t) {
      threads.emplace_back([&, t] {
        results[t] = (*store)->AddSightings({Row(p->id, "a_1", t), Row(std::nullopt, "a_1", t)});
      });
    }
    for (auto& th : threads) th.join();
    for (const auto& r : results) {
      ASSERT_TRUE(r.ok()) << r.status();
      ids.insert(ids.end(), r->begin(), r->end());
    }
  }
  auto store = FaceStore::Open(path);
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_EQ(*(*store)->CountSightings(), 8);
  for (int64_t id : ids) EXPECT_TRUE((*store)->GetSighting(id).ok()) << id;
  std::filesystem::remove_all(dir);
}

// ---- The presence aggregate.

// Cells (activity row, person column) seen, from `source`.
std::set<std::pair<size_t, size_t>> Cells(FaceStore* store, const std::vector<int64_t>& people,
                                          int activities, int64_t lo, int64_t hi,
                                          PresenceSource source) {
  std::vector<std::string> names;
  absl::flat_hash_map<int64_t, size_t> columns;
  for (int64_t p : people) {
    columns[p] = names.size();
    names.push_back(PersonIdString(p));
  }
  auto table = analytics::PresenceTable::Create(names);
  EXPECT_TRUE(table.ok());
  absl::flat_hash_map<std::string, size_t> rows;
  for (int a = 1; a <= activities; ++a) rows[absl::StrCat("a_", a)] = *table->AddInterval(60);
  absl::Status st = store->WithDatabase([&](sqlite3* db) {
    return MarkPresence(db, "room", lo, hi, rows, columns, &*table, source);
  });
  EXPECT_TRUE(st.ok()) << st;
  std::set<std::pair<size_t, size_t>> out;
  for (size_t r = 0; r < table->num_intervals(); ++r) {
    for (size_t p = 0; p < table->num_people(); ++p) {
      if (table->Seen(r, p)) out.insert({r, p});
    }
  }
  return out;
}

int64_t Us(int64_t second) { return (kT0 + second) * 1000000; }

TEST_F(FaceStoreSightingsTest, PresenceByHandIncludingRangesThatClipAnActivity) {
  // a_1: ann at 10 s and 20 s, ben at 30 s, an unknown face at 15 s;
  // a_2: cat at 50 s; a frame without activity: ann at 12 s.
  ASSERT_TRUE(store_
                  ->AddSightings({Row(people_[0], "a_1", 10), Row(people_[0], "a_1", 20),
                                  Row(people_[1], "a_1", 30), Row(std::nullopt, "a_1", 15),
                                  Row(people_[2], "a_2", 50), Row(people_[0], "", 12)})
                  .ok());
  using Set = std::set<std::pair<size_t, size_t>>;
  const int64_t inf = int64_t{1} << 62;
  struct Case {
    int64_t lo, hi;
    Set want;
  };
  for (const Case& c : {
           Case{-inf, inf, Set{{0, 0}, {0, 1}, {1, 2}}},
           Case{Us(15), Us(25), Set{{0, 0}}},       // ann's 20 s only (a probe)
           Case{Us(21), Us(29), Set{}},             // between everyone's sightings
           Case{Us(20), Us(30), Set{{0, 0}}},       // from is inclusive, to exclusive
           Case{Us(11), Us(20), Set{}},             // ann's 12 s has no activity
           Case{Us(25), inf, Set{{0, 1}, {1, 2}}},  // ben and cat
           Case{-inf, Us(10), Set{}},               // nothing before 10 s
       }) {
    EXPECT_EQ(Cells(store_.get(), people_, 2, c.lo, c.hi, PresenceSource::kAggregate), c.want)
        << c.lo << " " << c.hi;
    EXPECT_EQ(Cells(store_.get(), people_, 2, c.lo, c.hi, PresenceSource::kSightings), c.want)
        << c.lo << " " << c.hi;
  }
}

// The aggregate must equal a GROUP BY of the sightings at all times.
std::vector<std::tuple<std::string, int64_t, int64_t, int64_t, int64_t>> Aggregate(FaceStore* store,
                                                                                   bool recompute) {
  std::vector<std::tuple<std::string, int64_t, int64_t, int64_t, int64_t>> out;
  const char* sql =
      recompute ? "SELECT activity_id, person_id, COUNT(*), MIN(capture_time), MAX(capture_time) "
                  "FROM sightings WHERE person_id IS NOT NULL AND activity_id != '' "
                  "GROUP BY classroom, activity_id, person_id ORDER BY 1, 2"
                : "SELECT activity_id, person_id, sightings, first_time, last_time "
                  "FROM sighting_presence ORDER BY 1, 2";
  store
      ->WithDatabase([&](sqlite3* db) {
        sql::Stmt q(db, sql);
        while (q.Step() == SQLITE_ROW) {
          out.emplace_back(q.ColText(0), q.ColInt(1), q.ColInt(2), q.ColInt(3), q.ColInt(4));
        }
        return absl::OkStatus();
      })
      .IgnoreError();
  return out;
}

TEST_F(FaceStoreSightingsTest, FastPresenceEqualsTheScanAfterRelabelAndDelete) {
  std::mt19937 rng(7);
  constexpr int kActivities = 6;
  std::vector<int64_t> ids;
  for (int i = 0; i < 300; ++i) {
    const int who = static_cast<int>(rng() % 4);                  // 3 = unknown
    const int act = static_cast<int>(rng() % (kActivities + 1));  // 0 = none
    auto added = store_->AddSightings(
        {Row(who == 3 ? std::nullopt : std::optional<int64_t>(people_[who]),
             act == 0 ? "" : absl::StrCat("a_", act), act * 100 + static_cast<int>(rng() % 100))});
    ASSERT_TRUE(added.ok()) << added.status();
    ids.push_back((*added)[0]);
  }
  auto check = [&](const char* when) {
    EXPECT_EQ(Aggregate(store_.get(), false), Aggregate(store_.get(), true)) << when;
    for (int64_t lo : {-1, 150, 230, 399, 555}) {
      for (int64_t hi : {160, 250, 420, 700}) {
        const int64_t l = lo < 0 ? -(int64_t{1} << 62) : Us(lo);
        EXPECT_EQ(Cells(store_.get(), people_, kActivities, l, Us(hi), PresenceSource::kAggregate),
                  Cells(store_.get(), people_, kActivities, l, Us(hi), PresenceSource::kSightings))
            << when << " [" << lo << ", " << hi << ")";
      }
    }
  };
  check("after inserts");
  // Relabels: known -> other known, known -> unknown, unknown -> known.
  for (size_t i = 0; i < ids.size(); i += 3) {
    const int choice = static_cast<int>(rng() % 4);
    auto r = store_->Relabel(ids[i],
                             choice == 3 ? std::nullopt : std::optional<int64_t>(people_[choice]));
    ASSERT_TRUE(r.ok()) << r.status();
  }
  check("after relabels");
  auto deleted = store_->DeletePerson(people_[1]);
  ASSERT_TRUE(deleted.ok()) << deleted.status();
  EXPECT_GT(deleted->sightings, 0);
  check("after deleting ben");
  EXPECT_EQ(
      Count(absl::StrCat("SELECT COUNT(*) FROM sighting_presence WHERE person_id = ", people_[1])
                .c_str()),
      0);
}

TEST(FaceStoreMigrationTest, VersionThreeBackfillsThePresenceOfExistingSightings) {
  const auto dir =
      std::filesystem::temp_directory_path() /
      absl::StrCat("rubi-presence-mig-", getpid(), "-", absl::ToUnixNanos(absl::Now()));
  const std::string path = (dir / "rubi.db").string();
  {
    auto store = FaceStore::Open(path);
    ASSERT_TRUE(store.ok()) << store.status();
    auto p = (*store)->AddPerson("room", "ann", "toddler", "deep", {}, absl::Now());
    ASSERT_TRUE(p.ok());
    // Make the file a version-2 store holding sightings the triggers never saw.
    absl::Status st = (*store)->WithDatabase([&](sqlite3* db) {
      // (and without v4's unknown_faces, which the reopen then adds again).
      for (const char* sql :
           {"DROP TRIGGER unknown_faces_named", "DROP TABLE unknown_faces",
            "DELETE FROM schema_migrations WHERE version = 4",
            "DROP TRIGGER sighting_presence_insert", "DROP TRIGGER sighting_presence_delete",
            "DROP TRIGGER sighting_presence_update", "DROP TABLE sighting_presence",
            "DELETE FROM schema_migrations WHERE version = 3"}) {
        if (sqlite3_exec(db, sql, nullptr, nullptr, nullptr) != SQLITE_OK) {
          return absl::InternalError(sqlite3_errmsg(db));
        }
      }
      return absl::OkStatus();
    });
    ASSERT_TRUE(st.ok()) << st;
    ASSERT_TRUE((*store)
                    ->AddSightings({Row(p->id, "a_1", 5), Row(p->id, "a_1", 9),
                                    Row(std::nullopt, "a_1", 7), Row(p->id, "", 1)})
                    .ok());
  }
  auto store = FaceStore::Open(path);
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_EQ((*store)->schema_version(), 4);
  EXPECT_EQ(FaceStore::latest_schema_version(), 4);
  auto rows = Aggregate(store->get(), false);
  ASSERT_EQ(rows.size(), 1u);
  EXPECT_EQ(rows[0], std::make_tuple(std::string("a_1"), int64_t{1}, int64_t{2}, Us(5), Us(9)));
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace rubi::server
