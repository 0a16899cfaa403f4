#include "gtest/gtest.h"
#include "models/analytics/records.h"
#include "tests/unit/analytics_test_util.h"

namespace rubi::analytics {
namespace {

using testing::MakeActivity;
using testing::T;

TEST(Records, ChannelAndKindNamesRoundTrip) {
  for (Channel c : kAllChannels) EXPECT_EQ(*ParseChannel(ChannelName(c)), c);
  EXPECT_EQ(ParseChannel("happiness").status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(*ParseActivityKind("give_and_take"), ActivityKind::kGiveAndTake);
  EXPECT_EQ(ParseActivityKind("dance").status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(Records, RangeMembershipAndClipping) {
  const Activity a = MakeActivity("a", "G", 10, 40);
  EXPECT_TRUE(CountsInRange(a, {}));
  EXPECT_TRUE(CountsInRange(a, {T(39), T(50)}));
  EXPECT_FALSE(CountsInRange(a, {T(40), T(50)}));  // half-open
  EXPECT_FALSE(CountsInRange(a, {T(0), T(10)}));
  EXPECT_DOUBLE_EQ(ClippedSeconds(a, {T(20), T(100)}), 20.0);
  EXPECT_DOUBLE_EQ(ClippedSeconds(a, {}), 30.0);
  Activity open = a;
  open.end = absl::InfiniteFuture();
  EXPECT_FALSE(CountsInRange(open, {}));
  EXPECT_EQ(ClippedSeconds(open, {}), 0.0);
  EXPECT_TRUE(ValidateTimeRange({T(5), T(5)}).ok());
  absl::Status s = ValidateTimeRange({T(6), T(5)});
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("reversed"), std::string::npos);
}

TEST(ClassroomRules, OverlapAndOpenActivitiesAreRejected) {
  std::vector<Activity> robot = {MakeActivity("a1", "Bus Song", 0, 60)};
  EXPECT_TRUE(ValidateNewActivity(MakeActivity("new", "G", 60, 0), robot).ok());
  absl::Status inside = ValidateNewActivity(MakeActivity("new", "G", 30, 0), robot);
  EXPECT_EQ(inside.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(inside.message().find("a1"), std::string::npos);
  EXPECT_EQ(ValidateNewActivity(MakeActivity("new", "G", -10, 0), robot).code(),
            absl::StatusCode::kFailedPrecondition);  // would overlap a1 once ended
  robot.push_back(MakeActivity("a2", "G", 100, 0));
  robot.back().end = absl::InfiniteFuture();
  EXPECT_EQ(ValidateNewActivity(MakeActivity("new", "G", 200, 0), robot).code(),
            absl::StatusCode::kFailedPrecondition);
  Activity nameless = MakeActivity("new", "", 200, 0);
  EXPECT_EQ(ValidateNewActivity(nameless, {}).code(), absl::StatusCode::kInvalidArgument);
  Activity no_robot = MakeActivity("new", "G", 200, 0);
  no_robot.robot.clear();
  EXPECT_EQ(ValidateNewActivity(no_robot, {}).code(), absl::StatusCode::kInvalidArgument);
  Activity no_start = MakeActivity("new", "G", 200, 0);
  no_start.start = absl::InfinitePast();
  EXPECT_EQ(ValidateNewActivity(no_start, {}).code(), absl::StatusCode::kInvalidArgument);
}

TEST(ClassroomRules, EndOnceAndNotBeforeStart) {
  Activity a = MakeActivity("a1", "G", 100, 0);
  a.end = absl::InfiniteFuture();
  EXPECT_TRUE(ValidateEndActivity(a, T(150)).ok());
  EXPECT_TRUE(ValidateEndActivity(a, T(100)).ok());
  EXPECT_EQ(ValidateEndActivity(a, T(99)).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ValidateEndActivity(a, absl::InfiniteFuture()).code(),
            absl::StatusCode::kInvalidArgument);
  a.end = T(150);
  absl::Status twice = ValidateEndActivity(a, T(160));
  EXPECT_EQ(twice.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(twice.message().find("already ended"), std::string::npos);
}

TEST(ClassroomRules, SightingsAssignedByTime) {
  std::vector<Activity> robot = {MakeActivity("a1", "G", 0, 60), MakeActivity("a2", "G", 100, 0)};
  robot[1].end = absl::InfiniteFuture();
  EXPECT_EQ(FindActivityAt(robot, T(0))->id, "a1");
  EXPECT_EQ(FindActivityAt(robot, T(60)), nullptr);
  EXPECT_EQ(FindActivityAt(robot, T(5000))->id, "a2");
}

}  // namespace
}  // namespace rubi::analytics
