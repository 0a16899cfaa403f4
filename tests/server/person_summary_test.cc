// Analytics.GetPersonSummary and GetFaceThumbnail (the dashboard's child page
// and its faces) on both store backends: per-day time with RUBI, joy per
// activity against the class, top/bottom joy faces only with thumbnails,
// scope checked on the person's / sighting's classroom, the limits.
#include <memory>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "server/analytics_engine.h"
#include "server/caller.h"
#include "server/store/store.h"
#include "tests/support/store_backends.h"

namespace rubi::server {
namespace {

constexpr int64_t kT0 = 1709542800;  // 2024-03-04T09:00:00Z

absl::Time At(int64_t second) { return absl::FromUnixSeconds(kT0 + second); }

class PersonSummaryTest : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    auto options = testing::FreshStoreOptions(GetParam(), info->name());
    ASSERT_TRUE(options.ok()) << options.status();
    auto s = OpenStore(*options);
    ASSERT_TRUE(s.ok()) << s.status();
    store_ = *std::move(s);
    for (const char* name : {"ann", "ben"}) {
      auto p = store_->AddPerson("room", name, "toddler", "deep", {{1.0f, 0.0f}}, At(0));
      ASSERT_TRUE(p.ok()) << p.status();
      people_.push_back(p->id);
    }
    // A song on Monday (60 s), a game on Wednesday (120 s).
    song_ = Activity("Song", 0, 60, analytics::ActivityKind::kSong);
    game_ = Activity("Game", 2 * 86400, 120, analytics::ActivityKind::kGame);
    // ann: joy 0.99 and 0.20 in the song, 0.50 in the game; ben 0.97 in
    // the song; an unknown face 0.10 in the game.
    ann_ = Add({{people_[0], song_, 10, 0.99f, "J-high"},
                {people_[0], song_, 20, 0.20f, "J-low"},
                {people_[0], game_, 2 * 86400 + 5, 0.50f, "J-mid"},
                {people_[1], song_, 30, 0.97f, "B"},
                {std::nullopt, game_, 2 * 86400 + 6, 0.10f, ""}});
  }

  std::string Activity(const std::string& name, int64_t start, int64_t seconds,
                       analytics::ActivityKind kind) {
    analytics::Activity a;
    a.classroom = "room";
    a.robot = "r1";
    a.name = name;
    a.kind = kind;
    a.start = At(start);
    auto started = store_->StartActivity(a);
    EXPECT_TRUE(started.ok()) << started.status();
    auto id = ParseActivityId(started->id);
    EXPECT_TRUE(id.ok());
    EXPECT_TRUE(store_->EndActivity(*id, At(start + seconds)).ok());
    return started->id;
  }

  struct Face {
    std::optional<int64_t> person;
    std::string activity;
    int64_t second;
    float joy;
    std::string thumbnail;
  };
  std::vector<int64_t> Add(const std::vector<Face>& faces) {
    std::vector<SightingRecord> rows;
    for (const Face& f : faces) {
      SightingRecord r;
      r.person_id = f.person;
      r.classroom = "room";
      r.robot = "r1";
      r.camera = "cam";
      r.activity_id = f.activity;
      r.capture_time = At(f.second);
      r.pipeline = "deep";
      r.expressions = {0.0f, 0.0f, 0.0f, f.joy, 0.0f, 0.0f, 1.0f - f.joy};
      r.thumbnail = f.thumbnail;
      rows.push_back(r);
    }
    auto ids = store_->AddSightings(rows);
    EXPECT_TRUE(ids.ok()) << ids.status();
    return ids.ok() ? *ids : std::vector<int64_t>{};
  }

  v1::GetPersonSummaryRequest Request(int64_t person, uint32_t faces = 0) {
    v1::GetPersonSummaryRequest req;
    req.set_person_id(PersonIdString(person));
    req.set_faces(faces);
    return req;
  }

  std::unique_ptr<Store> store_;
  std::vector<int64_t> people_;
  std::string song_, game_;
  std::vector<int64_t> ann_;
  Caller teacher_{"ms-a", Role::kTeacher, {"room"}, {}};
};

INSTANTIATE_TEST_SUITE_P(Backends, PersonSummaryTest,
                         ::testing::ValuesIn(testing::StoreBackendsUnderTest()),
                         [](const auto& info) { return info.param; });

