// One child, one moment (issue 14 items 3-4) and track relabels, on both store backends:
// preferences, ratings and timelines count presences (a person at most once per classroom and
// 1 s bin across cameras and frames; an unknown face's track once; an untracked unknown face
// alone) unless COUNTING_SIGHTINGS; people enrolled as adult/teacher and unknown faces estimated
// as adults are left out of the counts and the RUBIGram unless include_adults; Store::GetTrack /
// RelabelTrack relabel a whole track.
#include <memory>
#include <optional>
#include <set>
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

absl::Time At(double second) {
  return absl::FromUnixSeconds(kT0) + absl::Milliseconds(static_cast<int64_t>(second * 1000));
}

class AnalyticsPresenceTest : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    auto options = testing::FreshStoreOptions(GetParam(), info->name());
    ASSERT_TRUE(options.ok()) << options.status();
    auto s = OpenStore(*options);
    ASSERT_TRUE(s.ok()) << s.status();
    store_ = *std::move(s);
    for (auto [name, role] : {std::pair{"ann", "toddler"}, std::pair{"bob", "toddler"},
                              std::pair{"ms-t", "teacher"}, std::pair{"dad", "adult"}}) {
      auto p = store_->AddPerson("room", name, role, "deep", {{1.0f, 0.0f}}, At(0));
      ASSERT_TRUE(p.ok()) << p.status();
      people_.push_back(p->id);
    }
    auto other = store_->AddPerson("other-room", "eve", "toddler", "deep", {{1.0f}}, At(0));
    ASSERT_TRUE(other.ok());
    other_person_ = other->id;
    song_ = Activity("Song", 0, 60, analytics::ActivityKind::kSong);
    game_ = Activity("Game", 100, 60, analytics::ActivityKind::kGame);
    // Song: ann seen by three cameras at 5 frames/s during [10, 11) s (15 sightings, joy 0.99),
    // and once at 20.2 s (joy 0.10); the teacher 4 times in [10, 11) (joy 0.99); an unknown
    // adult's track 3 times (age 35, joy 0.99); an unknown child's track 3 times (age 6, joy
    // 0.99); two untracked unknown faces without an age estimate (joy 0.99).
    for (const char* cam : {"cam-l", "cam-c", "cam-r"}) {
      for (int f = 0; f < 5; ++f) Add(people_[0], song_, 10 + 0.2 * f, 0.99f, cam);
    }
    Add(people_[0], song_, 20.2, 0.10f, "cam-l");
    for (int f = 0; f < 4; ++f) Add(people_[2], song_, 10 + 0.2 * f, 0.99f, "cam-c");
    for (int f = 0; f < 3; ++f) Add(std::nullopt, song_, 12 + 0.2 * f, 0.99f, "cam-l", 777, 35.0f);
    for (int f = 0; f < 3; ++f) Add(std::nullopt, song_, 12 + 0.2 * f, 0.99f, "cam-r", 778, 6.0f);
    Add(std::nullopt, song_, 13.0, 0.99f, "cam-l");
    Add(std::nullopt, song_, 13.2, 0.99f, "cam-l");
    // Game: ann and bob together once, dad with them.
    Add(people_[0], game_, 110, 0.5f, "cam-c");
    Add(people_[1], game_, 110, 0.5f, "cam-c");
    Add(people_[3], game_, 110, 0.5f, "cam-c");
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

  int64_t Add(std::optional<int64_t> person, const std::string& activity, double second, float joy,
              const std::string& camera, std::optional<int64_t> track = std::nullopt,
              std::optional<float> age = std::nullopt) {
    SightingRecord r;
    r.person_id = person;
    r.classroom = "room";
    r.robot = "r1";
    r.camera = camera;
    r.activity_id = activity;
    r.capture_time = At(second);
    r.pipeline = "deep";
    r.expressions = {0.0f, 0.0f, 0.0f, joy, 0.0f, 0.0f, 1.0f - joy};
    r.track_id = track;
    r.age_years = age;
    auto ids = store_->AddSightings({r});
    EXPECT_TRUE(ids.ok()) << ids.status();
    return ids.ok() ? (*ids)[0] : 0;
  }

  const v1::ActivityPreference* Song(const v1::ActivityPreferences& p) {
    for (const auto& a : p.activities()) {
      if (a.name() == "Song") return &a;
    }
    return nullptr;
  }

  std::unique_ptr<Store> store_;
  std::vector<int64_t> people_;
  int64_t other_person_ = 0;
  std::string song_, game_;
  Caller teacher_{"ms-a", Role::kTeacher, {"room"}, {}};
};

