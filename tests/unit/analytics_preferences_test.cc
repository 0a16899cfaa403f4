#include <cmath>

#include "gtest/gtest.h"
#include "models/analytics/preferences.h"
#include "tests/unit/analytics_test_util.h"

namespace rubi::analytics {
namespace {

using testing::MakeActivity;
using testing::MakeSighting;
using testing::T;

constexpr int kJoy = static_cast<int>(Channel::kJoy);

TEST(Preferences, CountsAndNormalisationByHand) {
  std::vector<Activity> acts = {MakeActivity("b1", "Bus Song", 0, 60, ActivityKind::kSong),
                                MakeActivity("b2", "Bus Song", 100, 220, ActivityKind::kSong),
                                MakeActivity("f1", "Fruits Game", 300, 360),
                                MakeActivity("p1", "Photos Game", 400, 430),
                                MakeActivity("idle", "Waiting", 500, 600, ActivityKind::kIdle),
                                MakeActivity("open", "Objects Game", 700, 0)};
  acts.back().end = absl::InfiniteFuture();  // still running: ignored
  std::vector<Sighting> s;
  // Bus: trial 1 {0.96, 0.99, 0.5, 0.95 (not > 0.95)}, trial 2 {0.97, 0.2}.
  for (float j : {0.96f, 0.99f, 0.5f, 0.95f}) s.push_back(MakeSighting("A", "b1", 10, j));
  for (float j : {0.97f, 0.2f}) s.push_back(MakeSighting("", "b2", 110, j));  // unknown counts
  // Fruits: 3 of 8 faces joyful.
  for (float j : {0.99f, 0.98f, 0.97f, 0.1f, 0.1f, 0.1f, 0.1f, 0.1f}) {
    s.push_back(MakeSighting("B", "f1", 310, j));
  }
  s.push_back(MakeSighting("C", "p1", 410, 0.1f));
  s.push_back(MakeSighting("C", "idle", 510, 0.99f));
  s.push_back(MakeSighting("C", "open", 710, 0.99f));

  absl::StatusOr<std::vector<TrialCounts>> trials = CountTrials(acts, s, {}, kDefaultThreshold);
  ASSERT_TRUE(trials.ok()) << trials.status();
  ASSERT_EQ(trials->size(), 4u);
  EXPECT_EQ((*trials)[0].faces, 4u);
  EXPECT_EQ((*trials)[0].above[kJoy], 2u);
  EXPECT_DOUBLE_EQ((*trials)[1].seconds, 120.0);

  std::vector<ActivityPreference> prefs = ComputePreferences(*trials, Channel::kJoy);
  ASSERT_EQ(prefs.size(), 3u);
  // Bus: 3 of 6 faces over 180 s -> 0.5 share, 1 per minute.
  EXPECT_EQ(prefs[0].name, "Bus Song");
  EXPECT_EQ(prefs[0].kind, ActivityKind::kSong);
  EXPECT_EQ(prefs[0].trials, 2u);
  EXPECT_DOUBLE_EQ(prefs[0].activity_seconds, 180.0);
  EXPECT_EQ(prefs[0].faces_seen, 6u);
  EXPECT_EQ(prefs[0].raw_count, 3u);
  EXPECT_DOUBLE_EQ(prefs[0].normalized_count, 0.5);
  EXPECT_DOUBLE_EQ(prefs[0].per_minute, 1.0);
  EXPECT_DOUBLE_EQ(prefs[0].rank_normalized, 3.0);
  EXPECT_DOUBLE_EQ(prefs[0].rank_raw, 2.5);  // tied with Fruits on raw count
  // Fruits: 3 of 8 over 60 s -> 0.375, 3 per minute.
  EXPECT_EQ(prefs[1].name, "Fruits Game");
  EXPECT_DOUBLE_EQ(prefs[1].normalized_count, 0.375);
  EXPECT_DOUBLE_EQ(prefs[1].per_minute, 3.0);
  EXPECT_DOUBLE_EQ(prefs[1].rank_normalized, 2.0);
  EXPECT_DOUBLE_EQ(prefs[1].rank_raw, 2.5);
  EXPECT_EQ(prefs[2].name, "Photos Game");
  EXPECT_EQ(prefs[2].raw_count, 0u);
  EXPECT_DOUBLE_EQ(prefs[2].rank_normalized, 1.0);

  // A lower threshold counts the 0.95 face too.
  trials = CountTrials(acts, s, {}, 0.9);
  ASSERT_TRUE(trials.ok());
  EXPECT_EQ((*trials)[0].above[kJoy], 3u);
}

TEST(Preferences, BadInput) {
  std::vector<Activity> acts = {MakeActivity("a", "G", 0, 10)};
  EXPECT_EQ(CountTrials(acts, {}, {T(10), T(0)}, 0.95).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(CountTrials(acts, {}, {}, 1.0).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(CountTrials(acts, {}, {}, 0.0).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(ComputePreferences({}, Channel::kJoy).empty());
}

// Four activities with joy counts 1, 2, 3, 6 (10 faces, 60 s each), an
// unranked fifth, and two judges:
//   J1 = {1, 2, 3, 4}, J2 = {2, 1, 4, 3}, mean = {1.5, 1.5, 3.5, 3.5}.
// By hand (Sxx = 14): r(J1) = 8 / sqrt(70), r(J2) = 4 / sqrt(70),
// r(mean) = 6 / sqrt(56), r(J1, J2) = 3 / 5; with 2 df, p = 1 - |r|.
class RatingsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    trials_.clear();
    const int counts[] = {1, 2, 3, 6, 9};
    const char* names[] = {"A1", "A2", "A3", "A4", "A5"};
    for (int i = 0; i < 5; ++i) {
      TrialCounts t;
      t.activity_id = std::string("id-") + names[i];
      t.name = names[i];
      t.seconds = 60;
      t.faces = 10;
      t.above[kJoy] = counts[i];
      trials_.push_back(t);
    }
    judges_ = {{"J1", {{"A1", 1}, {"A2", 2}, {"A3", 3}, {"A4", 4}}},
               {"J2", {{"A1", 2}, {"A2", 1}, {"A3", 4}, {"A4", 3}}}};
  }
  absl::StatusCode Code() {
    return CompareWithRatings(trials_, judges_, Score::kRawCount).status().code();
  }

  std::vector<TrialCounts> trials_;
  std::vector<JudgeRanking> judges_;
};

TEST_F(RatingsTest, HandComputedCorrelations) {
  absl::StatusOr<RatingsComparison> c = CompareWithRatings(trials_, judges_, Score::kRawCount);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->activities, (std::vector<std::string>{"A1", "A2", "A3", "A4"}));
  EXPECT_EQ(c->mean_ranks, (std::vector<double>{1.5, 1.5, 3.5, 3.5}));
  EXPECT_EQ(c->unrated_activities, (std::vector<std::string>{"A5"}));
  ASSERT_EQ(c->channels.size(), 7u);
  const ChannelAgreement& joy = c->channels[kJoy];
  EXPECT_EQ(joy.channel, Channel::kJoy);
  EXPECT_EQ(joy.scores, (std::vector<double>{1, 2, 3, 6}));
  EXPECT_NEAR(joy.vs_mean.r, 6 / std::sqrt(56.0), 1e-12);
  EXPECT_NEAR(joy.vs_mean.p_two_tailed, 1 - 6 / std::sqrt(56.0), 1e-9);
  EXPECT_EQ(joy.vs_mean.degrees_of_freedom, 2);
  ASSERT_EQ(joy.per_judge.size(), 2u);
  EXPECT_NEAR(joy.per_judge[0].r, 8 / std::sqrt(70.0), 1e-12);
  EXPECT_NEAR(joy.per_judge[1].r, 4 / std::sqrt(70.0), 1e-12);
  EXPECT_NEAR(joy.per_judge[0].p_two_tailed, 1 - 8 / std::sqrt(70.0), 1e-9);
  EXPECT_NEAR(joy.mean_r_over_judges, 6 / std::sqrt(70.0), 1e-12);
  // No anger anywhere: constant score, correlation undefined (not an error).
  EXPECT_FALSE(c->channels[static_cast<int>(Channel::kAnger)].vs_mean.defined);
  ASSERT_EQ(c->judge_pairs.size(), 1u);
  EXPECT_NEAR(c->judge_pairs[0].correlation.r, 0.6, 1e-12);
  EXPECT_NEAR(c->judge_pairs[0].correlation.p_two_tailed, 0.4, 1e-9);
  EXPECT_NEAR(c->mean_pairwise_judge_r, 0.6, 1e-12);
}

TEST_F(RatingsTest, NormalisedScoreUsesFacesSeen) {
  trials_[3].faces = 60;  // A4: 6 of 60 -> 0.1, the least joyful share
  absl::StatusOr<RatingsComparison> c = CompareWithRatings(trials_, judges_, Score::kNormalized);
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(c->channels[kJoy].scores, (std::vector<double>{0.1, 0.2, 0.3, 0.1}));
}

TEST_F(RatingsTest, TiesBecomeAverageRanks) {
  judges_[1].ranks = {{"A1", 1}, {"A2", 1}, {"A3", 3}, {"A4", 4}};
  absl::StatusOr<RatingsComparison> tied = CompareWithRatings(trials_, judges_, Score::kRawCount);
  judges_[1].ranks = {{"A1", 1.5}, {"A2", 1.5}, {"A3", 3}, {"A4", 4}};
  absl::StatusOr<RatingsComparison> avg = CompareWithRatings(trials_, judges_, Score::kRawCount);
  ASSERT_TRUE(tied.ok() && avg.ok());
  EXPECT_EQ(tied->judge_ranks[1], (std::vector<double>{1.5, 1.5, 3, 4}));
  EXPECT_DOUBLE_EQ(tied->channels[kJoy].per_judge[1].r, avg->channels[kJoy].per_judge[1].r);
  EXPECT_EQ(tied->mean_ranks, (std::vector<double>{1.25, 1.75, 3, 4}));
}

TEST_F(RatingsTest, SingleJudgeHasNoPairs) {
  judges_.pop_back();
  absl::StatusOr<RatingsComparison> c = CompareWithRatings(trials_, judges_, Score::kRawCount);
  ASSERT_TRUE(c.ok());
  EXPECT_TRUE(c->judge_pairs.empty());
  EXPECT_EQ(c->mean_pairwise_judge_r, 0.0);
  EXPECT_NEAR(c->channels[kJoy].vs_mean.r, 8 / std::sqrt(70.0), 1e-12);
}

TEST_F(RatingsTest, WrongLength) {
  judges_[1].ranks.pop_back();
  EXPECT_EQ(Code(), absl::StatusCode::kInvalidArgument);
}

TEST_F(RatingsTest, DifferentActivitySetsAcrossJudges) {
  judges_[1].ranks[3].first = "A5";
  EXPECT_EQ(Code(), absl::StatusCode::kInvalidArgument);
}

TEST_F(RatingsTest, UnknownActivityIsNotFound) {
  for (auto& j : judges_) j.ranks[0].first = "Dance Game";
  EXPECT_EQ(Code(), absl::StatusCode::kNotFound);
}

TEST_F(RatingsTest, RankOutOfRangeOrNotFinite) {
  judges_[0].ranks[0].second = 5;
  EXPECT_EQ(Code(), absl::StatusCode::kInvalidArgument);
  judges_[0].ranks[0].second = 0;
  EXPECT_EQ(Code(), absl::StatusCode::kInvalidArgument);
  judges_[0].ranks[0].second = std::nan("");
  EXPECT_EQ(Code(), absl::StatusCode::kInvalidArgument);
}

TEST_F(RatingsTest, AllEqualDuplicateAndTooFew) {
  judges_[0].ranks = {{"A1", 2}, {"A2", 2}, {"A3", 2}, {"A4", 2}};
  EXPECT_EQ(Code(), absl::StatusCode::kInvalidArgument);
  SetUp();
  judges_[1].judge = "J1";
  EXPECT_EQ(Code(), absl::StatusCode::kInvalidArgument);
  SetUp();
  judges_[0].ranks[1].first = "A1";  // A1 twice, A2 missing
  EXPECT_EQ(Code(), absl::StatusCode::kInvalidArgument);
  judges_ = {{"J1", {{"A1", 1}, {"A2", 2}}}};
  EXPECT_EQ(Code(), absl::StatusCode::kInvalidArgument);
  judges_.clear();
  EXPECT_EQ(Code(), absl::StatusCode::kInvalidArgument);
}

TEST_F(RatingsTest, EmptyDataIsFailedPrecondition) {
  for (auto& t : trials_) {
    t.faces = 0;
    t.above = {};
  }
  EXPECT_EQ(Code(), absl::StatusCode::kFailedPrecondition);
  trials_.clear();
  EXPECT_EQ(Code(), absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace rubi::analytics
