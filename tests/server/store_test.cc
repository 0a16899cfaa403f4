// The store (server/store/store.h), one suite run against both backends: the
// embedded SQLite file and a real PostgreSQL 15 started by the test
// (tests/support/store_backends.h). People and features, group-committed
// sightings (a failing frame rolled back alone, concurrent writers, what was
// acknowledged survives a reopen), the presence aggregate against the raw
// sightings and against a model of what the test wrote (after relabels and
// deletions), activities, the analytics reads, unknown faces, enrolment
// versions, and a schema newer than the binary.
#include "server/store/store.h"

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
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "server/store/sqlite_store.h"
#include "tests/support/process_util.h"
#include "tests/support/store_backends.h"

namespace rubi::server {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::SizeIs;
using Ids = SightingWriter::Ids;

constexpr int64_t kT0 = 1700000000;

absl::Time At(int64_t second) { return absl::FromUnixSeconds(kT0 + second); }
int64_t Us(int64_t second) { return (kT0 + second) * 1000000; }

SightingRecord Row(std::optional<int64_t> person, const std::string& activity, int64_t second,
                   const std::string& camera = "cam") {
  SightingRecord r;
  r.person_id = person;
  r.classroom = "room";
  r.robot = "r1";
  r.camera = camera;
  r.activity_id = activity;
  r.capture_time = At(second);
  r.pipeline = "deep";
  r.expressions = {0.1f, 0.1f, 0.1f, 0.1f, 0.1f, 0.1f, 0.4f};
  return r;
}

analytics::TimeRange Range(int64_t lo_us, int64_t hi_us) {
  const int64_t inf = int64_t{1} << 62;
  analytics::TimeRange r;
  r.from = lo_us <= -inf ? absl::InfinitePast() : absl::FromUnixMicros(lo_us);
  r.to = hi_us >= inf ? absl::InfiniteFuture() : absl::FromUnixMicros(hi_us);
  return r;
}

class StoreTest : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    auto options = testing::FreshStoreOptions(GetParam(), info->name());
    ASSERT_TRUE(options.ok()) << options.status();
    options_ = *options;
    Reopen();
    ASSERT_NE(store_, nullptr);
    for (const char* name : {"ann", "ben", "cat"}) {
      auto p = store_->AddPerson("room", name, "toddler", "deep", {{1.0f, 0.0f}}, At(0));
      ASSERT_TRUE(p.ok()) << p.status();
      people_.push_back(p->id);
    }
  }

  void Reopen() {
    store_.reset();
    auto s = OpenStore(options_);
    ASSERT_TRUE(s.ok()) << s.status();
    store_ = *std::move(s);
  }

  // Submits every frame without waiting, so most share a batch.
  std::vector<Ids> SubmitAll(const std::vector<std::vector<SightingRecord>>& frames) {
    std::vector<Ids> results(frames.size(), absl::UnknownError("not answered"));
    absl::BlockingCounter answered(static_cast<int>(frames.size()));
    for (size_t i = 0; i < frames.size(); ++i) {
      store_->AddSightingsAsync(frames[i], [&, i](Ids ids) {
        results[i] = std::move(ids);
        answered.DecrementCount();
      });
    }
    answered.Wait();
    return results;
  }

  int64_t RawCount(const std::string& sql) {
    auto n = testing::QueryRawInt(options_, sql);
    EXPECT_TRUE(n.ok()) << n.status();
    return n.ok() ? *n : -1;
  }

  // Cells (activity index, person index) seen in [lo, hi) from `source`.
  std::set<std::pair<int, int>> Cells(int64_t lo, int64_t hi, PresenceSource source) {
    auto rows = store_->Presence("room", Range(lo, hi), source);
    EXPECT_TRUE(rows.ok()) << rows.status();
    std::set<std::pair<int, int>> out;
    if (!rows.ok()) return out;
    for (const auto& [activity, person] : *rows) {
      const int a = std::stoi(activity.substr(2));
      int p = -1;
      for (size_t i = 0; i < people_.size(); ++i) {
        if (people_[i] == person) p = static_cast<int>(i);
      }
      out.insert({a, p});
    }
    return out;
  }

  server::StoreOptions options_;
  std::unique_ptr<Store> store_;
  std::vector<int64_t> people_;
};