INSTANTIATE_TEST_SUITE_P(Backends, AnalyticsPresenceTest,
                         ::testing::ValuesIn(testing::StoreBackendsUnderTest()),
                         [](const auto& info) { return info.param; });

TEST_P(AnalyticsPresenceTest, PreferencesCountPresencesByDefault) {
  AnalyticsEngine engine(store_.get());
  v1::GetActivityPreferencesRequest req;
  req.set_classroom_id("room");
  v1::ActivityPreferences resp;
  ASSERT_TRUE(engine.GetActivityPreferences(teacher_, req, &resp).ok());
  EXPECT_EQ(resp.counting(), v1::COUNTING_PRESENCES);
  EXPECT_DOUBLE_EQ(resp.presence_bin_seconds(), 1.0);
  EXPECT_FALSE(resp.include_adults());
  const v1::ActivityPreference* song = Song(resp);
  ASSERT_NE(song, nullptr);
  // ann twice (two moments), the child's track once, the two untracked faces once each; the
  // teacher and the adult's track left out.
  EXPECT_EQ(song->faces_seen(), 5u);
  // Joyful: ann at 10 s, the child's track, the two untracked faces.
  EXPECT_EQ(song->raw_count(), 4u);
}

TEST_P(AnalyticsPresenceTest, SightingsAndAdultsOnRequest) {
  AnalyticsEngine engine(store_.get());
  v1::GetActivityPreferencesRequest req;
  req.set_classroom_id("room");
  req.set_include_adults(true);
  v1::ActivityPreferences resp;
  ASSERT_TRUE(engine.GetActivityPreferences(teacher_, req, &resp).ok());
  EXPECT_TRUE(resp.include_adults());
  ASSERT_NE(Song(resp), nullptr);
  EXPECT_EQ(Song(resp)->faces_seen(), 7u);  // + the teacher, + the adult's track
  EXPECT_EQ(Song(resp)->raw_count(), 6u);

  req.set_counting(v1::COUNTING_SIGHTINGS);
  resp.Clear();
  ASSERT_TRUE(engine.GetActivityPreferences(teacher_, req, &resp).ok());
  EXPECT_EQ(resp.counting(), v1::COUNTING_SIGHTINGS);
  EXPECT_EQ(resp.presence_bin_seconds(), 0.0);
  EXPECT_EQ(Song(resp)->faces_seen(), 16u + 4u + 3u + 3u + 2u);
  EXPECT_EQ(Song(resp)->raw_count(), 15u + 4u + 3u + 3u + 2u);

  req.set_include_adults(false);
  resp.Clear();
  ASSERT_TRUE(engine.GetActivityPreferences(teacher_, req, &resp).ok());
  EXPECT_EQ(Song(resp)->faces_seen(), 16u + 3u + 2u);

  req.set_counting(static_cast<v1::Counting>(9));
  EXPECT_EQ(engine.GetActivityPreferences(teacher_, req, &resp).code(),
            absl::StatusCode::kInvalidArgument);
}

TEST_P(AnalyticsPresenceTest, RubiGramLeavesOutAdultsAndTeachers) {
  AnalyticsEngine engine(store_.get());
  v1::GetRubiGramRequest req;
  req.set_classroom_id("room");
  v1::RubiGram g;
  ASSERT_TRUE(engine.GetRubiGram(teacher_, req, &g).ok());
  std::set<std::string> nodes;
  for (const auto& n : g.nodes()) nodes.insert(n.person_id());
  EXPECT_EQ(nodes, (std::set<std::string>{PersonIdString(people_[0]), PersonIdString(people_[1])}));
  EXPECT_FALSE(g.include_adults());

  req.set_include_adults(true);
  g.Clear();
  ASSERT_TRUE(engine.GetRubiGram(teacher_, req, &g).ok());
  nodes.clear();
  for (const auto& n : g.nodes()) nodes.insert(n.person_id());
  EXPECT_EQ(nodes.size(), 4u);
  EXPECT_TRUE(g.include_adults());
}

