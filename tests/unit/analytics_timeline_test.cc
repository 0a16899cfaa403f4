#include <cmath>

#include "gtest/gtest.h"
#include "models/analytics/timeline.h"
#include "tests/unit/analytics_test_util.h"

namespace rubi::analytics {
namespace {

using testing::MakeActivity;
using testing::MakeSighting;
using testing::T;

// Two trials of "Bus Song" of 10 s and 25 s, bins of 10 s:
//   trial 1 samples (1 s, 0.2), (5 s, 0.4)             -> bin 0 mean 0.3
//   trial 2 samples (2 s, 0.5), (15 s, 0.8), (18 s, 0.6), (21 s, 0.9)
//                                                      -> bins 0.5, 0.7, 0.9
// bin 0: mean 0.4, std sqrt(0.02) over 2 trials; bins 1-2 from trial 2 only.
class TimelineTest : public ::testing::Test {
 protected:
  void SetUp() override {
    acts_ = {MakeActivity("s1", "Bus Song", 0, 10, ActivityKind::kSong),
             MakeActivity("g1", "Fruits Game", 20, 50),
             MakeActivity("s2", "Bus Song", 100, 125, ActivityKind::kSong)};
    sightings_ = {MakeSighting("A", "s1", 1, 0.2f),   MakeSighting("", "s1", 5, 0.4f),
                  MakeSighting("A", "g1", 21, 0.99f), MakeSighting("B", "s2", 102, 0.5f),
                  MakeSighting("B", "s2", 115, 0.8f), MakeSighting("C", "s2", 118, 0.6f),
                  MakeSighting("B", "s2", 121, 0.9f)};
  }
  std::vector<Activity> acts_;
  std::vector<Sighting> sightings_;
};

TEST_F(TimelineTest, TwoTrialsOfDifferentLengthsByHand) {
  absl::StatusOr<std::vector<TimelineTrial>> trials =
      CollectTimelineTrials(acts_, sightings_, {}, "Bus Song", Channel::kJoy);
  ASSERT_TRUE(trials.ok()) << trials.status();
  ASSERT_EQ(trials->size(), 2u);
  EXPECT_DOUBLE_EQ((*trials)[1].seconds, 25.0);
  absl::StatusOr<Timeline> tl = ComputeTimeline(*trials, 10.0);
  ASSERT_TRUE(tl.ok()) << tl.status();
  EXPECT_EQ(tl->trials, 2u);
  ASSERT_EQ(tl->bins.size(), 3u);
  const TimelineBin& b0 = tl->bins[0];
  EXPECT_DOUBLE_EQ(b0.start_offset_seconds, 0.0);
  EXPECT_NEAR(b0.mean, 0.4, 1e-6);
  EXPECT_NEAR(b0.std, std::sqrt(0.02), 1e-6);
  EXPECT_EQ(b0.trials, 2u);
  EXPECT_EQ(b0.trials_running, 2u);
  EXPECT_EQ(b0.sightings, 3u);
  const TimelineBin& b1 = tl->bins[1];
  EXPECT_DOUBLE_EQ(b1.start_offset_seconds, 10.0);
  EXPECT_NEAR(b1.mean, 0.7, 1e-6);
  EXPECT_EQ(b1.std, 0.0);
  EXPECT_EQ(b1.trials, 1u);
  EXPECT_EQ(b1.trials_running, 1u);  // trial 1 ended at 10 s
  EXPECT_EQ(b1.sightings, 2u);
  EXPECT_NEAR(tl->bins[2].mean, 0.9, 1e-6);
  EXPECT_EQ(tl->bins[2].sightings, 1u);
}

TEST_F(TimelineTest, WiderBinsAndEmptyBins) {
  absl::StatusOr<std::vector<TimelineTrial>> trials =
      CollectTimelineTrials(acts_, sightings_, {}, "Bus Song", Channel::kJoy);
  ASSERT_TRUE(trials.ok());
  // 30 s: one bin; trial means 0.3 and (0.5 + 0.8 + 0.6 + 0.9) / 4 = 0.7.
  absl::StatusOr<Timeline> tl = ComputeTimeline(*trials, 30.0);
  ASSERT_TRUE(tl.ok());
  ASSERT_EQ(tl->bins.size(), 1u);
  EXPECT_NEAR(tl->bins[0].mean, 0.5, 1e-6);
  EXPECT_NEAR(tl->bins[0].std, std::sqrt(0.08), 1e-6);
  // 4 s: bin [4, 8) has trial 1's 5 s sample only; [8, 12) has nobody.
  tl = ComputeTimeline(*trials, 4.0);
  ASSERT_TRUE(tl.ok());
  ASSERT_EQ(tl->bins.size(), 7u);  // ceil(25 / 4)
  EXPECT_NEAR(tl->bins[1].mean, 0.4, 1e-6);
  EXPECT_EQ(tl->bins[2].trials, 0u);
  EXPECT_EQ(tl->bins[2].mean, 0.0);
  EXPECT_EQ(tl->bins[2].trials_running, 2u);  // 8 < 10 and 8 < 25
  EXPECT_EQ(tl->bins[3].trials_running, 1u);
}

TEST_F(TimelineTest, RangeLimitsTrialsAndSightings) {
  absl::StatusOr<std::vector<TimelineTrial>> trials =
      CollectTimelineTrials(acts_, sightings_, {T(100), T(200)}, "Bus Song", Channel::kJoy);
  ASSERT_TRUE(trials.ok());
  ASSERT_EQ(trials->size(), 1u);
  EXPECT_EQ((*trials)[0].activity_id, "s2");
  trials = CollectTimelineTrials(acts_, sightings_, {T(0), T(110)}, "Bus Song", Channel::kJoy);
  ASSERT_TRUE(trials.ok());
  ASSERT_EQ(trials->size(), 2u);
  EXPECT_EQ((*trials)[1].samples.size(), 1u);  // only the 102 s sighting
}

TEST_F(TimelineTest, BadInput) {
  EXPECT_EQ(
      CollectTimelineTrials(acts_, sightings_, {}, "Monkey Song", Channel::kJoy).status().code(),
      absl::StatusCode::kNotFound);
  EXPECT_EQ(CollectTimelineTrials(acts_, sightings_, {}, "", Channel::kJoy).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(CollectTimelineTrials(acts_, sightings_, {T(50), T(10)}, "Bus Song", Channel::kJoy)
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
  absl::StatusOr<std::vector<TimelineTrial>> trials =
      CollectTimelineTrials(acts_, sightings_, {}, "Bus Song", Channel::kJoy);
  ASSERT_TRUE(trials.ok());
  EXPECT_EQ(ComputeTimeline(*trials, 0.0).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ComputeTimeline(*trials, -1.0).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ComputeTimeline(*trials, NAN).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ComputeTimeline(*trials, 0.001).status().code(),
            absl::StatusCode::kInvalidArgument);  // 25,000 bins
  EXPECT_EQ(ComputeTimeline({}, 10.0).status().code(), absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace rubi::analytics