INSTANTIATE_TEST_SUITE_P(Backends, StoreTest,
                         ::testing::ValuesIn(testing::StoreBackendsUnderTest()),
                         [](const auto& info) { return info.param; });

TEST_P(StoreTest, PeopleFeaturesAndEnrolmentVersions) {
  EXPECT_EQ(store_->backend(), GetParam());
  EXPECT_EQ(store_->Describe().find("password"), std::string::npos);
  auto dup = store_->AddPerson("room", "ann", "toddler", "deep", {}, At(1));
  EXPECT_EQ(dup.status().code(), absl::StatusCode::kAlreadyExists);
  EXPECT_THAT(dup.status().message(), HasSubstr("already enrolled in classroom \"room\""));
  auto other = store_->AddPerson("other", "ann", "adult", "deep", {{0.0f, 1.0f}}, At(1));
  ASSERT_TRUE(other.ok()) << other.status();

  auto more = store_->AddFeatures(people_[0], "deep", {{0.5f, 0.5f}, {0.25f, 0.75f}}, At(2));
  ASSERT_TRUE(more.ok()) << more.status();
  EXPECT_EQ(more->num_features, 3);
  EXPECT_EQ(store_->AddFeatures(9999, "deep", {{1.0f}}, At(2)).status().code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(store_->GetPerson(9999).status().code(), absl::StatusCode::kNotFound);

  auto found = store_->FindPerson("room", "ben");
  ASSERT_TRUE(found.ok() && found->has_value());
  EXPECT_EQ((*found)->id, people_[1]);
  EXPECT_EQ((*found)->enrolled_at, At(0));
  EXPECT_FALSE(store_->FindPerson("room", "zoe")->has_value());

  auto room = store_->ListPeople("room");
  ASSERT_TRUE(room.ok());
  ASSERT_THAT(*room, SizeIs(3));
  EXPECT_EQ((*room)[0].name, "ann");
  EXPECT_THAT(*store_->ListPeople(""), SizeIs(4));
  EXPECT_EQ(*store_->CountPeople(), 4);

  auto features = store_->ClassroomFeatures("room", "deep");
  ASSERT_TRUE(features.ok());
  ASSERT_THAT(*features, SizeIs(5));
  EXPECT_EQ((*features)[1].person_id, people_[0]);
  EXPECT_THAT((*features)[1].feature, ElementsAre(0.5f, 0.5f));
  EXPECT_THAT(*store_->ClassroomFeatures("room", "classic"), SizeIs(0));

  auto before = store_->EnrolmentVersions();
  ASSERT_TRUE(before.ok()) << before.status();
  ASSERT_TRUE(store_->DeletePerson(people_[2]).ok());
  auto after = store_->EnrolmentVersions();
  ASSERT_TRUE(after.ok());
  EXPECT_GT((*after)["room"], (*before)["room"]);
  EXPECT_EQ((*after)["other"], (*before)["other"]);
  EXPECT_EQ(store_->DeletePerson(people_[2]).status().code(), absl::StatusCode::kNotFound);
}

TEST_P(StoreTest, OneFailingFrameIsRolledBackAloneInItsBatch) {
  std::vector<std::vector<SightingRecord>> frames = {
      {Row(people_[0], "a_1", 1, "ok-1"), Row(people_[1], "a_1", 1, "ok-1")},
      // p_9999 is not enrolled (e.g. deleted while the frame was analysed):
      // its first row inserts, the second breaks the foreign key.
      {Row(people_[2], "a_1", 2, "bad"), Row(9999, "a_1", 2, "bad")},
      {Row(std::nullopt, "a_1", 3, "ok-2")},
  };
  std::vector<Ids> results = SubmitAll(frames);
  ASSERT_TRUE(results[0].ok()) << results[0].status();
  ASSERT_TRUE(results[2].ok()) << results[2].status();
  EXPECT_EQ(results[1].status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(results[1].status().message(), HasSubstr("p_9999"));
  EXPECT_EQ(*store_->CountSightings(), 3);
  EXPECT_EQ(RawCount("SELECT COUNT(*) FROM sightings WHERE camera = 'bad'"), 0);
  // Nothing of the failed frame reached the aggregate either.
  auto aggregate = store_->PresenceAggregate("room");
  ASSERT_TRUE(aggregate.ok());
  EXPECT_THAT(*aggregate, SizeIs(2));
  EXPECT_EQ(store_->GetSighting((*results[0])[0])->camera, "ok-1");
  EXPECT_EQ(store_->GetSighting((*results[2])[0])->camera, "ok-2");
  // An unknown face keeps no descriptor in sightings.
  EXPECT_TRUE(store_->GetSighting((*results[2])[0])->feature.empty());
}

// The age estimate is kept for unknown faces only (records.h), NULL otherwise.
TEST_P(StoreTest, AgeEstimateIsStoredWithUnknownSightingsOnly) {
  SightingRecord unknown = Row(std::nullopt, "a_1", 1, "cam");
  unknown.age_years = 34.5f;
  SightingRecord known = Row(people_[0], "a_1", 1, "cam");
  known.age_years = 8.0f;
  SightingRecord unestimated = Row(std::nullopt, "a_1", 1, "cam");
  std::vector<Ids> results = SubmitAll({{unknown, known, unestimated}});
  ASSERT_TRUE(results[0].ok()) << results[0].status();
  ASSERT_THAT(*results[0], SizeIs(3));
  auto a = store_->GetSighting((*results[0])[0]);
  auto b = store_->GetSighting((*results[0])[1]);
  auto c = store_->GetSighting((*results[0])[2]);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  ASSERT_TRUE(a->age_years.has_value());
  EXPECT_FLOAT_EQ(*a->age_years, 34.5f);
  EXPECT_FALSE(b->age_years.has_value());
  EXPECT_FALSE(c->age_years.has_value());
  EXPECT_EQ(RawCount("SELECT COUNT(*) FROM sightings WHERE age_years IS NOT NULL"), 1);
}

TEST_P(StoreTest, ManyConcurrentWritersEachGetTheirOwnRows) {
  constexpr int kThreads = 8, kCalls = 40;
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
  EXPECT_EQ(total, size_t{kThreads} * 79);  // 40 calls of 1, 2, 3 rows in turn
  EXPECT_EQ(all_ids.size(), total);
  EXPECT_EQ(*store_->CountSightings(), static_cast<int64_t>(total));
  EXPECT_LT(store_->sighting_batches(), kThreads * kCalls);  // frames shared transactions
}

TEST_P(StoreTest, AcknowledgedSightingsSurviveReopening) {
  std::vector<int64_t> ids;
  std::vector<std::thread> threads;
  std::vector<Ids> results(4, absl::UnknownError("unset"));
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      results[t] = store_->AddSightings({Row(people_[0], "a_1", t), Row(std::nullopt, "a_1", t)});
    });
  }
  for (auto& th : threads) th.join();
  for (const auto& r : results) {
    ASSERT_TRUE(r.ok()) << r.status();
    ids.insert(ids.end(), r->begin(), r->end());
  }
  Reopen();
  EXPECT_EQ(*store_->CountSightings(), 8);
  for (int64_t id : ids) EXPECT_TRUE(store_->GetSighting(id).ok()) << id;
  EXPECT_GT(store_->schema_version(), 0);
}