TEST_P(AnalyticsPresenceTest, TimelineCountsPresences) {
  AnalyticsEngine engine(store_.get());
  v1::GetExpressionTimelineRequest req;
  req.set_classroom_id("room");
  req.set_activity_name("Song");
  req.set_bin_width_seconds(60);
  v1::ExpressionTimeline tl;
  ASSERT_TRUE(engine.GetExpressionTimeline(teacher_, req, &tl).ok());
  EXPECT_EQ(tl.counting(), v1::COUNTING_PRESENCES);
  ASSERT_EQ(tl.bins_size(), 1);
  EXPECT_EQ(tl.bins(0).sightings(), 5u);
  // Mean over presences: ann 0.99 and 0.10, three more at 0.99.
  EXPECT_NEAR(tl.bins(0).mean(), (0.99 * 4 + 0.10) / 5, 1e-5);

  req.set_counting(v1::COUNTING_SIGHTINGS);
  req.set_include_adults(true);
  tl.Clear();
  ASSERT_TRUE(engine.GetExpressionTimeline(teacher_, req, &tl).ok());
  EXPECT_EQ(tl.bins(0).sightings(), 28u);
}

TEST_P(AnalyticsPresenceTest, TrackRelabelChangesEveryDifferingSighting) {
  // A track of four frames: the first two answered unknown, then ann.
  const int64_t track = (int64_t{1} << 61) + 12345;
  std::vector<int64_t> ids;
  for (int f = 0; f < 4; ++f) {
    ids.push_back(Add(f < 2 ? std::nullopt : std::optional<int64_t>(people_[0]), song_,
                      30 + 0.2 * f, 0.5f, "cam-c", track));
  }
  auto t = store_->GetTrack(track);
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_EQ(t->classroom, "room");
  EXPECT_EQ(t->sightings, 4);
  EXPECT_EQ(t->first_sighting, ids[0]);
  // Two and two: the earlier label wins the tie.
  EXPECT_EQ(t->majority, std::nullopt);

  auto changed = store_->RelabelTrack(track, people_[1], nullptr);
  ASSERT_TRUE(changed.ok()) << changed.status();
  EXPECT_EQ(*changed, 4);
  for (int64_t id : ids) {
    auto s = store_->GetSighting(id);
    ASSERT_TRUE(s.ok());
    EXPECT_EQ(s->person_id, people_[1]);
    EXPECT_EQ(s->track_id, track);
  }
  EXPECT_EQ(*store_->RelabelTrack(track, people_[1], nullptr), 0);
  auto unknown = store_->RelabelTrack(track, std::nullopt, nullptr);
  ASSERT_TRUE(unknown.ok());
  EXPECT_EQ(*unknown, 4);
  EXPECT_EQ(store_->GetSighting(ids[3])->person_id, std::nullopt);

  EXPECT_EQ(store_->GetTrack(track + 1).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(store_->RelabelTrack(track + 1, people_[0], nullptr).status().code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(store_->RelabelTrack(track, other_person_, nullptr).status().code(),
            absl::StatusCode::kInvalidArgument);
  // Nothing changed by the refused relabel.
  EXPECT_EQ(store_->GetSighting(ids[0])->person_id, std::nullopt);
}

TEST(TrackIdTest, ParseAndFormat) {
  EXPECT_EQ(TrackIdString(42), "t_42");
  EXPECT_EQ(*ParseTrackId("t_42", "track_id"), 42);
  for (const char* bad : {"", "t_", "t_0", "t_-1", "s_42", "t_4611686018427387904", "t_1x",
                          "t_99999999999999999999"}) {
    auto id = ParseTrackId(bad, "track_id");
    EXPECT_EQ(id.status().code(), absl::StatusCode::kInvalidArgument) << bad;
    if (!id.ok()) {
      EXPECT_NE(id.status().message().find("track_id"), std::string::npos) << bad;
    }
  }
  EXPECT_TRUE(ParseTrackId("t_4611686018427387903", "track_id").ok());
}

}  // namespace
}  // namespace rubi::server