TEST_P(PersonSummaryTest, DaysJoyAndFacesWithThumbnails) {
  AnalyticsEngine engine(store_.get(), /*store_thumbnails=*/true);
  v1::PersonSummary s;
  ASSERT_TRUE(engine.GetPersonSummary(teacher_, Request(people_[0], 2), &s).ok());
  EXPECT_EQ(s.name(), "ann");
  EXPECT_EQ(s.classroom_id(), "room");
  ASSERT_EQ(s.days_size(), 2);
  EXPECT_EQ(s.days(0).day(), "2024-03-04");
  EXPECT_DOUBLE_EQ(s.days(0).seconds(), 60.0);
  EXPECT_EQ(s.days(1).day(), "2024-03-06");
  EXPECT_DOUBLE_EQ(s.days(1).seconds(), 120.0);
  EXPECT_EQ(s.sightings_read(), 3u);
  EXPECT_FALSE(s.sightings_truncated());
  // By name: Game, Song. Threshold 0.95: ann 0/1 in the game, 1/2 in the
  // song; the class (with the unknown face) 0/2 and 2/3.
  ASSERT_EQ(s.activities_size(), 2);
  EXPECT_EQ(s.activities(0).name(), "Game");
  EXPECT_EQ(s.activities(0).child_faces(), 1u);
  EXPECT_DOUBLE_EQ(s.activities(0).child_share(), 0.0);
  EXPECT_EQ(s.activities(0).class_faces(), 2u);
  EXPECT_EQ(s.activities(1).name(), "Song");
  EXPECT_DOUBLE_EQ(s.activities(1).child_share(), 0.5);
  EXPECT_NEAR(s.activities(1).child_mean_joy(), (0.99 + 0.20) / 2, 1e-6);
  EXPECT_EQ(s.activities(1).class_faces(), 3u);
  EXPECT_NEAR(s.activities(1).class_share(), 2.0 / 3.0, 1e-12);
  ASSERT_TRUE(s.thumbnails_enabled());
  ASSERT_EQ(s.top_joy_size(), 2);
  EXPECT_EQ(s.top_joy(0).sighting_id(), SightingIdString(ann_[0]));
  EXPECT_EQ(s.top_joy(0).activity_name(), "Song");
  EXPECT_EQ(s.top_joy(1).sighting_id(), SightingIdString(ann_[2]));
  ASSERT_EQ(s.bottom_joy_size(), 2);
  EXPECT_EQ(s.bottom_joy(0).sighting_id(), SightingIdString(ann_[1]));
  EXPECT_NEAR(s.bottom_joy(0).joy(), 0.20, 1e-6);

  v1::GetFaceThumbnailRequest treq;
  treq.set_sighting_id(SightingIdString(ann_[0]));
  v1::FaceThumbnail t;
  ASSERT_TRUE(engine.GetFaceThumbnail(teacher_, treq, &t).ok());
  EXPECT_EQ(t.jpeg(), "J-high");
  EXPECT_EQ(t.person_id(), PersonIdString(people_[0]));
  EXPECT_EQ(t.activity_id(), song_);
  treq.set_sighting_id(SightingIdString(ann_[4]));  // stored without a thumbnail
  EXPECT_EQ(engine.GetFaceThumbnail(teacher_, treq, &t).code(), absl::StatusCode::kNotFound);
}

TEST_P(PersonSummaryTest, RangeLimitsTheDays) {
  AnalyticsEngine engine(store_.get(), true);
  auto req = Request(people_[0]);
  req.mutable_range()->mutable_start_time()->set_seconds(kT0 + 86400);
  v1::PersonSummary s;
  ASSERT_TRUE(engine.GetPersonSummary(teacher_, req, &s).ok());
  ASSERT_EQ(s.days_size(), 1);
  EXPECT_EQ(s.days(0).day(), "2024-03-06");
  EXPECT_EQ(s.sightings_read(), 1u);
  ASSERT_EQ(s.top_joy_size(), 1);
  EXPECT_EQ(s.top_joy(0).sighting_id(), SightingIdString(ann_[2]));
}

TEST_P(PersonSummaryTest, NoFacesWithoutThumbnails) {
  AnalyticsEngine engine(store_.get(), /*store_thumbnails=*/false);
  v1::PersonSummary s;
  ASSERT_TRUE(engine.GetPersonSummary(teacher_, Request(people_[0]), &s).ok());
  EXPECT_FALSE(s.thumbnails_enabled());
  EXPECT_EQ(s.top_joy_size(), 0);
  EXPECT_EQ(s.bottom_joy_size(), 0);
  EXPECT_EQ(s.days_size(), 2);  // the rest is there
  v1::GetFaceThumbnailRequest treq;
  treq.set_sighting_id(SightingIdString(ann_[0]));
  v1::FaceThumbnail t;
  const absl::Status st = engine.GetFaceThumbnail(teacher_, treq, &t);
  EXPECT_EQ(st.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(st.message().find("store_thumbnails"), std::string::npos) << st;
}

TEST_P(PersonSummaryTest, ScopeAndBadInput) {
  AnalyticsEngine engine(store_.get(), true);
  const Caller other("mr-b", Role::kTeacher, {"other-room"}, {});
  v1::PersonSummary s;
  EXPECT_EQ(engine.GetPersonSummary(other, Request(people_[0]), &s).code(),
            absl::StatusCode::kPermissionDenied);
  v1::GetFaceThumbnailRequest treq;
  treq.set_sighting_id(SightingIdString(ann_[0]));
  v1::FaceThumbnail t;
  EXPECT_EQ(engine.GetFaceThumbnail(other, treq, &t).code(), absl::StatusCode::kPermissionDenied);
  EXPECT_TRUE(t.jpeg().empty());

  EXPECT_EQ(engine.GetPersonSummary(teacher_, Request(people_[1] + 100), &s).code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(engine.GetPersonSummary(teacher_, Request(people_[0], 21), &s).code(),
            absl::StatusCode::kInvalidArgument);
  auto bad = Request(people_[0]);
  bad.set_person_id("ann");
  EXPECT_EQ(engine.GetPersonSummary(teacher_, bad, &s).code(), absl::StatusCode::kInvalidArgument);
  bad = Request(people_[0]);
  bad.set_threshold(1.5);
  EXPECT_EQ(engine.GetPersonSummary(teacher_, bad, &s).code(), absl::StatusCode::kInvalidArgument);
  treq.set_sighting_id("s_999999");
  EXPECT_EQ(engine.GetFaceThumbnail(teacher_, treq, &t).code(), absl::StatusCode::kNotFound);

  // Deleted: the page is gone.
  ASSERT_TRUE(store_->DeletePerson(people_[0], nullptr).ok());
  EXPECT_EQ(engine.GetPersonSummary(teacher_, Request(people_[0]), &s).code(),
            absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace rubi::server