TEST_P(StoreTest, PresenceByHandIncludingRangesThatClipAnActivity) {
  // a_1: ann at 10 s and 20 s, ben at 30 s, an unknown face at 15 s;
  // a_2: cat at 50 s; a frame without activity: ann at 12 s.
  ASSERT_TRUE(store_
                  ->AddSightings({Row(people_[0], "a_1", 10), Row(people_[0], "a_1", 20),
                                  Row(people_[1], "a_1", 30), Row(std::nullopt, "a_1", 15),
                                  Row(people_[2], "a_2", 50), Row(people_[0], "", 12)})
                  .ok());
  using Set = std::set<std::pair<int, int>>;
  const int64_t inf = int64_t{1} << 62;
  struct Case {
    int64_t lo, hi;
    Set want;
  };
  for (const Case& c : {
           Case{-inf, inf, Set{{1, 0}, {1, 1}, {2, 2}}},
           Case{Us(15), Us(25), Set{{1, 0}}},       // ann's 20 s only (a probe)
           Case{Us(21), Us(29), Set{}},             // between everyone's sightings
           Case{Us(20), Us(30), Set{{1, 0}}},       // from is inclusive, to exclusive
           Case{Us(11), Us(20), Set{}},             // ann's 12 s has no activity
           Case{Us(25), inf, Set{{1, 1}, {2, 2}}},  // ben and cat
           Case{-inf, Us(10), Set{}},               // nothing before 10 s
       }) {
    EXPECT_EQ(Cells(c.lo, c.hi, PresenceSource::kAggregate), c.want) << c.lo << " " << c.hi;
    EXPECT_EQ(Cells(c.lo, c.hi, PresenceSource::kSightings), c.want) << c.lo << " " << c.hi;
  }
}

// The aggregate must equal what the test wrote, at all times: a model of
// every sighting (person, activity, time) follows the inserts, relabels and
// the deletion, and the expected aggregate is computed from it.
TEST_P(StoreTest, PresenceAggregateIsExactAfterRelabelAndDelete) {
  struct Model {
    std::optional<int64_t> person;
    std::string activity;
    int64_t time_us;
  };
  std::map<int64_t, Model> model;
  std::mt19937 rng(7);
  constexpr int kActivities = 6;
  std::vector<int64_t> ids;
  for (int i = 0; i < 240; ++i) {
    const int who = static_cast<int>(rng() % 4);                  // 3 = unknown
    const int act = static_cast<int>(rng() % (kActivities + 1));  // 0 = none
    const int second = act * 100 + static_cast<int>(rng() % 100);
    const std::optional<int64_t> person =
        who == 3 ? std::nullopt : std::optional<int64_t>(people_[who]);
    const std::string activity = act == 0 ? "" : absl::StrCat("a_", act);
    auto added = store_->AddSightings({Row(person, activity, second)});
    ASSERT_TRUE(added.ok()) << added.status();
    ids.push_back((*added)[0]);
    model[(*added)[0]] = {person, activity, Us(second)};
  }
  auto expected = [&] {
    std::map<std::pair<std::string, int64_t>, PresenceRow> rows;
    for (const auto& [id, m] : model) {
      if (!m.person || m.activity.empty()) continue;
      PresenceRow& r = rows[{m.activity, *m.person}];
      if (r.sightings == 0) {
        r = {m.activity, *m.person, 0, m.time_us, m.time_us};
      }
      ++r.sightings;
      r.first_time = std::min(r.first_time, m.time_us);
      r.last_time = std::max(r.last_time, m.time_us);
    }
    std::vector<PresenceRow> out;
    for (auto& [key, r] : rows) out.push_back(r);
    return out;
  };
  auto check = [&](const char* when) {
    auto aggregate = store_->PresenceAggregate("room");
    ASSERT_TRUE(aggregate.ok()) << aggregate.status();
    EXPECT_EQ(*aggregate, expected()) << when;
    for (int64_t lo : {-1, 150, 230, 399, 555}) {
      for (int64_t hi : {160, 250, 420, 700}) {
        const int64_t l = lo < 0 ? -(int64_t{1} << 62) : Us(lo);
        EXPECT_EQ(Cells(l, Us(hi), PresenceSource::kAggregate),
                  Cells(l, Us(hi), PresenceSource::kSightings))
            << when << " [" << lo << ", " << hi << ")";
      }
    }
  };
  check("after inserts");
  // Relabels: known -> other known, known -> unknown, unknown -> known.
  for (size_t i = 0; i < ids.size(); i += 3) {
    const int choice = static_cast<int>(rng() % 4);
    const std::optional<int64_t> person =
        choice == 3 ? std::nullopt : std::optional<int64_t>(people_[choice]);
    auto r = store_->Relabel(ids[i], person);
    ASSERT_TRUE(r.ok()) << r.status();
    model[ids[i]].person = person;
  }
  check("after relabels");
  auto deleted = store_->DeletePerson(people_[1]);
  ASSERT_TRUE(deleted.ok()) << deleted.status();
  EXPECT_GT(deleted->sightings, 0);
  for (auto it = model.begin(); it != model.end();) {
    it = it->second.person == people_[1] ? model.erase(it) : std::next(it);
  }
  check("after deleting ben");
  EXPECT_EQ(*store_->CountSightings(), static_cast<int64_t>(model.size()));
}

TEST_P(StoreTest, RelabelChecksTheClassroom) {
  auto other = store_->AddPerson("other", "zed", "toddler", "deep", {}, At(0));
  ASSERT_TRUE(other.ok());
  auto ids = store_->AddSightings({Row(people_[0], "a_1", 1)});
  ASSERT_TRUE(ids.ok());
  auto across = store_->Relabel((*ids)[0], other->id);
  EXPECT_EQ(across.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(across.status().message(), HasSubstr("is enrolled in classroom \"other\""));
  EXPECT_EQ(store_->Relabel(424242, std::nullopt).status().code(), absl::StatusCode::kNotFound);
  auto unknown = store_->Relabel((*ids)[0], std::nullopt);
  ASSERT_TRUE(unknown.ok());
  EXPECT_EQ(unknown->previous, people_[0]);
  EXPECT_FALSE(store_->GetSighting((*ids)[0])->person_id.has_value());
}

TEST_P(StoreTest, ActivitiesAndTheSightingsWithoutAnActivityId) {
  analytics::Activity song;
  song.classroom = "room";
  song.robot = "r1";
  song.name = "wheels";
  song.kind = analytics::ActivityKind::kSong;
  song.start = At(100);
  auto started = store_->StartActivity(song);
  ASSERT_TRUE(started.ok()) << started.status();
  EXPECT_EQ(started->id.rfind("a_", 0), 0u);

  analytics::Activity overlap = song;
  overlap.start = At(150);
  EXPECT_FALSE(store_->StartActivity(overlap).ok());
  analytics::Activity nowhere = song;
  nowhere.classroom = "attic";
  auto unknown = store_->StartActivity(nowhere);
  EXPECT_EQ(unknown.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(unknown.status().message(), HasSubstr("'attic' is unknown"));

  // A frame without an activity id joins its robot's open activity.
  auto ids = store_->AddSightings({Row(people_[0], "", 120), Row(people_[1], "", 120)});
  ASSERT_TRUE(ids.ok()) << ids.status();
  EXPECT_EQ(store_->GetSighting((*ids)[0])->activity_id, started->id);
  auto before = store_->AddSightings({Row(people_[0], "", 90)});
  ASSERT_TRUE(before.ok());
  EXPECT_EQ(store_->GetSighting((*before)[0])->activity_id, "");

  auto id = ParseActivityId(started->id);
  ASSERT_TRUE(id.ok());
  auto ended = store_->EndActivity(*id, At(200));
  ASSERT_TRUE(ended.ok()) << ended.status();
  EXPECT_EQ(ended->sightings, 2u);
  EXPECT_EQ(ended->activity.end, At(200));
  EXPECT_EQ(store_->EndActivity(*id, At(300)).status().code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(store_->EndActivity(999, At(300)).status().code(), absl::StatusCode::kNotFound);

  auto listed = store_->ListActivities("room", Range(Us(150), Us(160)), "", true);
  ASSERT_TRUE(listed.ok()) << listed.status();
  ASSERT_THAT(*listed, SizeIs(1));
  EXPECT_EQ((*listed)[0].sightings, 2u);
  EXPECT_THAT(*store_->ListActivities("room", Range(Us(200), Us(300)), "", false), SizeIs(0));
  EXPECT_THAT(*store_->ListActivities("room", Range(Us(0), Us(300)), "other", false), SizeIs(0));
  EXPECT_TRUE(*store_->ClassroomKnown("room", KnownBy::kPeopleOrActivities));
  EXPECT_FALSE(*store_->ClassroomKnown("attic", KnownBy::kAnyRecord));
}

TEST_P(StoreTest, ExpressionCountsAndChannelSamples) {
  std::vector<SightingRecord> rows;
  for (int i = 0; i < 4; ++i) {
    SightingRecord r = Row(people_[i % 3], "a_1", 10 + i);
    r.expressions[3] = i < 3 ? 0.9f : 0.2f;  // joy
    rows.push_back(r);
  }
  SightingRecord other = Row(std::nullopt, "a_2", 40);
  other.expressions[3] = 0.8f;
  rows.push_back(other);
  ASSERT_TRUE(store_->AddSightings(rows).ok());
  auto counts = store_->ExpressionCounts("room", Range(Us(0), Us(100)), 0.5);
  ASSERT_TRUE(counts.ok()) << counts.status();
  std::map<std::string, ActivityExpressionCounts> by_id;
  for (const auto& c : *counts) by_id[c.activity_id] = c;
  ASSERT_EQ(by_id.size(), 2u);
  EXPECT_EQ(by_id["a_1"].faces, 4u);
  EXPECT_EQ(by_id["a_1"].above[3], 3u);
  EXPECT_EQ(by_id["a_1"].above[0], 0u);
  EXPECT_EQ(by_id["a_2"].above[3], 1u);
  auto clipped = store_->ExpressionCounts("room", Range(Us(11), Us(13)), 0.5);
  ASSERT_TRUE(clipped.ok());
  ASSERT_THAT(*clipped, SizeIs(1));
  EXPECT_EQ((*clipped)[0].faces, 2u);

  auto samples =
      store_->ChannelSamples("room", "a_1", analytics::Channel::kJoy, Range(Us(0), Us(100)));
  ASSERT_TRUE(samples.ok()) << samples.status();
  ASSERT_THAT(*samples, SizeIs(4));
  EXPECT_EQ((*samples)[0].capture_time, At(10));
  EXPECT_FLOAT_EQ((*samples)[0].value, 0.9f);
  EXPECT_FLOAT_EQ((*samples)[3].value, 0.2f);

  auto names = store_->ClassroomPeople("room");
  ASSERT_TRUE(names.ok());
  ASSERT_THAT(*names, SizeIs(3));
  EXPECT_EQ((*names)[1].name, "ben");
}

TEST_P(StoreTest, UnknownFacesAreKeptOnlyWhenAskedAndLabelledInOneGo) {
  std::vector<SightingRecord> frame;
  for (int i = 0; i < 3; ++i) {
    SightingRecord r = Row(std::nullopt, "a_1", 5);
    r.feature = {static_cast<float>(i), 1.0f};
    r.keep_unknown_descriptor = i < 2;
    frame.push_back(r);
  }
  auto ids = store_->AddSightings(frame);
  ASSERT_TRUE(ids.ok()) << ids.status();
  EXPECT_EQ(*store_->CountUnknownFaces(), 2);
  auto faces = store_->UnknownFaces("room", "deep", 10);
  ASSERT_TRUE(faces.ok()) << faces.status();
  ASSERT_THAT(*faces, SizeIs(2));
  EXPECT_EQ((*faces)[0].frame_key, (*faces)[1].frame_key);  // one frame: cannot-link
  EXPECT_THAT((*faces)[1].descriptor, ElementsAre(1.0f, 1.0f));

  LabelTarget target;
  target.name = "dan";
  target.role = "toddler";
  auto labelled =
      store_->LabelUnknownSightings("room", {(*ids)[0], (*ids)[1]}, target, "deep", 5, At(10));
  ASSERT_TRUE(labelled.ok()) << labelled.status();
  EXPECT_TRUE(labelled->created);
  EXPECT_EQ(labelled->relabelled, 2);
  EXPECT_EQ(labelled->features_added, 2);
  EXPECT_EQ(labelled->descriptors_deleted, 2);
  EXPECT_EQ(labelled->person.num_features, 2);
  EXPECT_EQ(*store_->CountUnknownFaces(), 0);
  auto again = store_->LabelUnknownSightings("room", {(*ids)[0]}, target, "deep", 5, At(11));
  EXPECT_EQ(again.status().code(), absl::StatusCode::kFailedPrecondition);
  auto elsewhere = store_->LabelUnknownSightings("other", {(*ids)[2]}, target, "deep", 5, At(11));
  EXPECT_EQ(elsewhere.status().code(), absl::StatusCode::kInvalidArgument);

  SightingRecord late = Row(std::nullopt, "a_1", 50);
  late.feature = {2.0f, 2.0f};
  late.keep_unknown_descriptor = true;
  ASSERT_TRUE(store_->AddSightings({late}).ok());
  EXPECT_EQ(*store_->PurgeUnknownFaces(At(20)), 0);
  EXPECT_EQ(*store_->PurgeUnknownFaces(absl::InfiniteFuture()), 1);
  EXPECT_EQ(*store_->CountUnknownFaces(), 0);
}

TEST_P(StoreTest, RefusesASchemaNewerThanTheBinary) {
  store_.reset();
  ASSERT_TRUE(testing::ExecRawSql(options_,
                                  "INSERT INTO schema_migrations (version, applied_at) VALUES "
                                  "(999, 0)")
                  .ok());
  auto s = OpenStore(options_);
  EXPECT_EQ(s.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(s.status().message(), HasSubstr("schema version 999"));
  EXPECT_THAT(s.status().message(), HasSubstr("newer rubid"));
}

// A deleted child leaves nothing behind in the SQLite files: no name, no
// feature bytes, in the database or its write-ahead log; the files are the
// owner's alone.
TEST(SqliteStorePrivacyTest, DeletedPersonLeavesNoBytesAndFilesAreOwnerOnly) {
  auto options = testing::FreshStoreOptions("sqlite", "privacy");
  ASSERT_TRUE(options.ok()) << options.status();
  auto store = OpenStore(*options);
  ASSERT_TRUE(store.ok()) << store.status();
  const std::string name = "Zelda-Quux-4f1c";
  const std::vector<float> feature = {1234.5f, -987.25f, 4242.125f, 77.0625f};
  auto keep = (*store)->AddPerson("room", "Ann", "toddler", "deep", {{0.5f, 0.5f}}, At(0));
  auto gone = (*store)->AddPerson("room", name, "toddler", "deep", {feature}, At(0));
  ASSERT_TRUE(keep.ok() && gone.ok());
  SightingRecord r = Row(gone->id, "a_1", 5);
  r.feature = feature;
  ASSERT_TRUE((*store)->AddSightings({r, Row(keep->id, "a_1", 5)}).ok());
  const std::string feature_bytes(reinterpret_cast<const char*>(feature.data()),
                                  feature.size() * sizeof(float));
  const std::string db = options->sqlite_path, wal = db + "-wal";
  ASSERT_NE((testing::ReadWholeFile(db) + testing::ReadWholeFile(wal)).find(name),
            std::string::npos);  // the check can fail
  ASSERT_TRUE((*store)->DeletePerson(gone->id).ok());
  const std::string after = testing::ReadWholeFile(db) + testing::ReadWholeFile(wal);
  EXPECT_EQ(after.find(name), std::string::npos) << "the name is still on disk";
  EXPECT_EQ(after.find(feature_bytes), std::string::npos) << "the feature is still on disk";
  EXPECT_EQ(*(*store)->CountPeople(), 1);
  for (const std::string& f : {db, wal}) {
    if (!std::filesystem::exists(f)) continue;
    const auto perms = std::filesystem::status(f).permissions();
    EXPECT_EQ(perms & (std::filesystem::perms::group_all | std::filesystem::perms::others_all),
              std::filesystem::perms::none)
        << f;
  }
}

TEST(SqliteStoreMigrationTest, VersionThreeBackfillsThePresenceOfExistingSightings) {
  auto options = testing::FreshStoreOptions("sqlite", "migration");
  ASSERT_TRUE(options.ok()) << options.status();
  int64_t ann = 0;
  {
    auto store = OpenStore(*options);
    ASSERT_TRUE(store.ok()) << store.status();
    auto p = (*store)->AddPerson("room", "ann", "toddler", "deep", {}, absl::Now());
    ASSERT_TRUE(p.ok());
    ann = p->id;
  }
  // Make the file a version-2 store holding sightings the triggers never saw
  // (and without v4's unknown_faces, v5, v6, v7 and v8, which the reopen adds again).
  ASSERT_TRUE(testing::ExecRawSql(
                  *options,
                  "DROP TRIGGER unknown_faces_named; DROP TABLE unknown_faces; "
                  "DROP TABLE enrolment_versions; DROP TABLE audit_log; "
                  "ALTER TABLE sightings DROP COLUMN age_years; "
                  "DROP INDEX sightings_by_track; ALTER TABLE sightings DROP COLUMN track_id; "
                  "DROP TRIGGER sighting_presence_insert; DROP TRIGGER sighting_presence_delete; "
                  "DROP TRIGGER sighting_presence_update; DROP TABLE sighting_presence; "
                  "DELETE FROM schema_migrations WHERE version >= 3;")
                  .ok());
  for (int64_t t : {5, 9, 7, 1}) {
    const std::string person = t == 7 ? "NULL" : std::to_string(ann);
    const std::string activity = t == 1 ? "" : "a_1";
    ASSERT_TRUE(
        testing::ExecRawSql(
            *options, absl::StrCat("INSERT INTO sightings (person_id, classroom, robot, camera, "
                                   "capture_time, activity_id, box_x, box_y, box_w, box_h, "
                                   "identity_confidence, anger, disgust, fear, joy, sadness, "
                                   "surprise, neutral, pipeline) VALUES (",
                                   person, ", 'room', 'r1', 'cam', ", Us(t), ", '", activity,
                                   "', 0, 0, 1, 1, 1, 0, 0, 0, 0, 0, 0, 1, 'deep')"))
            .ok());
  }
  auto store = OpenStore(*options);
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_EQ((*store)->schema_version(), SqliteStore::latest_schema_version());
  EXPECT_EQ(SqliteStore::latest_schema_version(), 8);
  auto rows = (*store)->PresenceAggregate("room");
  ASSERT_TRUE(rows.ok());
  ASSERT_THAT(*rows, SizeIs(1));
  EXPECT_EQ((*rows)[0], (PresenceRow{"a_1", ann, 2, Us(5), Us(9)}));
}

}  // namespace
}  // namespace rubi::server
